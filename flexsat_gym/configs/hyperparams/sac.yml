# SAC hyperparameters, in rl-baselines3-zoo's format (rl-zoo3 reads it as it is: see ppo.yml).
default: &default
  n_envs: 8
  n_timesteps: 100000
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  learning_rate: 3.0e-4
  buffer_size: 300000
  batch_size: 256
  learning_starts: 2000
  gamma: 0.99
  tau: 0.005
  train_freq: 1              # one env step of all n_envs ...
  gradient_steps: 2          # ... then two gradient steps
  policy_kwargs: {net_arch: [128, 128]}

FlexSat-Slew-v0:
  <<: *default
  gamma: 0.995

FlexSat-Vibration-v0:
  <<: *default

FlexSat-Disturbance-v0:
  <<: *default
