"""The ``flexsat`` command line, the top layer: one entry point with sub-commands (``flexsat --help``).

Each command group is a module of this package with a function ``add_commands(subparsers)``
(:data:`COMMAND_MODULES`, in the order ``flexsat --help`` lists them); each command's ``run``
is called behind the one error boundary (:mod:`.errors`).  What users read is in
``DESCRIPTION``/``EPILOG`` and each parser's help.
"""

from __future__ import annotations

import argparse
import textwrap

from flexsat_gym import __version__

from . import benchmark, envs, evaluate, physics, run, train, viz
from .errors import call_guarded
from .parsers import Parser, run_script

__all__ = ["build_parser", "main", "run_script", "DESCRIPTION", "EPILOG", "COMMAND_MODULES"]

_START = textwrap.fill(f"Start with `flexsat run`: it {run.SUMMARY}, compares them with the classical "
                       f"controllers and writes a report into runs/main/.", 96,
                       break_on_hyphens=False)

DESCRIPTION = f"""\
flexsat: Gymnasium environments for controlling flexible spacecraft (a rigid hub with elastic
beam appendages), with classical baselines, training, evaluation and a rerun viewer.

{_START}
Each command's --help says what it does, what it reads and writes, with an example."""

EPILOG = """\
examples:
  flexsat run                                                   train, evaluate, report
  flexsat envs FlexSat-Slew-v0                                  what an env observes
  flexsat evaluate FlexSat-Vibration-v0 --policy pd --out runs/eval_pd
  flexsat train FlexSat-Vibration-v0 --algo ppo --timesteps 200000 --out runs/ppo_vib
  flexsat viz FlexSat-Slew-v0 --policy lqr --out slew.rrd && flexsat replay slew.rrd

documentation: the README and docs/ (one page per env id, tutorials, API reference)."""

#: the modules that add sub-commands, in the order `flexsat --help` lists them
COMMAND_MODULES = (
    run,            # run (the main job)
    envs,           # envs
    train,          # train
    evaluate,       # evaluate
    benchmark,      # benchmark
    viz,            # viz, replay
    physics,        # physics, bench
)


def build_parser() -> argparse.ArgumentParser:
    """The ``flexsat`` parser with every sub-command."""
    p = Parser(prog="flexsat", description=DESCRIPTION, epilog=EPILOG,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"flexsat_gym {__version__}")
    sub = p.add_subparsers(title="commands", dest="command", required=True, metavar="COMMAND")
    for m in COMMAND_MODULES:
        m.add_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return call_guarded(args.command, args.func, args)
