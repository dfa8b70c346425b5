"""``flexsat benchmark``: the command line of :func:`flexsat_gym.agents.benchmark.run_benchmark`."""

from __future__ import annotations

import argparse
from pathlib import Path

from flexsat_gym.agents.backends import BACKENDS
from flexsat_gym.agents.benchmark import load_benchmark_config, run_benchmark
from flexsat_gym.agents.errors import AgentsError

from .parsers import Command

__all__ = ["HELP", "DESCRIPTION", "add_arguments", "run", "COMMAND", "add_commands", "main"]

HELP = "algorithms x seeds x tasks plus every baseline: markdown table, learning curves"

DESCRIPTION = """\
Run the benchmark described by a YAML file (configs/benchmark.yaml):

  tasks:                         # env id -> settings
    FlexSat-Vibration-v0:
      timesteps: {ppo: 400000, sac: 30000}    # step budget per algorithm (or one number)
      baselines: [zero, pd, lqr, lqg]
  algos: [ppo, sac, td3]
  seeds: [0, 1]
  eval: {episodes: 10, seed: 1000}             # final evaluation of every policy
  train: {eval_every: 25000, eval_episodes: 8, checkpoint_every: 0}
  hyperparams: {ppo: {n_envs: 16}}             # overrides per algorithm (optional)
  jobs: 1                                      # training runs in parallel (processes)

Into --out: runs/<task>_<algo>_s<seed>/ (train run folders; an existing complete run is reused,
so an interrupted benchmark continues where it stopped), eval/<task>_<policy>[_s<seed>]/
(evaluate folders), results.md (the table: mean ± std over seeds for trained policies, over
episodes for the deterministic baselines; budget, training wall time and hardware stated),
results.json, and learning_curves_<task>.png (deterministic evaluation return vs. steps, mean
and range over seeds, with the baselines and the oracle on the same evaluation episodes as
lines).

Every task also gets the privileged oracle (flexsat_gym.control.oracle: optimal control of the
env's reward with each episode's true state, model and disturbances), evaluated on the same
episodes: it is the 100 of the normalised score (zero torque the 0), a reference that is never
ranked.  Each row shows its normalised score; each task its headroom, 100 minus the best score of
a non-privileged classical controller (pd, lqg, shaped; lqr reads the true state).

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
