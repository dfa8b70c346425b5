"""Output paths checked before any work is done (the command lines' ``--out``/``--rerun``), and
files written atomically (a temporary file beside the target, then ``os.replace``)."""

from __future__ import annotations

import json
import os
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["check_writable", "check_overwrite", "FileKind", "RERUN_RECORDING", "PNG_IMAGE", "atomic_write_bytes",
           "atomic_write_text", "atomic_write_json"]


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


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file beside it, renamed over ``path`` at the
    end: a reader sees the old file or the new one, never a part (the temporary file is removed
    on error)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.partial")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8") -> Path:
    """:func:`atomic_write_bytes` of ``text`` encoded with ``encoding``."""
    return atomic_write_bytes(path, text.encode(encoding))


def atomic_write_json(path: str | os.PathLike, data: Any, **dumps_kwargs) -> Path:
    """:func:`atomic_write_text` of ``json.dumps(data, **dumps_kwargs)``."""
    return atomic_write_text(path, json.dumps(data, **dumps_kwargs))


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
