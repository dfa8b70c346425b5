"""Every server the package starts listens on 127.0.0.1 only, and ``flexsat replay --web``
stops its server on SIGINT, SIGTERM and SIGHUP."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rerun")
psutil = pytest.importorskip("psutil")

from flexsat_gym.viz import rerun_sdk  # noqa: E402
from flexsat_gym.viz.web import WebViewer, free_port  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def _recording(path: Path) -> Path:
    from flexsat_gym.dynamics import HybridModel, kane_spacecraft
    from flexsat_gym.viz import RerunRecorder

    model = HybridModel(kane_spacecraft())
    t = np.arange(0.0, 0.2 + 1e-9, model.dt)
    xs = model.simulate(model.state(omega=(0, 0, 0.02)), t, method="rk4")
    with RerunRecorder(model, env_id="kane", path=path) as rec:
        for tk, x in zip(t, xs, strict=True):
            rec.log_step(tk, x, np.zeros(3))
    return path


def listen_addresses(port: int) -> set[str]:
    """The local addresses that listen on TCP ``port`` (from /proc/net/tcp and tcp6)."""
    found = set()
    for name in ("tcp", "tcp6"):
        f = Path(f"/proc/net/{name}")
        if not f.exists():
            continue
        for line in f.read_text().splitlines()[1:]:
            cols = line.split()
            addr, p = cols[1].split(":")
            if cols[3] == "0A" and int(p, 16) == port:        # 0A: LISTEN
                if name == "tcp":
                    found.add(".".join(str(b) for b in reversed(bytes.fromhex(addr))))
                else:
                    found.add("::" if int(addr, 16) == 0 else addr)
    return found


def _wait_listening(port: int, timeout: float = 30.0) -> set[str]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got = listen_addresses(port)
        if got:
            return got
        time.sleep(0.1)
    return set()


pytestmark = pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs /proc/net/tcp")


def test_web_viewer_binds_localhost_only(tmp_path):
    with WebViewer(_recording(tmp_path / "k.rrd")) as web:
        assert listen_addresses(web.web_port) == {"127.0.0.1"}
        assert _wait_listening(web.grpc_port) == {"127.0.0.1"}
    assert not listen_addresses(web.web_port) and not listen_addresses(web.grpc_port)


def _fake_rerun(bin_dir: Path) -> None:
    """A ``rerun`` on PATH that starts the real rerun binary's gRPC server (no window) with the
    arguments a viewer spawn passes: it listens where the viewer would."""
    real = Path(sys.executable).with_name("rerun")
    if not real.exists():
        pytest.skip("no rerun executable next to the interpreter")
    script = bin_dir / "rerun"
    script.write_text(f"#!/bin/sh\necho \"$@\" > {bin_dir / 'args'}\n"
                      f"exec {real} \"$@\" --serve-grpc >/dev/null 2>&1\n")
    script.chmod(0o755)


def _kill_listener(port: int) -> None:
    for c in psutil.net_connections(kind="tcp"):
        if c.laddr and c.laddr.port == port and c.status == psutil.CONN_LISTEN and c.pid:
            os.kill(c.pid, signal.SIGKILL)


def test_spawned_viewer_binds_localhost_only(tmp_path, monkeypatch):
    """``spawn=True`` (``flexsat viz --spawn``, the recording wrapper, render_mode="rerun")
    starts the viewer's server on 127.0.0.1."""
    from flexsat_gym.dynamics import HybridModel, kane_spacecraft
    from flexsat_gym.viz import RerunRecorder

    _fake_rerun(tmp_path)
    monkeypatch.setenv("PATH", f"{tmp_path}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("WAYLAND_DISPLAY", "wayland-test")
    monkeypatch.delenv("_RERUN_TEST_FORCE_SAVE", raising=False)
    port = free_port()
    monkeypatch.setattr(rerun_sdk, "VIEWER_PORT", port, raising=False)
    model = HybridModel(kane_spacecraft())
    used = None
    try:
        with RerunRecorder(model, env_id="kane", spawn=True, path=tmp_path / "s.rrd") as rec:
            rec.log_step(0.0, model.state(), np.zeros(3))
            args = (tmp_path / "args").read_text().split()
            used = int(next(a for a in args if a.startswith("--port=")).split("=")[1])
            assert _wait_listening(used) == {"127.0.0.1"}
    finally:
        if used is not None:
            _kill_listener(used)


def test_replay_viewer_binds_localhost(tmp_path, monkeypatch):
    """``flexsat replay FILE.rrd`` starts the native viewer with its server on 127.0.0.1."""
    from flexsat_gym.cli import main

    rec = _recording(tmp_path / "k.rrd")
    calls = []
    monkeypatch.setattr(subprocess, "call", lambda cmd, **kw: calls.append(cmd) or 0)
    monkeypatch.setattr(rerun_sdk, "display_problem", lambda: None)
    assert main(["replay", str(rec)]) == 0
    cmd = calls[0]
    assert "--bind" in cmd and cmd[cmd.index("--bind") + 1] == "127.0.0.1"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_replay_web_stops_on_terminating_signals(tmp_path, sig):
    rec = _recording(tmp_path / "rec.rrd")
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "flexsat_gym.cli", "replay", str(rec), "--web",
                             "--web-port", str(port)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=REPO,
                            # started with SIGINT ignored, as the child of a process that ignores
                            # it (a background job): the signal must still stop the server
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    grpc_port = None
    try:
        url = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and url is None:
            line = proc.stdout.readline()
            if not line:
                break
            if line.strip().startswith("open http"):
                url = line.split()[1]
        assert url is not None, proc.stderr.read() if proc.poll() is not None else "no URL"
        inner = urllib.parse.parse_qs(urllib.parse.urlparse(url).query)["url"][0]
        grpc_port = urllib.parse.urlparse(inner).port
        assert listen_addresses(port) == {"127.0.0.1"}
        t0 = time.monotonic()
        proc.send_signal(sig)
        proc.wait(timeout=30)           # seconds when idle; a loaded 2-core machine is slower
        assert time.monotonic() - t0 < 30
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and (listen_addresses(port) or
                                               listen_addresses(grpc_port)):
            time.sleep(0.1)
        assert not listen_addresses(port), "the web viewer still listens"
        assert not listen_addresses(grpc_port), "the gRPC server still listens"
    finally:
        if proc.poll() is None:
            proc.kill()
        for p in (port, grpc_port):
            if p is not None:
                _kill_listener(p)
