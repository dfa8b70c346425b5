"""The user error of the agents (:class:`AgentsError`) and the "did you mean" message of a
name that is not one of the expected ones (:func:`suggest`)."""

from __future__ import annotations

import difflib

__all__ = ["AgentsError", "suggest"]


class AgentsError(Exception):
    """A user error of the agents commands: printed without a traceback, exit status 2."""


def suggest(name: str, options, what: str) -> str:
    """'unknown X 'name'; expected one of ...; did you mean '...'?'"""
    options = list(options)
    hint = difflib.get_close_matches(name, options, n=1, cutoff=0.5)
    if not hint:
        low = {o.lower(): o for o in options}
        hint = difflib.get_close_matches(name.lower(), list(low), n=1, cutoff=0.5)
        hint = [low[h] for h in hint]
    msg = f"unknown {what} {name!r}; expected one of: {', '.join(options)}"
    return msg + (f" — did you mean {hint[0]!r}?" if hint else "")
