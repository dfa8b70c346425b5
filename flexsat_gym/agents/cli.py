"""``flexsat train``, ``flexsat evaluate``, ``flexsat benchmark`` (and the ``agents/*.py`` scripts).

Heavy dependencies (stable-baselines3, torch, matplotlib) are imported inside the commands."""

from __future__ import annotations

import argparse
import sys

from .common import AgentsError

COMMANDS = {
    "train": ("train an SB3 agent (ppo, sac, td3) on a FlexSat env", "train"),
    "evaluate": ("evaluate a saved model or a baseline controller: metrics, plots", "evaluate"),
    "benchmark": ("algorithms x seeds x tasks plus every baseline: markdown table, learning curves", "benchmark"),
}


def _module(name: str):
    import importlib

    return importlib.import_module(f"flexsat_gym.agents.{COMMANDS[name][1]}")


def _guarded_call(name: str, fn, args: argparse.Namespace) -> int:
    """``fn(args)`` with user errors printed as one line (exit status 2)."""
    try:
        return int(fn(args) or 0)
    except AgentsError as exc:
        print(f"flexsat {name}: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    except ImportError as exc:
        print(f"flexsat {name}: error: {exc}; install the train extra: pip install 'flexsat-gym[train]'",
              file=sys.stderr)
        return 2
    except Exception as exc:
        from flexsat_gym.cli import user_error_line

        line = user_error_line(exc)
        if line is None:
            raise
        print(f"flexsat {name}: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        from .progress import Interrupted

        detail = f": {exc}" if isinstance(exc, Interrupted) and str(exc) else ""
        print(f"\nflexsat {name}: interrupted{detail}", file=sys.stderr)
        return 130


def _guarded(name: str):
    def func(args: argparse.Namespace) -> int:
        return _guarded_call(name, _module(name).run, args)
    return func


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
