"""The one error boundary of the ``flexsat`` commands: a user error (a bad file, path, value or
env id) is one line on stderr and exit status 2; Ctrl-C is exit status 130; anything else is a
bug and keeps its traceback."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

__all__ = ["user_error_line", "guarded", "call_guarded"]


def user_error_line(exc: BaseException) -> str | None:
    """The one-line message of a user error, or None for anything else (a bug, which keeps its
    traceback). ``FLEXSAT_TRACEBACK=1`` shows tracebacks of user errors too."""
    if os.environ.get("FLEXSAT_TRACEBACK"):
        return None
    user = [ValueError, OSError]
    for mod, name in (("gymnasium.error", "Error"), ("yaml", "YAMLError"), ("pickle", "UnpicklingError"),
                      ("zipfile", "BadZipFile"), ("flexsat_gym.agents.errors", "AgentsError")):
        m = sys.modules.get(mod)
        if m is not None:
            user.append(getattr(m, name))
    if not isinstance(exc, tuple(user)):
        return None
    msg = " ".join(str(exc).split()) or type(exc).__name__
    return msg if isinstance(exc, (ValueError, OSError)) or "Agents" in type(exc).__name__ \
        else f"{type(exc).__name__}: {msg}"


def call_guarded(name: str, fn: Callable[[argparse.Namespace], int | None], args: argparse.Namespace,
                 extra: str = "all") -> int:
    """``fn(args)`` behind the boundary; ``name`` is the command in the message, ``extra`` the
    install extra that a missing optional dependency names."""
    try:
        return int(fn(args) or 0)
    except ImportError as exc:
        if os.environ.get("FLEXSAT_TRACEBACK"):
            raise
        print(f"flexsat {name}: error: {exc}; install the {extra} extra: pip install 'flexsat-gym[{extra}]'",
              file=sys.stderr)
        return 2
    except Exception as exc:
        line = user_error_line(exc)
        if line is None:
            raise
        print(f"flexsat {name}: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        detail = f": {exc}" if str(exc) else ""
        print(f"\nflexsat {name}: interrupted{detail}", file=sys.stderr)
        return 130


def guarded(name: str, fn: Callable[[argparse.Namespace], int | None],
            extra: str = "all") -> Callable[[argparse.Namespace], int]:
    """``fn`` as a command function behind the boundary."""
    def command(args: argparse.Namespace) -> int:
        return call_guarded(name, fn, args, extra)
    return command
