# The default FlexSat spacecraft (= flexsat_gym.dynamics.default_spacecraft()):
# a 400 kg hub (radius 1 m) with two Kane-Ryan-Banerjee beams as solar-array wings along +-x.
# Units: m, kg, kg m^2, N m^2.  First free-free modes about 0.6 Hz and 1.3 Hz.
name: default
hub:
  mass: 400.0                 # [kg]
  inertia: [200.0, 200.0, 200.0]   # principal inertia about O [kg m^2]
  radius: 1.0                 # [m]
appendages:
  - name: wing_+x
    length: 10.0              # [m]
    mass_per_length: 1.2      # [kg/m]
    bending_stiffness: 14000.0  # EI [N m^2], both bending directions
    root: [1.0, 0.0, 0.0]     # clamped end on the hub [m]
    axis: [1.0, 0.0, 0.0]     # along the undeformed beam
    bending_axis: [0.0, 1.0, 0.0]
    n_modes: 4                # assumed modes per bending direction
    damping_ratio: 0.005      # modal damping ratio [-]
    tip_mass: 0.0             # [kg]
    neutral_axis_distance: [0.01, 0.01]   # [m] surface distance for strain gauges
  - name: wing_-x
    length: 10.0
    mass_per_length: 1.2
    bending_stiffness: 14000.0
    root: [-1.0, 0.0, 0.0]
    axis: [-1.0, 0.0, 0.0]
    bending_axis: [0.0, 1.0, 0.0]
    n_modes: 4
    damping_ratio: 0.005
    tip_mass: 0.0
    neutral_axis_distance: [0.01, 0.01]
