# The Kane-Ryan-Banerjee (1987) reference: a hub carrying one uniform beam along body x.
# Beam: L = 10 m, rho = 1.2 kg/m, EI = 14 000 N m^2 (first clamped frequency 3.797 rad/s).
# (= flexsat_gym.dynamics.kane_spacecraft(), with 0.5 % modal damping.)
name: kane
hub:
  mass: 100.0                 # [kg]
  inertia: [50.0, 50.0, 50.0] # [kg m^2]
  radius: 0.5                 # [m]
appendages:
  - name: kane_beam
    length: 10.0
    mass_per_length: 1.2
    bending_stiffness: 14000.0
    root: [0.5, 0.0, 0.0]
    axis: [1.0, 0.0, 0.0]
    bending_axis: [0.0, 1.0, 0.0]
    n_modes: 4
    damping_ratio: 0.005
