"""Serve a recording to a browser with the web viewer bundled in rerun-sdk: :class:`WebViewer`.

``rerun --serve-web FILE.rrd`` loads the file into a gRPC server and hosts the web viewer over
HTTP; both listen on 127.0.0.1 only, on free ports unless given. The URL to open is
``http://127.0.0.1:<web port>/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A<grpc port>%2Fproxy``::

    with WebViewer("slew.rrd") as web:
        print(web.url)          # open it in a browser; the server stops at the end of the block
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.parse
import urllib.request
from collections.abc import Iterator
from pathlib import Path

from .rerun_sdk import LOCAL_HOST

__all__ = ["WebViewer", "free_port", "StopSignal", "stop_on_signals", "TERMINATING_SIGNALS"]

HOST = LOCAL_HOST
#: the signals that stop a served viewer (as Ctrl-C does): SIGINT, SIGTERM, SIGHUP
TERMINATING_SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP")
                            if hasattr(signal, n))


class StopSignal(Exception):
    """A terminating signal arrived (raised by :func:`stop_on_signals`' handlers)."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"signal {signum}")
        self.signum = int(signum)


@contextlib.contextmanager
def stop_on_signals() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`StopSignal` and SIGINT raises
    KeyboardInterrupt (also when the process started with SIGINT ignored, as a child of a
    process that ignores it does), so that ``finally`` blocks and handlers stop the servers
    started; the previous handlers come back at the end. Only the main thread can set
    handlers: elsewhere the block changes nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def raise_stop(signum, frame):
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise StopSignal(signum)

    old = {sig: signal.signal(sig, raise_stop) for sig in TERMINATING_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


class WebViewer:
    """``rerun --serve-web`` on one recording, bound to 127.0.0.1 (a child process).

    Args:
        path: the ``.rrd`` file.
        web_port: HTTP port of the web viewer (default: a free one).
        grpc_port: port of the gRPC server the viewer reads the recording from (default: free).
        startup_timeout: seconds to wait for the web viewer to answer.
    """

    def __init__(self, path: str | Path, web_port: int | None = None,
                 grpc_port: int | None = None, startup_timeout: float = 30.0) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"WebViewer: no such file: {self.path}")
        self.web_port = int(web_port) if web_port else free_port()
        self.grpc_port = int(grpc_port) if grpc_port else free_port()
        self.startup_timeout = float(startup_timeout)
        self.proc: subprocess.Popen | None = None

    @property
    def url(self) -> str:
        """The address to open in a browser."""
        grpc = f"rerun+http://{HOST}:{self.grpc_port}/proxy"
        return f"http://{HOST}:{self.web_port}/?url={urllib.parse.quote(grpc, safe='')}"

    def url_at(self, timeline: str, seconds: float) -> str:
        """:attr:`url` with the time cursor at ``seconds`` on a duration ``timeline`` (the
        viewer URL's ``#when=`` fragment)."""
        grpc = f"rerun+http://{HOST}:{self.grpc_port}/proxy#when={timeline}@{float(seconds):g}s"
        return f"http://{HOST}:{self.web_port}/?url={urllib.parse.quote(grpc, safe='')}"

    def command(self) -> list[str]:
        return [sys.executable, "-m", "rerun_cli", "--serve-web", "--bind", HOST,
                "--web-viewer-port", str(self.web_port), "--port", str(self.grpc_port),
                str(self.path)]

    def start(self) -> WebViewer:
        """Start the server and wait until the web viewer answers (RuntimeError if it does not)."""
        # its own process group: `python -m rerun_cli` starts the rerun binary as a child, and
        # stop() must end both
        self.proc = subprocess.Popen(self.command(), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True,
                                     start_new_session=os.name == "posix")
        try:
            return self._wait_ready()
        except BaseException:    # a signal or Ctrl-C while starting: no server left behind
            self.stop()
            raise

    def _wait_ready(self) -> WebViewer:
        """Poll the web viewer until it answers (RuntimeError when the server exits or the
        start-up time runs out)."""
        deadline = time.monotonic() + self.startup_timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                err = self.proc.stderr.read() if self.proc.stderr else ""
                raise RuntimeError(f"rerun --serve-web exited with code {self.proc.returncode}: "
                                   f"{err.strip()[-2000:]}")
            try:
                with urllib.request.urlopen(f"http://{HOST}:{self.web_port}/", timeout=2):
                    return self
            except (urllib.error.URLError, OSError):
                time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"rerun --serve-web did not answer on {HOST}:{self.web_port} within "
                           f"{self.startup_timeout:g} s")

    def stop(self) -> None:
        """Stop the server (idempotent)."""
        if self.proc is not None:
            self._signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._signal(signal.SIGKILL)
                self.proc.wait()
            if os.name == "posix":           # the group's other members (the rerun binary)
                self._signal(signal.SIGKILL)
                deadline = time.monotonic() + 5.0
                while self.running and time.monotonic() < deadline:
                    time.sleep(0.05)
        if self.proc is not None and self.proc.stderr is not None:
            self.proc.stderr.close()

    def _signal(self, sig) -> None:
        """Send ``sig`` to the server's process group (POSIX) or the process."""
        try:
            if os.name == "posix":
                os.killpg(self.proc.pid, sig)
            elif self.proc.poll() is None:
                self.proc.terminate()
        except (ProcessLookupError, PermissionError):
            pass

    @property
    def running(self) -> bool:
        """Whether any process of the server is still alive."""
        if self.proc is None:
            return False
        if os.name != "posix":
            return self.proc.poll() is None
        try:
            os.killpg(self.proc.pid, 0)
        except ProcessLookupError:
            return False
        return True

    def wait(self) -> int:
        """Block until the server exits; its exit code. A terminating signal stops it first
        (:data:`TERMINATING_SIGNALS`): 0 after Ctrl-C (SIGINT), 128 + the signal's number after
        SIGTERM or SIGHUP."""
        assert self.proc is not None
        try:
            with stop_on_signals():
                return self.proc.wait()
        except KeyboardInterrupt:
            return 0
        except StopSignal as stop:
            return 128 + stop.signum
        finally:
            self.stop()

    def __enter__(self) -> WebViewer:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
