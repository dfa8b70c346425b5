"""``flexsat benchmark``: the command line of :func:`flexsat_gym.agents.benchmark.run_benchmark`."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexsat_gym.agents.backends import BACKENDS
from flexsat_gym.agents.benchmark import load_benchmark_config, run_benchmark
from flexsat_gym.agents.errors import AgentsError

from .parsers import Command

__all__ = ["HELP", "DESCRIPTION", "add_arguments", "run", "COMMAND", "add_commands", "main"]

HELP = "algorithms x seeds x tasks plus every baseline: leaderboard with intervals, learning curves"

DESCRIPTION = """\
Run the benchmark described by a YAML file (configs/benchmark.yaml):

  tasks:                         # env id -> settings
    FlexSat-VibrationRateLimited-v0:
      timesteps: {ppo: 400000, sac: 30000}    # step budget per agent (or one number)
      baselines: [zero, pd, lqr, lqg]         # names of the control registry (+ oracle)
  agents: [ppo, sac]                           # or name -> {algo, hyperparams, eval_every}
  seeds: [0, 1, 2, 3, 4]                       # training seeds (intervals need >= 2)
  eval: {episodes: 20, seed: 1000}             # final evaluation of every policy (default)
  heldout: {episodes: 20, seed: 2000}          # learned policies and the fair bar again (optional)
  statistics: {reps: 10000, confidence: 0.95, seed: 0}   # the bootstrap (default)
  train: {eval_every: 25000, eval_episodes: 8, checkpoint_every: 0}
  hyperparams: {ppo: {n_envs: 16}}             # overrides per algorithm (optional)
  jobs: 1                                      # training runs in parallel (processes)

Into --out: runs/<task>_<agent>_s<seed>/ (train run folders; an existing complete run is reused,
so an interrupted benchmark continues where it stopped), eval/<task>_<policy>[_s<seed>][_heldout]/
(evaluate folders), results.json (rows with env_id, policy, seed, run, from_scratch and metrics;
heldout_results; the statistics section), results.md (the leaderboard, then the detailed table),
learning_curves_<task>.png (evaluation return vs. steps, mean and range over seeds, the baselines
as lines) and performance_profile_<task>.png (rliable: fraction of seed x episode scores above
each threshold).

Every task also gets the privileged oracle (optimal control of the env's reward with each
episode's true state, model and disturbances), evaluated on the same episodes: it is the 100 of
the normalised score (zero torque the 0), a reference that is never ranked.  The fair bar of a
task is its best classical controller on the env's own sensors (pd, lqg, shaped, mpc; not lqr,
which reads the true state); its headroom is 100 minus the bar's score.  Learned rows get the mean
and IQM of their episode scores with 95 % stratified-bootstrap intervals over training seeds
(rliable) and the paired per-episode difference against the fair bar with its interval.

While it trains, every training run shows its steps, steps/s and ETA (redrawn in a terminal; a
line every 25 s otherwise). Ctrl-C stops the runs, each saving its model, and says what was kept.

example:
  flexsat benchmark --config configs/benchmark.yaml --out runs/benchmark
"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default="configs/benchmark.yaml", metavar="YAML",
                   help="the benchmark file (default configs/benchmark.yaml)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (existing complete runs are reused)")
    p.add_argument("--backend", default="local", choices=BACKENDS,
                   help="local: worker processes on this machine (default); ray: every training run and "
                        "evaluation a Ray task, on this machine or the cluster of --address / RAY_ADDRESS "
                        "(needs the ray extra; see flexsat_gym.agents.backends)")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="with --backend ray: an existing Ray cluster (e.g. HEAD:6379 or ray://HEAD:10001; "
                        "default RAY_ADDRESS, else Ray starts here)")


def run(args: argparse.Namespace) -> int:
    """``flexsat benchmark``: run it, then print where the table is."""
    cfg = load_benchmark_config(args.config)
    if args.address and args.backend != "ray":
        raise AgentsError("--address: only with --backend ray")
    cfg = {**cfg, "backend": args.backend, "address": args.address}
    s = run_benchmark(cfg, args.out)
    print(f"benchmark done in {s['wall_time_s'] / 60:.1f} min: {Path(args.out) / 'results.md'}")
    return 0


COMMAND = Command("benchmark", HELP, DESCRIPTION, add_arguments, run, extra="train")
add_commands = COMMAND.add_to
#: ``agents/benchmark.py``: the command on its own
main = COMMAND.main
