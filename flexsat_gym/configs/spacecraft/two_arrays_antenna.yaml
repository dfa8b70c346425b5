# A bus with two solar arrays along +-y and an antenna boom along +z carrying a 5 kg dish
# (modelled as a tip mass).  Units: m, kg, kg m^2, N m^2.
name: two_arrays_antenna
hub:
  mass: 600.0
  inertia: [300.0, 250.0, 280.0]
  radius: 1.0
appendages:
  - name: array_+y
    length: 8.0
    mass_per_length: 1.5
    bending_stiffness: [10000.0, 20000.0]   # [EI along bending_axis, EI along axis x bending_axis]
    root: [0.0, 1.0, 0.0]
    axis: [0.0, 1.0, 0.0]
    bending_axis: [1.0, 0.0, 0.0]
    n_modes: 3
    damping_ratio: 0.005
  - name: array_-y
    length: 8.0
    mass_per_length: 1.5
    bending_stiffness: [10000.0, 20000.0]
    root: [0.0, -1.0, 0.0]
    axis: [0.0, -1.0, 0.0]
    bending_axis: [1.0, 0.0, 0.0]
    n_modes: 3
    damping_ratio: 0.005
  - name: antenna
    length: 3.0
    mass_per_length: 2.0
    bending_stiffness: 5000.0
    root: [0.0, 0.0, 1.0]
    axis: [0.0, 0.0, 1.0]
    bending_axis: [1.0, 0.0, 0.0]
    n_modes: 2
    damping_ratio: 0.01
    tip_mass: 5.0
