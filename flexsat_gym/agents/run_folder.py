"""Run folders written atomically (:func:`atomic_dir`) and the JSON files in them
(:func:`write_json`, plain values only: numpy scalars and arrays, paths and non-finite floats
converted by :func:`to_plain`)."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from flexsat_gym.util.files import atomic_write_text, check_writable

from .errors import AgentsError

__all__ = ["check_out", "atomic_dir", "write_json", "to_plain"]


def check_out(out: str | os.PathLike, force: bool = False) -> Path:
    """AgentsError unless ``out`` can become a run folder: not a file, not an existing folder
    (unless ``force``), in a place where it can be written."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise AgentsError(f"--out {str(out)!r} is a file, not a folder; choose another --out")
    if out.exists() and not force:
        raise AgentsError(f"output folder {str(out)!r} exists; choose another --out or pass --force")
    check_writable(out, "--out")
    return out


@contextmanager
def atomic_dir(out: str | os.PathLike, force: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``out`` (checked by :func:`check_out`); on success it
    replaces ``out``, on error it is removed (nothing half-written is left)."""
    out = check_out(out, force)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if out.exists():
        shutil.rmtree(out)
    os.replace(tmp, out)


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
