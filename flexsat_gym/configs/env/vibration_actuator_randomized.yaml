# Vibration task with the realistic actuator (0.1 s lag, 2 N m/s, 1 step delay) and domain
# randomisation of the structure in every episode, evaluation included
# (FlexSat-VibrationActuatorRandomized-v0)
task: vibration
actuator:
  max_torque: 1.0          # [N m]
  lag_time_constant: 0.1   # [s]
  rate_limit: 2.0          # [N m/s]
  delay_steps: 1
randomization:
  enabled: true
  pool_size: 16
  pool_seed: 0
  bending_stiffness_scale: [0.7, 1.3]
  mass_per_length_scale: [0.8, 1.2]
  hub_inertia_scale: [0.9, 1.1]
  damping_ratio: [0.002, 0.01]
