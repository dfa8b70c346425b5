# PPO hyperparameters (rl-baselines3-zoo shape): `default`, then one section per env id merged
# over it; any key of stable_baselines3.PPO plus n_envs, n_timesteps, policy, normalize,
# env_kwargs, eval_env_kwargs.  Override on the command line: --hyperparams KEY:VALUE ...
default:
  n_envs: 16                 # native batched vector env
  n_timesteps: 500000
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 256               # x n_envs = 4096 steps per update
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: {net_arch: [64, 64], log_std_init: -1.0}

FlexSat-Vibration-v0:
  n_timesteps: 600000

FlexSat-Slew-v0:
  n_timesteps: 1000000
  gamma: 0.995               # 1000-step episodes, reward for arriving comes late

FlexSat-Disturbance-v0:
  n_timesteps: 600000
