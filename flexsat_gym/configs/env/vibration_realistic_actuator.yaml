# Vibration task with a reaction-wheel-like actuator: 0.1 s lag, 2 N m/s rate limit, 1 step delay
task: vibration
actuator:
  max_torque: 1.0          # [N m]
  lag_time_constant: 0.1   # [s]
  rate_limit: 2.0          # [N m/s]
  delay_steps: 1
