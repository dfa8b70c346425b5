# Large slew with the four-wheel pyramid (FlexSat-WheelSlew-v0): the wheels start with a bias
# momentum in their null space (+-565.5 rad/s = 5400 rpm, 90 % of the 6000 rpm limit, no net
# body momentum), so a slew about z that drives all four wheels alike runs wheels rw2 and rw4
# into their speed limit; redistributing the momentum through the null space avoids it.
task:
  kind: slew
  angle_range_deg: [30.0, 45.0]   # [deg]
  axis: z
  initial_wheel_speed: [565.5, -565.5, 565.5, -565.5]   # [rad/s]
actuator:
  kind: reaction_wheels
