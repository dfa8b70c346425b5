"""The agents' outputs: run folders claimed atomically (:func:`atomic_dir`) and the JSON files in them
(:func:`write_json`, plain values only: numpy scalars and arrays, paths and non-finite floats
converted by :func:`to_plain`)."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from flexsat_gym.util import run_folder
from flexsat_gym.util.files import atomic_write_text
from flexsat_gym.util.run_folder import RunFolderError

from .errors import AgentsError

__all__ = ["check_out", "atomic_dir", "write_json", "to_plain"]


def check_out(out: str | os.PathLike, force: bool = False) -> Path:
    """AgentsError unless ``out`` can become this command's run folder
    (:func:`flexsat_gym.util.run_folder.check_out`: a new folder, or with ``force`` a run folder
    this package wrote; never the working directory, its parents, $HOME, / or a link)."""
    try:
        return run_folder.check_out(out, force)
    except RunFolderError as exc:
        raise AgentsError(str(exc)) from None


@contextmanager
def atomic_dir(out: str | os.PathLike, force: bool = False, command: str = "run") -> Iterator[Path]:
    """Yield a new folder to write in (:func:`flexsat_gym.util.run_folder.claim`, which checks
    ``out`` first and locks it): on success it becomes the run folder ``out``, with the marker;
    on error it is removed, and nothing half-written is left."""
    try:
        with run_folder.claim(out, force, command) as tmp:
            yield tmp
    except RunFolderError as exc:
        raise AgentsError(str(exc)) from None


def write_json(path: str | os.PathLike, data: Any) -> None:
    """``data`` (made plain) as indented JSON, written atomically."""
    atomic_write_text(path, json.dumps(to_plain(data), indent=2, allow_nan=False) + "\n")


def to_plain(v):
    """``v`` with numpy values, paths and tuples as JSON values (non-finite floats: None)."""
    if isinstance(v, dict):
        return {str(k): to_plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [to_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return to_plain(v.tolist())
    if isinstance(v, (np.floating, float)):
        f = float(v)
        return f if np.isfinite(f) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, Path):
        return str(v)
    return v
