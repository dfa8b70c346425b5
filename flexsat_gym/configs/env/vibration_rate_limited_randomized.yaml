# Vibration task with the slow, rate-limited actuator of FlexSat-VibrationRateLimited-v0 (0.1 s
# lag, 0.5 N m/s rate limit, 2 steps delay, 10x the initial elastic energy) and a structure the
# controller does not know: every episode draws its own stiffness, mass, hub inertia and damping
# from ranges wider than FlexSat-VibrationActuatorRandomized-v0's
# (FlexSat-VibrationRateLimitedRandomized-v0).  The classical controllers (pd, lqr, lqg, mpc)
# are designed on the nominal model; the privileged oracle plans on the episode's own model.
task:
  kind: vibration
  initial_elastic_energy: [0.05, 0.5]   # [J]
actuator:
  max_torque: 1.0          # [N m]
  lag_time_constant: 0.1   # [s]
  rate_limit: 0.5          # [N m/s]
  delay_steps: 2
randomization:
  enabled: true
  pool_size: 16
  pool_seed: 0
  bending_stiffness_scale: [0.5, 1.5]   # [-] EI: the first mode frequency 0.71x to 1.22x nominal
  mass_per_length_scale: [0.7, 1.3]     # [-]
  hub_inertia_scale: [0.8, 1.2]         # [-]
  damping_ratio: [0.001, 0.02]          # [-] modal damping
