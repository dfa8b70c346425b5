# Disturbance rejection on the two-arrays-and-antenna spacecraft, strain-based vibration reward
task:
  kind: disturbance
  bias_torque_std: 0.05      # [N m]
  noise_torque_std: 0.05     # [N m]
  impulse_rate: 0.1          # [1/s]
  impulse_range: [0.05, 0.3] # [N m s]
spacecraft: two_arrays_antenna
reward:
  vibration: strain
