# Vibration task with a slow, rate-limited actuator: 0.1 s lag, 0.5 N m/s rate limit, 2 steps
# delay, and 10x the initial elastic energy (FlexSat-VibrationRateLimited-v0)
task:
  kind: vibration
  initial_elastic_energy: [0.05, 0.5]   # [J]
actuator:
  max_torque: 1.0          # [N m]
  lag_time_constant: 0.1   # [s]
  rate_limit: 0.5          # [N m/s]
  delay_steps: 2
