"""Progress of long work: training runs in worker processes, long evaluations and recordings.

Two pieces, joined by small JSON files (so they work for any process backend on one machine):

* worker side: :func:`training_callback` (a stable-baselines3 callback) writes
  ``{"label", "done", "total", "t0", "t", "status"}`` to its progress file at most once a
  second, and stops the training (``KeyboardInterrupt``, which :func:`~flexsat_gym.agents.train.train`
  turns into a saved, "interrupted" run) when the board's stop file appears;
* main side: :class:`Board` polls the files and shows every run — steps, steps/s, ETA — redrawn
  in place once a second in a terminal, or as one line at least every ``interval`` seconds
  (default 25, or ``FLEXSAT_PROGRESS_INTERVAL``) when the output is not a terminal (a log
  file, CI).

:class:`~flexsat_gym.util.progress.Meter` (re-exported here) is the same display for one loop in
the current process (an evaluation's or a recording's steps); it stays silent for work that ends
within two seconds.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TextIO

from flexsat_gym.util.files import atomic_write_json
from flexsat_gym.util.progress import Meter, duration, format_row

__all__ = ["Board", "Meter", "Interrupted", "training_callback", "stop_requested", "format_row",
           "ignore_sigint"]

STOP_FILE = "STOP"
#: seconds between progress lines when the output is not a terminal (default 25)
INTERVAL_ENV = "FLEXSAT_PROGRESS_INTERVAL"


class Interrupted(KeyboardInterrupt):
    """Ctrl-C during a long job; ``str(exc)`` says what was kept."""


#: the process that started this worker (recorded by :func:`ignore_sigint`, the initializer of
#: the worker pool); None outside a worker
_PARENT_PID: int | None = None


def ignore_sigint() -> None:
    """Initializer of worker processes: Ctrl-C reaches the main process only, which stops the
    workers through the board's stop file (so each saves its run and exits cleanly).  It also
    records the main process, so a worker stops in the same way when the main process is gone
    (killed by SIGTERM or SIGKILL, its terminal closed): see :func:`parent_gone`."""
    global _PARENT_PID
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _PARENT_PID = os.getppid()


def parent_gone() -> bool:
    """Whether the main process that started this worker has exited (the worker has been
    adopted by another process).  Always False outside a worker."""
    return _PARENT_PID is not None and os.getppid() != _PARENT_PID


def exit_if_orphaned() -> None:
    """End this worker now if its main process is gone: nobody will collect its result, and
    the pool's queues (whose ends every worker holds) would keep it waiting for ever.  Called
    by a worker after each job, once its files are written."""
    if parent_gone():
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


def stop_requested(progress_path: str | os.PathLike | None) -> bool:
    """Whether the board that owns ``progress_path`` asked its workers to stop, or the main
    process that owns the board is gone (then nobody would collect the work)."""
    return progress_path is not None and ((Path(progress_path).parent / STOP_FILE).exists()
                                          or parent_gone())


def training_callback(progress_path: str | os.PathLike, label: str, total: int, every_s: float = 1.0):
    """An SB3 callback that reports training steps to ``progress_path`` (see the module doc)."""
    from stable_baselines3.common.callbacks import BaseCallback  # the train extra

    path = Path(progress_path)

    class ProgressCallback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.t0 = time.time()
            self.last = 0.0
            self.steps0 = 0

        def _report(self, status: str = "running") -> None:
            done = self.model.num_timesteps - self.steps0
            atomic_write_json(path, {"label": label, "done": int(done), "total": int(total), "t0": self.t0,
                               "t": time.time(), "status": status, "pid": os.getpid()})

        def _on_training_start(self) -> None:
            self.steps0 = self.model.num_timesteps
            self._report()

        def _on_step(self) -> bool:
            now = time.monotonic()
            if now - self.last >= every_s:
                self.last = now
                self._report()
                if stop_requested(path):
                    why = "the main process is gone" if parent_gone() else "stop requested"
                    raise KeyboardInterrupt(f"{label}: {why}")
            return True

        def _on_training_end(self) -> None:
            self._report("trained")

    return ProgressCallback()


class Board:
    """Live progress of several runs executed elsewhere (worker processes or this process).

    ``runs``: ``[(label, total_steps), ...]``. Workers report to :meth:`path` ``(label)``;
    :meth:`log` prints a message without breaking the display; :meth:`stop_workers` asks every
    worker to stop; :meth:`finish` marks a run's final status. A context manager: the display
    runs while the block does, and the progress folder is removed at the end."""

    def __init__(self, folder: str | os.PathLike, runs: list[tuple[str, int]], stream: TextIO | None = None,
                 interval: float | None = None, refresh: float = 1.0, tty: bool | None = None,
                 title: str = "training") -> None:
        self.folder = Path(folder)
        self.runs = [(str(label), int(total)) for label, total in runs]
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        self.interval = float(interval if interval is not None else os.environ.get(INTERVAL_ENV, 25.0))
        self.refresh = float(refresh)
        self.title = title
        self.width = max([len(lbl) for lbl, _ in self.runs] + [8])
        self._final: dict[str, tuple[str, float]] = {}
        self._hist: dict[str, list[tuple[float, int]]] = {}
        self._lock = threading.Lock()
        self._drawn = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.t_start = time.time()

    # ------------------------------------------------------------------ worker side
    def path(self, label: str) -> str:
        return str(self.folder / f"{label}.json")

    # ------------------------------------------------------------------ main side
    def __enter__(self) -> Board:
        self.folder.mkdir(parents=True, exist_ok=True)
        (self.folder / STOP_FILE).unlink(missing_ok=True)
        self.t_start = time.time()
        if not self.tty:
            self._emit_line(f"{self.title}: {len(self.runs)} run(s); progress every {self.interval:g} s")
        self._thread = threading.Thread(target=self._loop, name="flexsat-progress", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        with self._lock:
            self._render(final=True)
        shutil.rmtree(self.folder, ignore_errors=True)

    def stop_workers(self) -> None:
        """Ask every worker to stop (they save their run and return)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        (self.folder / STOP_FILE).write_text("stop\n")

    def finish(self, label: str, status: str) -> None:
        st = self.state(label)
        self._final[label] = (status, st.get("t", time.time()) - st.get("t0", self.t_start) if st else 0.0)

    def log(self, msg: str) -> None:
        with self._lock:
            if self.tty:
                self._clear()
            print(msg, file=self.stream, flush=True)
            if self.tty:
                self._render()

    def state(self, label: str) -> dict:
        try:
            return json.loads(Path(self.path(label)).read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return {}

    def rows(self) -> list[str]:
        now = time.time()
        out = []
        for label, total in self.runs:
            st = self.state(label)
            if label in self._final:
                status, took = self._final[label]
                out.append(format_row(label, int(st.get("done", 0)), total, None, status, took, self.width))
                continue
            if not st:
                out.append(format_row(label, 0, total, None, "waiting", None, self.width))
                continue
            done, t = int(st["done"]), float(st["t"])
            h = self._hist.setdefault(label, [])
            if not h or h[-1][0] != t:
                h.append((t, done))
            while len(h) > 2 and h[-1][0] - h[1][0] >= 30.0:   # rate over the last ~30 s
                h.pop(0)
            rate = (h[-1][1] - h[0][1]) / (h[-1][0] - h[0][0]) if len(h) >= 2 and h[-1][0] > h[0][0] else None
            if rate is None and t > st["t0"] and done:
                rate = done / (t - st["t0"])
            if done == 0 and st.get("status") == "running":
                out.append(format_row(label, 0, total, None, "starting", now - st["t0"], self.width))
            else:
                status = st.get("status", "running")
                out.append(format_row(label, done, total, rate, status if status != "running" else "running",
                                      t - st["t0"], self.width))
        return out

    # ------------------------------------------------------------------ drawing
    def _emit_line(self, msg: str) -> None:
        print(msg, file=self.stream, flush=True)

    def _clear(self) -> None:
        if self._drawn:
            self.stream.write(f"\x1b[{self._drawn}F\x1b[J")
            self._drawn = 0

    def _render(self, final: bool = False) -> None:
        rows = self.rows()
        if self.tty:
            self._clear()
            head = f"{self.title} ({duration(time.time() - self.t_start)}):"
            self.stream.write("\n".join([head] + ["  " + r for r in rows]) + "\n")
            self.stream.flush()
            self._drawn = 0 if final else len(rows) + 1
        else:
            stamp = duration(time.time() - self.t_start)
            self._emit_line(f"{self.title} progress at {stamp}: " + " | ".join(" ".join(r.split()) for r in rows))

    def _loop(self) -> None:
        wait = self.refresh if self.tty else self.interval
        if self.tty:
            with self._lock:
                self._render()
        while not self._stop.wait(wait):
            with self._lock:
                self._render()
