# PPO hyperparameters, in rl-baselines3-zoo's format: rl-zoo3 reads this file as it is
#   python -m rl_zoo3.train --algo ppo --env FlexSat-Vibration-v0 --gym-packages flexsat_gym \
#       -conf configs/hyperparams/ppo.yml
# and so does `flexsat train` (which also accepts --hyperparams KEY:VALUE overrides).  Every env
# section is complete: shared values sit in `default` and are merged in with the YAML merge key
# `<<: *default` (rl-zoo3 reads only the env's own section).  Keys: any argument of
# stable_baselines3.PPO plus n_envs, n_timesteps, policy, normalize, env_kwargs (both tools);
# `flexsat train` also knows eval_env_kwargs, action_scale and residual (not for rl-zoo3).
# The default trains at batch speed (docs/training.md, "Training at batch speed"): many envs of
# the native vector env, short rollouts, large minibatches, few epochs, ReLU (with tanh these
# settings diverged); `flexsat bench --part train` measures it.
default: &default
  n_envs: 256                # native batched vector env: one physics call steps all of them
  n_timesteps: 500000
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: true}
  n_steps: 16                # x n_envs = 4096 steps per update
  batch_size: 1024           # 4 minibatches per epoch
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-1.0, activation_fn=nn.ReLU)"

FlexSat-Vibration-v0:
  <<: *default
  n_timesteps: 600000

FlexSat-Slew-v0:
  <<: *default
  n_timesteps: 1000000
  gamma: 0.995               # 1000-step episodes, reward for arriving comes late

FlexSat-Disturbance-v0:
  <<: *default
  n_timesteps: 600000
