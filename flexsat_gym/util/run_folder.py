"""Output folders that commands may create and replace: run folders.

A command writes its results into a run folder: a new folder, built beside its final place and
moved there when the work is done (nothing half-written is left), with a marker file
(:data:`MARKER`) inside. ``--force`` replaces an existing folder only when it carries that
marker, so no command ever deletes a folder it did not write. The working directory, its
parents, the home folder and ``/`` are never replaced, and a symbolic link is refused before
any work starts. While a command works on ``--out`` it holds an exclusive lock beside it: a
second command on the same ``--out`` stops at once with one line.

Names that come from config files and become paths (a benchmark's agent names) are checked by
:func:`check_name` and joined by :func:`child`, which refuses any path that leaves its folder.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .files import check_writable

__all__ = ["MARKER", "RunFolderError", "is_run_folder", "check_out", "claim", "locked", "check_name", "child",
           "run_folder_of"]

#: the marker file inside every run folder (JSON: the package and the command that wrote it)
MARKER = ".flexsat-run.json"
_NAME = re.compile(r"[A-Za-z0-9_.-]+")


class RunFolderError(ValueError):
    """An output folder that may not be created or replaced (a one-line message)."""


def is_run_folder(path: str | os.PathLike) -> bool:
    """True when ``path`` is a real folder (not a link) holding the run-folder marker."""
    p = Path(path)
    return p.is_dir() and not p.is_symlink() and (p / MARKER).is_file()


def run_folder_of(path: str | os.PathLike) -> Path | None:
    """The run folder that holds the file ``path`` directly (its parent, when marked), or None."""
    parent = Path(path).parent
    return parent if is_run_folder(parent) else None


def _protected(out: Path) -> str | None:
    """Why ``out`` may never be replaced, or None."""
    real = out.resolve()
    cwd = Path.cwd().resolve()
    if real == cwd or real in cwd.parents:
        return "is the working directory or one of its parents"
    if real == Path(real.anchor):
        return "is the root folder"
    home = os.environ.get("HOME")
    if home and real == Path(home).resolve():
        return "is the home folder"
    return None


def check_out(out: str | os.PathLike, force: bool, flag: str = "--out") -> Path:
    """Check, before any work, that ``out`` can become this command's run folder; returns it.

    ``RunFolderError`` when it is empty, a symbolic link, a file, a protected folder, an
    existing folder without ``force``, or an existing folder this package did not write."""
    if not os.fspath(out).strip():
        raise RunFolderError(f"{flag}: expected a folder name, found {os.fspath(out)!r}")
    out = Path(out)
    if out.is_symlink():
        raise RunFolderError(f"{flag} {str(out)!r} is a symbolic link; give the folder itself or another {flag}")
    why = _protected(out)
    if why is not None:
        raise RunFolderError(f"{flag} {str(out)!r} {why}; it is never replaced, choose a new folder")
    if out.exists() and not out.is_dir():
        raise RunFolderError(f"{flag} {str(out)!r} is a file, not a folder; choose another {flag}")
    if out.exists() and not force:
        raise RunFolderError(f"output folder {str(out)!r} exists; choose another {flag} or pass --force")
    if out.exists() and not is_run_folder(out):
        raise RunFolderError(f"{flag} {str(out)!r} exists and is not a run folder of this package (no {MARKER} "
                             f"inside); --force replaces only folders it wrote, choose another {flag}")
    check_writable(out, flag)
    return out


def _acquire(path: Path, out: Path, flag: str) -> int:
    """An exclusive lock on the lock file ``path``: its descriptor. The lock is on the file that
    is at ``path`` once locked (a releaser unlinks it while holding it, so a lock taken on an
    unlinked file is retried)."""
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RunFolderError(f"{flag} {str(out)!r} is being written by another flexsat command; "
                                 f"wait for it or choose another {flag}") from None
        try:
            if os.stat(path).st_ino == os.fstat(fd).st_ino:
                return fd
        except FileNotFoundError:
            pass
        os.close(fd)


@contextlib.contextmanager
def locked(out: str | os.PathLike, flag: str = "--out") -> Iterator[None]:
    """An exclusive lock on the output ``out`` (a lock file beside it) while the block runs;
    ``RunFolderError`` at once when another command holds it."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    path = out.parent / f".{out.name}.lock"
    fd = _acquire(path, out, flag)
    try:
        yield
    finally:
        with contextlib.suppress(OSError):
            os.unlink(path)
        os.close(fd)


def _replace(tmp: Path, out: Path, force: bool, flag: str) -> None:
    """Move the finished ``tmp`` to ``out``, replacing a run folder there when ``force``."""
    if not out.exists() and not out.is_symlink():
        os.replace(tmp, out)
        return
    check_out(out, force, flag)          # appeared while working: the same rules as at the start
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.parent))
    os.replace(out, old / out.name)
    os.replace(tmp, out)
    shutil.rmtree(old)


@contextlib.contextmanager
def claim(out: str | os.PathLike, force: bool = False, command: str = "run",
          flag: str = "--out") -> Iterator[Path]:
    """Yield a new folder to write in; on success it becomes ``out`` (with the marker), on error
    it is removed. ``out`` is checked first (:func:`check_out`) and locked while the work runs."""
    out = check_out(out, force, flag)
    with locked(out, flag):
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-", dir=out.parent))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        (tmp / MARKER).write_text(json.dumps({"package": "flexsat_gym", "command": command}) + "\n")
        try:
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        try:
            _replace(tmp, out, force, flag)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise


def check_name(name: object, field: str) -> str:
    """A name that becomes part of a path: letters, digits, ``_``, ``.`` and ``-``, not ``.``
    or ``..``; ``ValueError`` naming ``field`` otherwise."""
    if not isinstance(name, str) or not _NAME.fullmatch(name) or set(name) == {"."}:
        raise ValueError(f"{field}: expected a name of letters, digits, '_', '.' and '-' "
                         f"(not '.' or '..'), found {name!r}")
    return name


def child(folder: str | os.PathLike, *names: str) -> Path:
    """``folder/names...``, each name checked by :func:`check_name`; the path stays inside ``folder``."""
    base = Path(folder)
    path = base.joinpath(*(check_name(n, "name") for n in names))
    if not path.resolve().is_relative_to(base.resolve()):
        raise ValueError(f"{path}: leaves {str(base)!r}")
    return path
