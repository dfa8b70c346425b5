"""Output paths checked before any work is done (the command lines' ``--out``/``--rerun``)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["check_writable"]


def check_writable(path: str | os.PathLike, flag: str, directory_ok: bool = True) -> Path:
    """``ValueError`` (a one-line message for the command line) unless ``path`` can be created:
    its nearest existing ancestor is a folder in which a file can be written (tried with a
    temporary file, removed at once).  Nothing is created.  ``directory_ok=False``: ``path``
    itself must not be an existing folder."""
    path = Path(path)
    if not directory_ok and path.is_dir():
        raise ValueError(f"{flag} {str(path)!r} is a folder; expected a file name")
    base = path.parent
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise ValueError(f"{flag} {str(path)!r}: {str(base)!r} is not a folder")
    try:
        with tempfile.TemporaryFile(dir=base):
            pass
    except OSError as exc:
        raise ValueError(f"{flag} {str(path)!r}: cannot write in {str(base)!r} "
                         f"({exc.strerror or exc})") from None
    return path
