# flexsat benchmark --config configs/benchmark.yaml --out runs/benchmark
# Agents x seeds x tasks, each with a step budget, plus the classical baselines.
# Keys are checked (file:line errors); see `flexsat benchmark --help`.
agents:
  ppo: {algo: ppo}
  ppo_residual_pd:            # residual policy learning: env action = PD + 0.2 x policy
    algo: ppo
    hyperparams: {residual: pd, action_scale: 0.2}
  ppo_residual_pd_fine:       # smaller correction (0.05), less exploration noise, slower learning rate
    algo: ppo
    hyperparams: {residual: pd, action_scale: 0.05, learning_rate: 1.0e-4, policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}}
  ppo_reward_shaped:          # trained on a shaped reward (10x pointing weight, settle bonus); scored on the default
    algo: ppo
    hyperparams:
      env_kwargs: {reward: {pointing_weight: 1.0, settle_bonus: 0.05}}
      eval_env_kwargs: {}     # learning curve on the default reward
  ppo_residual_shaped:        # the same on the input-shaped slew controller
    algo: ppo
    hyperparams: {residual: shaped, action_scale: 0.2}
  ppo_residual_shaped_fine:
    algo: ppo
    hyperparams: {residual: shaped, action_scale: 0.05, learning_rate: 1.0e-4, policy_kwargs: {net_arch: [64, 64], log_std_init: -2.0}}
  sac: {algo: sac, eval_every: 10000}
  td3: {algo: td3, eval_every: 10000}
seeds: [0, 1]
tasks:
  FlexSat-Vibration-v0:
    timesteps: {ppo: 1000000, ppo_reward_shaped: 1000000, ppo_residual_pd: 300000, ppo_residual_pd_fine: 300000,
                sac: 30000, td3: 30000}
    baselines: [zero, pd, lqr, lqg]
  FlexSat-Slew-v0:
    timesteps: {ppo: 800000, ppo_residual_shaped: 300000, ppo_residual_shaped_fine: 300000, sac: 30000, td3: 30000}
    baselines: [zero, pd, lqr, lqg, shaped]
eval: {episodes: 10, seed: 1000}      # final evaluation: episodes 1000..1009, deterministic
train: {eval_every: 25000, eval_episodes: 8, checkpoint_every: 0}
settling: {pointing_tol_deg: 0.01, energy_tol_j: 0.01}
jobs: 2                               # training processes at a time (2 CPU cores)
