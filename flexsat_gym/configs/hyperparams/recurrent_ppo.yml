# RecurrentPPO (sb3-contrib, an LSTM policy) hyperparameters, in rl-baselines3-zoo's format:
#   python -m rl_zoo3.train --algo ppo_lstm --env FlexSat-VibrationActuatorRandomized-v0 \
#       --gym-packages flexsat_gym -conf configs/hyperparams/recurrent_ppo.yml
# and `flexsat train ENV --algo recurrent_ppo` (alias ppo_lstm).  Keys as in ppo.yml, plus the
# LSTM's policy_kwargs (lstm_hidden_size, n_lstm_layers, shared_lstm, enable_critic_lstm).
default: &default
  n_envs: 16
  n_timesteps: 500000
  policy: MlpLstmPolicy
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 256               # x n_envs = 4096 steps per update; BPTT over 256-step sequences
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], lstm_hidden_size: 64, log_std_init: -1.0}

FlexSat-Vibration-v0:
  <<: *default

FlexSat-VibrationActuator-v0:
  <<: *default

FlexSat-VibrationActuatorRandomized-v0:
  <<: *default          # the LSTM can identify the episode's structure from its response

FlexSat-VibrationRateLimited-v0:
  <<: *default
