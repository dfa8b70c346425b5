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


#: the only address a server this package starts listens on (rerun's default is 0.0.0.0, every
#: interface, and its gRPC proxy has no authentication)
LOCAL_HOST = "127.0.0.1"
#: the port of a spawned native viewer (rerun's default: a second spawn reuses the viewer)
VIEWER_PORT = 9876


def viewer_command(path: str | os.PathLike) -> list[str]:
    """The command line of a new native rerun viewer of its own on ``path`` (``--new``: without
    it, rerun hands the file to any viewer already listening on port 9876 and exits), its
    server bound to :data:`LOCAL_HOST`."""
    return [sys.executable, "-m", "rerun_cli", "--bind", LOCAL_HOST, "--new", str(path)]


def spawn_viewer(port: int | None = None) -> str:
    """Start a native rerun viewer listening on ``LOCAL_HOST:port`` (default
    :data:`VIEWER_PORT`) as ``rerun.spawn`` does (which cannot choose the address), unless one
    already listens there; returns the gRPC URL to stream to."""
    require_rerun()
    import rerun_bindings  # with rerun-sdk (the viz extra)

    port = VIEWER_PORT if port is None else int(port)
    rerun_bindings.spawn(port=port, memory_limit="75%", server_memory_limit="1GiB",
                         hide_welcome_screen=False, detach_process=True,
                         executable_name="rerun", executable_path=None,
                         extra_args=["--bind", LOCAL_HOST],
                         extra_env=[("RERUN_APP_ONLY", "true")])
    return f"rerun+http://{LOCAL_HOST}:{port}/proxy"
