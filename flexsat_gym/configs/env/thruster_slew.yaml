# Slew task flown with on/off thrusters (FlexSat-ThrusterSlew-v0): the rest-to-rest slew of
# FlexSat-Slew-v0 (2-10 deg about body z, arrive quiet) with the reaction-control set of
# flexsat_gym.dynamics.rcs_thrusters (12 hub thrusters in pure couples, 0.5 N each, 1 N m per
# couple; two 0.1 N thrusters at each wing tip along +-z).  The action is MultiBinary(16): a
# thruster commanded 1 fires for the 20 ms minimum impulse bit at the start of the step, then
# stops.  Propellant counts in the reward (one hub pulse: 4.6 mg, a term of -0.046).
task:
  kind: slew
actuator:
  kind: thrusters
  command: on_off
  pulse_time: 0.02         # [s]
reward:
  effort_weight: 0.0
  propellant_weight: 0.1
  propellant_scale: 1.0e-5   # [kg]
