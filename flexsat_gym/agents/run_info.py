"""What a run records about where it ran: the hardware, package versions, the command line and
the code's git state."""

from __future__ import annotations

import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path

__all__ = ["hardware", "versions", "command_line", "git_state"]


def hardware() -> str:
    """One line: CPU model, cores usable, Python version."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    return f"{cpu}, {cores} CPU cores, Python {platform.python_version()}"


def versions() -> dict[str, str]:
    """Versions of Python and of the packages a run depends on (those installed)."""
    out = {"python": platform.python_version()}
    for mod in ("flexsat_gym", "numpy", "gymnasium", "stable_baselines3", "torch"):
        try:
            out[mod] = getattr(__import__(mod), "__version__", "?")
        except ImportError:
            pass
    return out


def command_line() -> str:
    """This process's command line, shell-quoted."""
    return " ".join(shlex.quote(a) for a in [Path(sys.argv[0]).name, *sys.argv[1:]])


def git_state() -> str:
    """``<commit>`` of the checkout, with ``+ uncommitted changes in ...`` when the package is
    modified (so that results name the code that produced them); '' outside a checkout."""
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "flexsat_gym"], cwd=root,
                               capture_output=True, text=True, timeout=10).stdout.split("\n")
    except (OSError, subprocess.SubprocessError):
        return ""
    if not head:
        return ""
    files = sorted({ln[3:].strip() for ln in dirty if ln.strip() and ln[:2].strip() == "M"})
    return head + (f" + uncommitted changes in {', '.join(files)}" if files else "")
