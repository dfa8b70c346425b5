# flexsat benchmark --config configs/benchmark.yaml --out runs/benchmark
# The benchmark tasks: those with headroom >= 5 (100 - the best normalised score of a classical
# controller on the env's own sensors, the fair bar; see docs/benchmark.md), each with the classical baselines
# and, always, the privileged oracle (the 100 of the normalised score).
# Keys are checked (file:line errors); see `flexsat benchmark --help`.
agents:
  ppo: {algo: ppo}
  ppo_residual_lqg:           # residual policy learning on the actuator-aware LQG: env action = LQG + 0.1 x policy
    algo: ppo
    hyperparams: {residual: lqg, action_scale: 0.1, learning_rate: 1.0e-4, gamma: 0.995,
                  policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}}
  ppo_residual_lqg_first5:    # residual learning on the actuator-aware LQG, acting in the first 5 steps only:
    algo: ppo                 # env action = LQG + policy there, LQG alone afterwards (docs/benchmark.md)
    eval_every: 50000
    hyperparams: {residual: lqg, residual_steps: 5, time_feature: 5, observe_base: true, action_scale: 1.0,
                  gamma: 0.995, n_envs: 16, n_steps: 100, batch_size: 400, learning_rate: lin_3.0e-4,
                  env_kwargs: {max_episode_steps: 100},   # 5 s training episodes (LQG alone after step 5) ...
                  eval_env_kwargs: {},                    # ... evaluated on the full 30 s episodes
                  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}}
  tqc_residual_lqg_first5:    # the same residual (first 5 steps) learned by TQC (sb3-contrib), off-policy
    algo: tqc
    eval_every: 20000
    hyperparams: {residual: lqg, residual_steps: 5, time_feature: 5, observe_base: true, action_scale: 1.0,
                  gamma: 0.995, gradient_steps: 1, policy_kwargs: {net_arch: [64, 64], n_critics: 2},
                  env_kwargs: {max_episode_steps: 100}, eval_env_kwargs: {}}
  ars_residual_lqg:           # ARS (random search over linear policies, paired episodes: flexsat_gym.agents.ars): a
    algo: ars                 # residual on the LQG that observes the LQG's command and its estimate from the sensors
    eval_every: 3072000       # every 20 iterations (153,600 env steps each)
    hyperparams: {residual: lqg, observe_base: true, observe_estimate: true, observe_sensors: false}
seeds: [0, 1, 2, 3, 4]                # training seeds of every learned row (intervals need >= 2)
tasks:
  # Left out (registered, measured in docs/benchmark.md): FlexSat-VibrationActuator-v0 (headroom
  # 3.5, lqg 96.5) and FlexSat-VibrationActuatorRandomized-v0 (headroom 4.9, lqg 95.1) are below
  # the 5-point bar since the LQG starts from the task's prior.
  FlexSat-VibrationRateLimited-v0:       # headroom 2.5 over real-time mpc (97.5; lqg 92.2): the main task
    timesteps: {ppo: 1500000,            # the main job's budget
                ars_residual_lqg: 18432000}   # 120 iterations: 2.5 min per seed on an idle core
    baselines: [zero, pd, lqr, lqg, mpc]
  FlexSat-Slew-v0:                       # headroom 5.7 (shaped 94.3, lqg 84.6); classical baselines only
    timesteps: {ppo: 0, ppo_residual_lqg: 0, ppo_residual_lqg_first5: 0, tqc_residual_lqg_first5: 0,
                ars_residual_lqg: 0}
    baselines: [zero, pd, lqr, lqg, shaped, mpc]
  # headroom 12.2 over real-time mpc (87.8; lqg 86.6) on 1000..1019, 28.6 on 2000..2019: the
  # structure the nominal designs do not know (real-time mpc 97.5 on the nominal structure)
  FlexSat-VibrationRateLimitedRandomized-v0:
    timesteps: {ppo: 0, ppo_residual_lqg: 0, ppo_residual_lqg_first5: 0, tqc_residual_lqg_first5: 0,
                ars_residual_lqg: 18432000}   # the ARS residual learns over the randomised structure
    baselines: [zero, pd, lqr, lqg, mpc]
  # headroom 6.4 over real-time mpc (93.6; lqg 70.5, pd -27.7) on 1000..1019, against the oracle
  # of the duty-cycle relaxation (on-times in [0, 20 ms], the convex hull of on/off firing): an
  # upper estimate; why the fair bar loses: the per-step real-time budget (best-effort mpc 99.7),
  # not the on/off firing (real-time mpc on duty cycles 94.0); classical baselines only
  FlexSat-ThrusterVibration-v0:
    timesteps: {ppo: 0, ppo_residual_lqg: 0, ppo_residual_lqg_first5: 0, tqc_residual_lqg_first5: 0,
                ars_residual_lqg: 0}
    baselines: [zero, pd, lqg, mpc]
  # headroom 11.4 over lqg (88.6; shaped 87.9, real-time mpc 78.2, pd 48.3) on 1000..1019, against
  # the same relaxation's oracle: an upper estimate; why: the per-step real-time budget
  # (best-effort mpc 98.8), not the on/off firing (lqg on duty cycles 88.6); classical baselines only
  FlexSat-ThrusterSlew-v0:
    timesteps: {ppo: 0, ppo_residual_lqg: 0, ppo_residual_lqg_first5: 0, tqc_residual_lqg_first5: 0,
                ars_residual_lqg: 0}
    baselines: [zero, pd, lqg, shaped, mpc]
eval: {episodes: 20, seed: 1000}      # final evaluation: episodes 1000..1019, deterministic, same for every policy
heldout: {episodes: 20, seed: 2000}   # learned rows and each task's fair bar again on episodes 2000..2019
statistics: {reps: 10000, confidence: 0.95, seed: 0}   # bootstrap of the intervals (docs/benchmark.md)
train: {eval_every: 25000, eval_episodes: 8, checkpoint_every: 0}
settling: {pointing_tol_deg: 0.01, energy_tol_j: 0.01}
jobs: 2                               # training processes at a time (the measured run used 2)
