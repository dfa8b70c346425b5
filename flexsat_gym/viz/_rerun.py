"""The one place that imports rerun (lazily): ``flexsat_gym`` itself never needs it."""

from __future__ import annotations

import importlib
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
