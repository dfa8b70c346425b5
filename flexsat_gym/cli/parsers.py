"""The argument parsers of the ``flexsat`` commands: bad arguments are one line on stderr
(:class:`Parser`); a :class:`Command` is one sub-command (its texts, arguments and ``run``),
added to the ``flexsat`` parser or run on its own (the ``agents/*.py`` scripts)."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass

from .errors import guarded

__all__ = ["Parser", "Command", "add_command", "run_script"]


class Parser(argparse.ArgumentParser):
    """Bad arguments are one line on stderr, exit status 2 (no usage block); the sub-command
    parsers are of this class too."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        """As argparse does, then: an empty value given for an argument (``--rerun ''``) is an
        error; argparse would take it and the command would quietly ignore it."""
        ns, extras = super().parse_known_args(args, namespace)
        for a in self._actions:
            v = getattr(ns, a.dest, None) if a.dest else None
            given = v if isinstance(v, list) else [v]
            if v != a.default and any(isinstance(x, str) and not x.strip() for x in given):
                name = "/".join(a.option_strings) or a.metavar or a.dest
                self.error(f"argument {name}: expected a value, found an empty string")
        return ns, extras


def add_command(subparsers, name: str, help_: str, description: str,
                add_arguments: Callable[[argparse.ArgumentParser], None],
                run: Callable[[argparse.Namespace], int], extra: str = "all") -> argparse.ArgumentParser:
    """The sub-command ``name`` (its ``run`` behind the error boundary; ``extra``: the install
    extra a missing optional dependency names)."""
    p = subparsers.add_parser(name, help=help_, description=description,
                              formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    p.set_defaults(func=guarded(name, run, extra))
    return p


def run_script(name: str, description: str, add_arguments: Callable[[argparse.ArgumentParser], None],
               run: Callable[[argparse.Namespace], int], argv: list[str] | None = None,
               extra: str = "all") -> int:
    """The command ``flexsat <name>`` on its own (the entry point of ``agents/<name>.py``)."""
    p = Parser(prog=f"flexsat {name}", description=description,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    add_arguments(p)
    return guarded(name, run, extra)(p.parse_args(argv))


@dataclass(frozen=True)
class Command:
    """One sub-command: ``name``, its one-line ``help`` and ``description``, ``add_arguments``,
    ``run`` (behind the error boundary; ``extra``: the install extra a missing optional
    dependency names)."""

    name: str
    help: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    extra: str = "all"

    def add_to(self, subparsers) -> argparse.ArgumentParser:
        """Add the command to the ``flexsat`` parser's sub-commands."""
        return add_command(subparsers, self.name, self.help, self.description, self.add_arguments, self.run,
                           self.extra)

    def main(self, argv: list[str] | None = None) -> int:
        """Run the command on its own (``argv``: its arguments)."""
        return run_script(self.name, self.description, self.add_arguments, self.run, argv, self.extra)
