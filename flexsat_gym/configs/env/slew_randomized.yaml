# Slew task with domain randomisation (training preset; evaluate with randomization.enabled: false)
task:
  kind: slew
  angle_range_deg: [2.0, 10.0]   # [deg]
  axis: random
randomization:
  enabled: true
  pool_size: 16
  pool_seed: 0
  bending_stiffness_scale: [0.8, 1.2]
  mass_per_length_scale: [0.9, 1.1]
  hub_inertia_scale: [0.9, 1.1]
  damping_ratio: [0.002, 0.01]
