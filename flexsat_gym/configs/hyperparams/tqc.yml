# TQC (sb3-contrib: SAC with truncated quantile critics) hyperparameters, in rl-baselines3-zoo's
# format (rl-zoo3 reads it as it is: `python -m rl_zoo3.train --algo tqc ... -conf
# configs/hyperparams/tqc.yml`; see ppo.yml).  Keys: any argument of sb3_contrib.TQC plus the
# script keys of ppo.yml.
default: &default
  n_envs: 8
  n_timesteps: 200000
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
  top_quantiles_to_drop_per_net: 2
  policy_kwargs: {net_arch: [256, 256], n_critics: 2}

FlexSat-Vibration-v0:
  <<: *default

FlexSat-VibrationActuator-v0:
  <<: *default

FlexSat-VibrationActuatorRandomized-v0:
  <<: *default

FlexSat-VibrationRateLimited-v0:
  <<: *default
