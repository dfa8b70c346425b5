"""``flexsat viz`` / ``flexsat replay``: help texts, argument checking, replay --info/--verify."""

from __future__ import annotations

import numpy as np
import pytest

from flexsat_gym.cli import build_parser, main


def _help(capsys, *argv) -> str:
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--help"])
    assert exc.value.code == 0
    return capsys.readouterr().out


def test_viz_help(capsys):
    out = _help(capsys, "viz")
    for s in ("ENV_ID", "--policy", "PATH|zero|pd|lqr|lqg|shaped|mpc", "--episodes", "--seed",
              "--out", "FILE.rrd", "--spawn", "--exaggeration", "sim_time", "flexsat replay"):
        assert s in out, s


def test_replay_help(capsys):
    out = _help(capsys, "replay")
    assert "FILE.rrd" in out and "--info" in out and "viewer" in out


def test_top_level_lists_commands(capsys):
    out = _help(capsys)
    assert "viz" in out and "replay" in out


def test_viz_argument_types():
    p = build_parser()
    a = p.parse_args(["viz", "FlexSat-Slew-v0", "--policy", "pd", "--episodes", "3", "--seed",
                      "5", "--out", "x.rrd"])
    assert (a.env_id, a.policy, a.episodes, a.seed, a.out, a.spawn) == \
        ("FlexSat-Slew-v0", "pd", 3, 5, "x.rrd", False)
    with pytest.raises(SystemExit):
        p.parse_args(["viz", "FlexSat-Slew-v0", "--episodes", "0"])


def test_replay_missing_file(capsys, tmp_path):
    assert main(["replay", str(tmp_path / "nope.rrd"), "--info"]) == 2
    assert "no such file" in capsys.readouterr().err


def test_replay_info_and_verify(capsys, tmp_path):
    pytest.importorskip("rerun")
    from flexsat_gym.dynamics import HybridModel, kane_spacecraft
    from flexsat_gym.viz import RerunRecorder

    model = HybridModel(kane_spacecraft())
    t = np.arange(0.0, 0.5 + 1e-9, model.dt)
    xs = model.simulate(model.state(omega=(0, 0, 0.02)), t, method="rk4")
    path = tmp_path / "kane.rrd"
    with RerunRecorder(model, env_id="kane", seed=3, policy="free", path=path) as rec:
        for tk, x in zip(t, xs, strict=True):
            rec.log_step(tk, x, np.zeros(3))
    assert main(["replay", str(path), "--info"]) == 0
    out = capsys.readouterr().out
    assert "policy: free" in out and f"sim_time: {len(t)} samples, 0.000 .. 0.500 s" in out
    assert main(["replay", str(path), "--verify"]) == 0   # the installed rerun loads it


def test_spawn_without_a_display_exits_within_10_s(tmp_path, monkeypatch, capsys):
    """`flexsat viz --spawn` on a machine without a display: non-zero exit, at once, saying what
    to do instead; nothing written."""
    import os
    import subprocess
    import sys
    import time

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.chdir(tmp_path)
    t0 = time.monotonic()
    assert main(["viz", "FlexSat-Slew-v0", "--spawn"]) == 2
    assert time.monotonic() - t0 < 10.0
    err = capsys.readouterr().err
    assert "no display" in err and "--out FILE.rrd" in err and "--web" in err
    # the real command line, in a fresh process (its wall time includes Python's start-up and
    # the package import, slow on a loaded machine: bounded loosely here)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = subprocess.run([sys.executable, "-m", "flexsat_gym.cli", "viz", "FlexSat-Slew-v0",
                          "--spawn"], capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 2 and "no display" in out.stderr
    assert list(tmp_path.iterdir()) == []


def _small_recording(path):
    from flexsat_gym.dynamics import HybridModel, kane_spacecraft
    from flexsat_gym.viz import RerunRecorder

    model = HybridModel(kane_spacecraft())
    t = np.arange(0.0, 0.2 + 1e-9, model.dt)
    xs = model.simulate(model.state(omega=(0, 0, 0.02)), t, method="rk4")
    with RerunRecorder(model, env_id="kane", path=path) as rec:
        for tk, x in zip(t, xs, strict=True):
            rec.log_step(tk, x, np.zeros(3))
    return path


def test_replay_starts_its_own_viewer(tmp_path, monkeypatch, capsys):
    """`flexsat replay` runs `rerun --new FILE` (never hands the file to a running viewer);
    without a display it says so and names --web."""
    pytest.importorskip("rerun")
    import subprocess

    from flexsat_gym.viz import rerun_sdk

    path = _small_recording(tmp_path / "k.rrd")
    calls = []
    monkeypatch.setattr(subprocess, "call", lambda cmd, **kw: calls.append(cmd) or 0)
    monkeypatch.setattr(rerun_sdk, "display_problem", lambda: None)
    assert main(["replay", str(path)]) == 0
    assert calls and calls[0][-2:] == ["--new", str(path)]
    assert "new rerun" in capsys.readouterr().err
    monkeypatch.setattr(rerun_sdk, "display_problem", lambda: "no display: test")
    assert main(["replay", str(path)]) == 2
    err = capsys.readouterr().err
    assert "no display" in err and "--web" in err and len(calls) == 1


def test_web_viewer_serves_on_localhost(tmp_path):
    """`flexsat replay --web`'s server: the bundled web viewer over HTTP on 127.0.0.1, the URL
    pointing it at the recording's gRPC proxy on 127.0.0.1."""
    pytest.importorskip("rerun")
    import urllib.parse
    import urllib.request

    from flexsat_gym.viz.web import WebViewer

    path = _small_recording(tmp_path / "k.rrd")
    with WebViewer(path) as web:
        u = urllib.parse.urlparse(web.url)
        assert u.hostname == "127.0.0.1" and u.port == web.web_port
        inner = urllib.parse.parse_qs(u.query)["url"][0]
        assert inner == f"rerun+http://127.0.0.1:{web.grpc_port}/proxy"
        with urllib.request.urlopen(web.url, timeout=10) as r:
            assert r.status == 200 and b"rerun" in r.read().lower()
        assert web.running
    assert not web.running          # the wrapper and the rerun binary it started: both ended
