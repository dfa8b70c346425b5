# ARS (Augmented Random Search, sb3-contrib's ARS with paired, batched episodes:
# flexsat_gym.agents.ars) hyperparameters, in rl-baselines3-zoo's format.  Keys: any argument of
# sb3_contrib.ARS plus the script keys of ppo.yml.  One iteration evaluates 2 n_delta candidate
# policies on the same n_eval_episodes training episodes (common random numbers): with 600-step
# episodes, 2 x 16 x 8 x 600 = 153,600 env steps per iteration.
default: &default
  n_envs: 1                  # the SB3 env is not stepped; the batch is built per iteration
  n_timesteps: 18432000      # 120 iterations of 600-step episodes
  policy: LinearPolicy
  normalize: false
  n_delta: 16
  n_top: 8
  n_eval_episodes: 8
  delta_std: 0.002
  learning_rate: 0.002
  zero_policy: true

FlexSat-VibrationRateLimited-v0:
  <<: *default

FlexSat-Vibration-v0:
  <<: *default

FlexSat-VibrationActuator-v0:
  <<: *default

FlexSat-VibrationActuatorRandomized-v0:
  <<: *default
