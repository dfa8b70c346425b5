# FlexSat-Slew-v1: the Slew task with a termination penalty larger than any slew's return.
# In v0 the penalty (100) was smaller than typical returns (zero torque -470, PD -190, input-shaped
# -126 on episodes 1000..1004), so breaking the structure at the first step (-100) paid.  2000
# exceeds the worst zero-torque return of the task (a 10 deg error held for 1000 steps: -1000).
task: slew
reward:
  termination_penalty: 2000.0
