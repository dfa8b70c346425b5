"""Output paths checked before any work is done (the command lines' ``--out``/``--rerun``)."""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["check_writable", "check_overwrite", "FileKind", "RERUN_RECORDING", "PNG_IMAGE"]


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


@dataclass(frozen=True)
class FileKind:
    """A kind of file a command writes, told by its first bytes: only a file of this kind is
    ever replaced (:func:`check_overwrite`)."""

    name: str
    signature: bytes


#: rerun's ``.rrd`` (FourCC ``RRF2``; the prefix ``RRF`` covers its other versions)
RERUN_RECORDING = FileKind("a rerun recording (.rrd)", b"RRF")
#: a PNG image (the eight-byte PNG signature)
PNG_IMAGE = FileKind("a PNG image", b"\x89PNG\r\n\x1a\n")


def check_overwrite(path: str | os.PathLike, flag: str, force: bool, kind: FileKind) -> Path:
    """``ValueError`` (one line, for the command line) when writing ``path`` would replace a
    file that may not be replaced: any existing file (or link) without ``force``; with ``force``,
    anything that is not a regular file of ``kind`` (its first bytes are ``kind.signature``).
    An empty path is an error too. Nothing is written."""
    if not str(path).strip():
        raise ValueError(f"{flag}: expected a file name, found {str(path)!r}")
    path = Path(path)
    if not (path.exists() or path.is_symlink()):
        return path
    if not force:
        raise ValueError(f"{flag} {str(path)!r} exists; pass --force to replace it")
    if path.is_symlink() or not path.is_file():
        raise ValueError(f"{flag} {str(path)!r} exists and is no regular file; it is never "
                         f"replaced")
    try:
        with open(path, "rb") as f:
            head = f.read(len(kind.signature))
    except OSError as exc:
        raise ValueError(f"{flag} {str(path)!r}: cannot be read ({exc.strerror or exc})") from None
    if head != kind.signature:
        raise ValueError(f"{flag} {str(path)!r} exists and is not {kind.name} (it starts with "
                         f"{head!r}); it is never replaced, not even with --force")
    return path
