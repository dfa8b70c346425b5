"""The one place that imports rerun (lazily): ``flexsat_gym`` itself never needs it."""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path
from types import ModuleType

#: The rerun-sdk releases whose API this package was written and tested against (the ``viz``
#: extra pins the same range).
SUPPORTED = ">=0.41,<0.42"

INSTALL_HINT = (
    "rerun visualisation needs the optional rerun-sdk dependency: install flexsat-gym[viz] "
    "(pip install 'flexsat-gym[viz]')"
)


class RerunNotInstalledError(ImportError):
    """Asked for rerun (a recorder, ``render_mode="rerun"``, ``flexsat viz``) without rerun-sdk."""


def require_rerun() -> tuple[ModuleType, ModuleType]:
    """Import and return ``(rerun, rerun.blueprint)``, or raise :class:`RerunNotInstalledError`
    with the "install flexsat-gym[viz]" hint."""
    try:
        rr = importlib.import_module("rerun")
        rrb = importlib.import_module("rerun.blueprint")
    except ImportError as exc:   # ModuleNotFoundError, or a broken install
        raise RerunNotInstalledError(f"{INSTALL_HINT} ({exc})") from exc
    return rr, rrb


def rerun_available() -> bool:
    """True when rerun-sdk can be imported (no error raised)."""
    try:
        require_rerun()
    except RerunNotInstalledError:
        return False
    return True


class NoDisplayError(RuntimeError):
    """A native rerun viewer was asked for (``spawn``) where there is no display to show it."""


#: What to do instead of a native viewer, in every "no display" message.
NO_DISPLAY_HINT = (
    "write a recording instead (flexsat viz ... --out FILE.rrd) and open it where there is a "
    "display (flexsat replay FILE.rrd), or in a browser through the web viewer "
    "(flexsat replay FILE.rrd --web prints the URL to open)"
)


def display_problem() -> str | None:
    """Why a native viewer window cannot open here, or None when it can (as far as can be told
    without starting one): on Linux/BSD, neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set, or a
    local X display whose socket does not exist."""
    if not sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")):
        return None
    wayland = os.environ.get("WAYLAND_DISPLAY")
    display = os.environ.get("DISPLAY")
    if not display and not wayland:
        return "no display: neither DISPLAY nor WAYLAND_DISPLAY is set"
    if display and not wayland and display.startswith(":"):
        num = display[1:].split(".")[0]
        if num.isdigit() and not Path(f"/tmp/.X11-unix/X{num}").exists():
            return f"no display: DISPLAY={display} but no X server socket /tmp/.X11-unix/X{num}"
    return None


def check_display(what: str = "the rerun viewer") -> None:
    """Raise :class:`NoDisplayError` (saying what to do instead) when :func:`display_problem`
    finds no display."""
    problem = display_problem()
    if problem is not None:
        raise NoDisplayError(f"cannot start {what} here ({problem}); {NO_DISPLAY_HINT}")
