"""``flexsat train``, ``flexsat evaluate``, ``flexsat benchmark`` (and the ``agents/*.py`` scripts).

The commands' arguments and ``run`` functions live with the work in :mod:`flexsat_gym.agents`.

Heavy dependencies (stable-baselines3, torch, matplotlib) are imported inside the commands."""

from __future__ import annotations

import argparse

from .errors import call_guarded

COMMANDS = {
    "train": ("train an SB3 agent (ppo, sac, td3) on a FlexSat env", "train"),
    "evaluate": ("evaluate a saved model or a baseline controller: metrics, plots", "evaluate"),
    "benchmark": ("algorithms x seeds x tasks plus every baseline: markdown table, learning curves", "benchmark"),
}


def _module(name: str):
    import importlib

    return importlib.import_module(f"flexsat_gym.agents.{COMMANDS[name][1]}")


def _guarded(name: str):
    def command(args: argparse.Namespace) -> int:
        return call_guarded(name, _module(name).run, args, extra="train")
    return command


def add_commands(subparsers) -> None:
    for name, (help_, _) in COMMANDS.items():
        mod = _module(name)
        p = subparsers.add_parser(name, help=help_, description=mod.DESCRIPTION,
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
        mod.add_arguments(p)
        p.set_defaults(func=_guarded(name))


def run_main(name: str, argv: list[str] | None = None) -> int:
    """Entry point of ``agents/<name>.py``: the sub-command on its own."""
    mod = _module(name)
    p = argparse.ArgumentParser(prog=f"flexsat {name}", description=mod.DESCRIPTION,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    mod.add_arguments(p)
    args = p.parse_args(argv)
    return _guarded(name)(args)
