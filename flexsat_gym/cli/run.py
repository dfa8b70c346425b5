"""``flexsat run``: the command line of the main job (:func:`flexsat_gym.agents.main_job.main_job`)."""

from __future__ import annotations

import argparse
import dataclasses
import textwrap
from pathlib import Path

from flexsat_gym.agents.benchmark import short_name
from flexsat_gym.agents.main_job import (
    ARS_TIMESTEPS,
    BASELINES,
    DURATION,
    ENV_ID,
    EPISODES,
    LEARNERS,
    SEEDS,
    TIMESTEPS,
    MainJobSpec,
    main_job,
)

from .parsers import Command

__all__ = ["HELP", "DESCRIPTION", "SUMMARY", "COMMAND", "add_arguments", "run", "add_commands"]

#: what the main job does, for `flexsat --help`
SUMMARY = f"trains {LEARNERS} on {ENV_ID} ({DURATION})"

HELP = f"the main job: train {LEARNERS} on {ENV_ID} (~15 min), compare with the baselines, write a report"

_WHAT = textwrap.fill(f"The main job, with embedded defaults: train {LEARNERS} on {ENV_ID} (two seeds each, two "
                      f"runs at a time, a budget that takes {DURATION}), evaluate the policies, the classical "
                      f"baselines ({', '.join(BASELINES)}) and the privileged oracle on the same seeded episodes, "
                      f"and write a report.", 96, break_on_hyphens=False)

DESCRIPTION = f"""\
{_WHAT}
Needs the train extra (pip install -e ".[all]").

Writes into --out (default runs/main): report.md (the table, the verdict against PD/LQR/LQG,
plots), learning_curves_{short_name(ENV_ID)}.png, results.md/.json, runs/<run>/ (each training run:
model.zip, config.yaml, command.txt, run.json, eval_log.csv, logs/), eval/<policy>/ (metrics.json, plots) and
recording.rrd (the best seed's policy; open it with `flexsat replay`). Prints the report's path.

While it trains, every training run shows its steps, steps/s and ETA (redrawn in a terminal; a
line every 25 s otherwise, FLEXSAT_PROGRESS_INTERVAL=SECONDS changes that). Ctrl-C stops the
runs; each saves its model, and they are kept in <out>-interrupted/.

examples:
  flexsat run
  flexsat run --timesteps 200000 --out runs/main_quick      (a short run)"""


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default=None, metavar="DIR",
                   help="report folder (default runs/main, or runs/main-2, -3, ... if that exists)")
    p.add_argument("--timesteps", type=int, default=TIMESTEPS, metavar="N",
                   help=f"PPO's training budget per seed (default {TIMESTEPS}: fits the 15-minute main job on two "
                        f"cores)")
    p.add_argument("--ars-timesteps", type=int, default=ARS_TIMESTEPS, metavar="N",
                   help=f"the ARS residual's budget per seed in env steps (default {ARS_TIMESTEPS:,}: 120 "
                        f"iterations of 2 x 16 candidates x 8 paired episodes); 0 leaves it out")
    p.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS), metavar="S",
                   help=f"training seeds, trained in parallel, one per core (default {' '.join(map(str, SEEDS))})")
    p.add_argument("--episodes", type=int, default=EPISODES, metavar="N",
                   help=f"evaluation episodes (default {EPISODES})")
    p.add_argument("--residual", action="store_true", help="train a residual policy on the PD baseline instead")
    p.add_argument("--no-rerun", action="store_true", help="skip the rerun recording")
    p.add_argument("--force", action="store_true", help="replace an existing --out folder")


def run(args: argparse.Namespace) -> int:
    """``flexsat run``: the main job, then print where the report is."""
    spec = MainJobSpec(timesteps=args.timesteps, ars_timesteps=args.ars_timesteps, episodes=args.episodes,
                       residual=args.residual, rerun=not args.no_rerun, seeds=tuple(args.seeds), force=args.force,
                       out=args.out or "runs/main")
    if args.out is None:
        out, k = Path("runs/main"), 1
        while out.exists():
            k += 1
            out = Path(f"runs/main-{k}")
        spec = dataclasses.replace(spec, out=out)
    print(f"report: {main_job(spec)}")
    return 0


COMMAND = Command("run", HELP, DESCRIPTION, add_arguments, run, extra="train")
add_commands = COMMAND.add_to
