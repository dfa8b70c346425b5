"""One progress line for long loops (used by evaluations, recordings and the training board of
:mod:`flexsat_gym.agents.progress`): steps done of the total, steps/s and ETA.

In a terminal the line is redrawn in place; otherwise (a log file, CI) a line is printed at
least every ``interval`` seconds.  :class:`CompileNotice` says on stderr when numba is about to
compile kernels that its on-disk cache does not hold yet (the first run on a machine).  Standard
library only, so every sub-package may use it."""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import TextIO

__all__ = ["Meter", "duration", "format_row", "CompileNotice", "QUIET_COMPILE_ENV", "cache_is_cold"]

#: set to 1 to silence :class:`CompileNotice`
QUIET_COMPILE_ENV = "FLEXSAT_QUIET_COMPILE"


def duration(s: float | None) -> str:
    if s is None or s != s or s == float("inf"):
        return "?"
    s = int(round(s))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m{s % 60:02d}s"
    return f"{s // 3600}h{(s % 3600) // 60:02d}m"


def format_row(label: str, done: int, total: int, rate: float | None, status: str = "running",
               elapsed: float | None = None, width: int = 28, unit: str = "steps") -> str:
    """One line: label, bar, done/total, percent, rate, ETA (or the final status)."""
    frac = min(max(done / total, 0.0), 1.0) if total else 0.0
    bar = "#" * int(round(20 * frac))
    head = f"{label:<{width}} [{bar:<20}] {done:>10,}/{total:,} {unit} {100 * frac:3.0f}%"
    if status == "waiting":
        return f"{label:<{width}} waiting"
    if status == "starting":
        return f"{label:<{width}} starting ({duration(elapsed)})"
    if status != "running":
        return f"{head}  {status} in {duration(elapsed)}"
    eta = (total - done) / rate if rate and rate > 0 else None
    r = f"{rate:,.0f} {unit}/s" if rate else f"? {unit}/s"
    return f"{head}  {r}  ETA {duration(eta)}"


class Meter(contextlib.AbstractContextManager):
    """Progress of one loop in this process (``update(n)`` after each unit of work).

    In a terminal one line is redrawn at most twice a second; otherwise a line is printed every
    ``interval`` seconds. Nothing is shown for work that ends within ``quiet_s`` seconds."""

    def __init__(self, label: str, total: int, unit: str = "steps", stream: TextIO | None = None,
                 interval: float = 25.0, quiet_s: float = 2.0, tty: bool | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.label, self.total, self.unit = label, int(total), unit
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.interval, self.quiet_s, self.clock = float(interval), float(quiet_s), clock
        self.done = 0
        self.t0 = clock()
        self.last = self.t0
        self.shown = False

    def __exit__(self, *exc) -> None:     # (``__enter__`` returns the meter)
        self.close()

    def line(self) -> str:
        el = self.clock() - self.t0
        rate = self.done / el if el > 0 else None
        return format_row(self.label, self.done, self.total, rate, "running", el, len(self.label), self.unit)

    def update(self, n: int = 1) -> None:
        self.done += n
        now = self.clock()
        if now - self.t0 < self.quiet_s:
            return
        if self.tty and (now - self.last >= 0.5 or not self.shown):
            self.stream.write("\r\x1b[2K" + self.line())
            self.stream.flush()
            self.last, self.shown = now, True
        elif not self.tty and (now - self.last >= self.interval or not self.shown):
            print(self.line(), file=self.stream, flush=True)
            self.last, self.shown = now, True

    def close(self) -> None:
        if self.shown:
            el = self.clock() - self.t0
            end = format_row(self.label, self.done, self.total, None, "done", el, len(self.label), self.unit)
            self.stream.write(("\r\x1b[2K" if self.tty else "") + end + "\n")
            self.stream.flush()
            self.shown = False


def cache_is_cold(dispatcher) -> bool | None:
    """Whether calling numba ``dispatcher`` will compile it: ``False`` when it is compiled in
    this process or its on-disk cache index holds code for this machine, ``True`` when that
    index is missing, stale (numba drops an index whose source file changed) or for another
    CPU, ``None`` when that cannot be told (no cache, another numba layout)."""
    if not hasattr(dispatcher, "py_func"):        # not a numba dispatcher (e.g. NUMBA_DISABLE_JIT)
        return False
    if dispatcher.signatures:
        return False
    try:
        index = dispatcher._cache._cache_file._load_index()
        magic = dispatcher.targetctx.codegen().magic_tuple()
    except Exception:                              # noqa: BLE001 (numba internals: unknown, not an error)
        return None
    return not any(isinstance(k, tuple) and len(k) > 1 and k[1] == magic for k in index)


class CompileNotice(contextlib.AbstractContextManager):
    """Around the first call of numba kernels: if one of ``kernels`` (pairs of a dispatcher and
    its approximate compile time [s]) is not cached for this machine, one line on stderr says
    what compiles, that it happens once and about how long it takes, and a second line the
    time it took.  Silent when the cache is warm, inside another notice, or with
    ``FLEXSAT_QUIET_COMPILE=1``.  When the cache cannot be inspected, the line comes only if the
    call is still running after ``after_s`` seconds.  ``also``: kernels the call may compile
    too (pairs as in ``kernels``), counted in the estimate when cold but never a reason for the
    line by themselves (a kernel that is not called stays cold: it must not bring the line
    back in every process)."""

    _showing = 0   # notices shown or pending: one inside them says nothing more
    _lock = threading.Lock()

    def __init__(self, what: str, kernels: Sequence[tuple[object, float]], stream: TextIO | None = None,
                 after_s: float = 1.0, also: Sequence[tuple[object, float]] = ()) -> None:
        self.what, self.kernels, self.after_s = what, tuple(kernels), float(after_s)
        self.also = tuple(also)
        self.stream = stream
        self.shown = False
        self.timer: threading.Timer | None = None

    def _say(self, estimate: float) -> None:
        with CompileNotice._lock:
            if self.shown is None:                 # the call returned first
                return
            print(f"flexsat_gym: compiling {self.what} for this machine (once; cached afterwards, "
                  f"about {duration(estimate)})...", file=self.stream or sys.stderr, flush=True)
            self.shown = True

    def __enter__(self) -> CompileNotice:
        self.t0 = time.monotonic()
        self.counted = False
        if CompileNotice._showing or os.environ.get(QUIET_COMPILE_ENV, "").strip() not in ("", "0"):
            return self
        cold = [(cache_is_cold(d), s) for d, s in self.kernels]
        estimate = sum(s for c, s in cold if c is not False)
        estimate += sum(s for d, s in self.also if cache_is_cold(d) is not False)
        if any(c for c, _ in cold) or any(c is None for c, _ in cold):
            with CompileNotice._lock:
                CompileNotice._showing += 1
            self.counted = True
        if any(c for c, _ in cold):
            self._say(estimate)
        elif self.counted:
            self.timer = threading.Timer(self.after_s, self._say, (estimate,))
            self.timer.daemon = True
            self.timer.start()
        return self

    def __exit__(self, *exc) -> None:
        if self.timer is not None:
            self.timer.cancel()
        with CompileNotice._lock:
            CompileNotice._showing -= self.counted
            shown, self.shown = self.shown, None
        if shown:
            print(f"flexsat_gym: compiled {self.what} in {time.monotonic() - self.t0:.1f} s",
                  file=self.stream or sys.stderr, flush=True)
