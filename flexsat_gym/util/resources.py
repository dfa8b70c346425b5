"""The configuration files that ship with the package (``flexsat_gym/configs/``: spacecraft and
env presets, hyperparameters, the benchmark config). A checkout's ``configs/`` is a link to the
same folder, so there is one copy and one lookup: :func:`shipped_config`."""

from __future__ import annotations

import os
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path

__all__ = ["shipped_config", "config_path"]


def shipped_config(*parts: str) -> Traversable:
    """``flexsat_gym/configs/<parts...>`` as installed (a wheel or a checkout)."""
    return resources.files("flexsat_gym").joinpath("configs", *parts)


def config_path(path: str | os.PathLike) -> Path:
    """``path`` if it exists; else a ``configs/...`` path names the shipped file (so the defaults
    work from a wheel install, in any working directory)."""
    p = Path(path)
    if p.exists() or p.is_absolute() or not p.parts or p.parts[0] != "configs":
        return p
    shipped = Path(str(shipped_config(*p.parts[1:])))
    return shipped if shipped.exists() else p
