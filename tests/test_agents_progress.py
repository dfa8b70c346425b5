"""Progress of long work: the progress line, the training board (terminal and log output), the
SB3 callback and its stop request, and `flexsat run` in a real terminal with Ctrl-C."""

from __future__ import annotations

import io
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from flexsat_gym.agents.progress import STOP_FILE, Board, stop_requested
from flexsat_gym.util.progress import Meter, duration, format_row

ROOT = Path(__file__).resolve().parents[1]


def test_format_row_rate_and_eta():
    row = format_row("vib_s0", 500, 1000, 100.0, width=8)
    assert "500/1,000 steps" in row and " 50%" in row and "100 steps/s" in row and "ETA 5s" in row
    assert "[##########          ]" in row
    assert format_row("vib_s0", 1000, 1000, None, "trained", 125.0, 8).endswith("trained in 2m05s")
    assert "waiting" in format_row("x", 0, 10, None, "waiting")
    assert duration(3725) == "1h02m" and duration(None) == "?"


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_meter_log_lines_every_interval_and_quiet_for_short_work():
    clock, out = _Clock(), io.StringIO()
    m = Meter("evaluating", 100, stream=out, interval=30.0, quiet_s=2.0, tty=False, clock=clock)
    clock.t = 1.0
    m.update(10)
    assert out.getvalue() == ""                   # within quiet_s: silent
    clock.t = 3.0
    m.update(10)                                   # first line once past quiet_s
    clock.t = 20.0
    m.update(10)                                   # < 30 s since the last line: none
    clock.t = 34.0
    m.update(10)
    m.close()
    lines = out.getvalue().splitlines()
    assert len(lines) == 3, lines
    assert "20/100" in lines[0] and "40/100" in lines[1] and "done in 34s" in lines[2]
    quiet = io.StringIO()
    q = Meter("short", 5, stream=quiet, tty=False, clock=_Clock())
    q.update(5)
    q.close()
    assert quiet.getvalue() == ""


def _fake_worker(board: Board, label: str, done: int, total: int, t0: float, t: float, status="running"):
    Path(board.path(label)).write_text(json.dumps({"label": label, "done": done, "total": total, "t0": t0,
                                                   "t": t, "status": status}))


def test_board_log_output_prints_a_line_per_interval(tmp_path):
    out = io.StringIO()
    board = Board(tmp_path / "p", [("a_s0", 1000), ("a_s1", 1000)], stream=out, interval=0.2, tty=False)
    with board:
        now = time.time()
        _fake_worker(board, "a_s0", 100, 1000, now - 10, now - 5)
        _fake_worker(board, "a_s0", 300, 1000, now - 10, now)        # 40 steps/s over the last 5 s
        time.sleep(0.7)
    text = out.getvalue()
    lines = [ln for ln in text.splitlines() if "progress at" in ln]
    assert len(lines) >= 2, text
    assert "a_s0" in lines[-1] and "300/1,000 steps" in lines[-1] and "a_s1 waiting" in lines[-1]
    assert "steps/s" in lines[-1] and "ETA" in lines[-1]
    assert "\x1b[" not in text                                       # no terminal codes in a log
    assert not (tmp_path / "p").exists()                             # progress files cleaned up


def test_board_in_a_terminal_redraws_in_place(tmp_path):
    out = io.StringIO()
    board = Board(tmp_path / "p", [("run", 100)], stream=out, refresh=0.1, tty=True)
    with board:
        now = time.time()
        _fake_worker(board, "run", 50, 100, now - 5, now)
        time.sleep(0.35)
        board.log("a message")
        time.sleep(0.2)
    text = out.getvalue()
    assert "\x1b[2F\x1b[J" in text                                   # moves up over its 2 lines
    assert "a message\n" in text and "50/100 steps" in text and "10 steps/s" in text


def test_training_callback_reports_and_stops(tmp_path):
    pytest.importorskip("stable_baselines3")
    from flexsat_gym.agents.train import TrainSpec, train

    pf = tmp_path / "progress" / "run.json"
    pf.parent.mkdir()
    r = train(TrainSpec("FlexSat-Vibration-v0", "ppo", 64, 0, tmp_path / "run", hyperparams={"n_envs": 2, "n_steps": 32,
              "batch_size": 32, "n_epochs": 1}, progress=False, quiet=True, checkpoint_every=0, eval_every=10**9,
              eval_episodes=1, progress_file=str(pf)))
    st = json.loads(pf.read_text())
    assert st["status"] == "trained" and st["done"] == r["trained_timesteps"] >= 64 and st["total"] == 64
    (pf.parent / STOP_FILE).write_text("stop")
    assert stop_requested(pf)
    with pytest.raises(KeyboardInterrupt):
        train(TrainSpec("FlexSat-Vibration-v0", "ppo", 10**7, 0, tmp_path / "run2",
                        hyperparams={"n_envs": 2, "n_steps": 32, "batch_size": 32, "n_epochs": 1},
                        progress=False, quiet=True, checkpoint_every=0, eval_every=10**9,
                        eval_episodes=1, progress_file=str(pf)))
    run = json.loads((tmp_path / "run2" / "run.json").read_text())
    assert run["status"] == "interrupted" and run["trained_timesteps"] < 10**7
    assert (tmp_path / "run2" / "model.zip").exists()


@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_flexsat_run_shows_progress_in_a_terminal_and_ctrl_c_keeps_the_runs(tmp_path):
    """The main job in a pseudo-terminal: something is on screen at once (the board, or the
    notice of a first-ever compile, after which the board comes), the two workers' steps/s
    soon after; Ctrl-C (SIGINT to the whole process group, as a terminal sends it) stops both
    workers, each saving its run, and the message says what was kept."""
    pytest.importorskip("stable_baselines3")
    import pty

    master, slave = pty.openpty()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "COLUMNS": "200"}
    t0 = time.monotonic()
    p = subprocess.Popen([sys.executable, "-m", "flexsat_gym.cli", "run", "--timesteps", "5000000", "--seeds", "0",
                          "1", "--episodes", "1", "--no-rerun", "--out", str(tmp_path / "main")],
                         stdin=slave, stdout=slave, stderr=slave, cwd=tmp_path, env=env, start_new_session=True,
                         # a terminal's Ctrl-C handling, even when this suite itself runs with SIGINT
                         # ignored (a background job of a non-interactive shell inherits SIG_IGN)
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    os.close(slave)
    buf = bytearray()

    def read_until(cond, deadline: float) -> str:
        """Read the terminal until ``cond(text)`` holds, the process ends or the deadline."""
        import select

        while time.monotonic() < deadline and not cond(buf.decode(errors="replace")):
            ready, _, _ = select.select([master], [], [], 0.5)
            if ready:
                try:
                    buf.extend(os.read(master, 65536))
                except OSError:          # the process closed the terminal
                    break
            elif p.poll() is not None:
                break
        return buf.decode(errors="replace")

    def board(s: str) -> bool:
        return "training (" in s

    def rate(s: str) -> bool:
        return re.search(r"s[01] +\[#* *\] +[\d,]+/5,000,000 steps +\d+% +[\d,]+ steps/s", s) is not None

    def shown(s: str) -> bool:
        # something on screen: the board, or the notice of the kernels' first-ever compile
        # (a fresh machine compiles the batch kernel first, about 40 s, before the board)
        return board(s) or "flexsat_gym: compiling" in s

    try:
        text = read_until(shown, t0 + 30)
        assert shown(text), text[-2000:]
        text = read_until(board, t0 + 300)
        seen_board = time.monotonic() - t0
        assert board(text), text[-2000:]
        text = read_until(rate, time.monotonic() + 150)
        seen_rate = time.monotonic() - t0
        assert rate(text), text[-3000:]
        os.killpg(p.pid, signal.SIGINT)
        # keep draining the terminal while the workers save: a child blocked on a full pty
        # buffer would never exit
        read_until(lambda s: p.poll() is not None, time.monotonic() + 120)
        p.wait(timeout=10)
        read_until(lambda s: False, time.monotonic() + 2)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        os.close(master)
    text = buf.decode(errors="replace")
    assert p.returncode == 130, text[-3000:]
    assert "flexsat run: interrupted: interrupted before the evaluations; kept in" in text, text[-3000:]
    kept = tmp_path / "main-interrupted" / "runs"
    assert "2 interrupted run(s), model saved" in text, text[-3000:]
    for seed in (0, 1):
        run = json.loads((kept / f"vibrationratelimited_ppo_s{seed}" / "run.json").read_text())
        assert run["status"] == "interrupted" and 0 < run["trained_timesteps"] < 5_000_000
        assert (kept / f"vibrationratelimited_ppo_s{seed}" / "model.zip").exists()
        assert str(tmp_path / ".main") not in json.dumps(run)
    assert not (tmp_path / "main").exists() and not list(tmp_path.glob(".main.partial*"))
    print(f"board after {seen_board:.1f} s, worker steps/s after {seen_rate:.1f} s")


def _children(pid: int) -> list[int]:
    """The live child processes of ``pid`` (Linux /proc), pool workers only."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and "spawn_main" in cmd and "resource_tracker" not in cmd:
            out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc to find the worker processes")
def test_workers_stop_and_save_when_the_main_process_is_killed(tmp_path):
    """`flexsat benchmark` killed outright (SIGKILL: no handler runs in it) while its worker
    trains: the worker notices that its main process is gone, saves its run as interrupted
    and exits, instead of training on for nobody."""
    pytest.importorskip("stable_baselines3")
    cfg = tmp_path / "bench.yaml"
    cfg.write_text("agents: [ppo]\nseeds: [0, 1]\njobs: 2\ntasks:\n  FlexSat-Vibration-v0:\n"
                   "    timesteps: {ppo: 5000000}\n    baselines: [zero]\n"
                   "train: {eval_every: 10000000, eval_episodes: 1, checkpoint_every: 0}\n")
    out = tmp_path / "b"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "FLEXSAT_PROGRESS_INTERVAL": "1"}
    p = subprocess.Popen([sys.executable, "-m", "flexsat_gym.cli", "benchmark", "--config", str(cfg),
                          "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                         cwd=tmp_path, env=env, start_new_session=True)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 150
        line = b""
        while time.monotonic() < deadline:    # until the worker reports training steps
            line = p.stdout.readline()
            if re.search(rb"s[01] +\[#* *\] +[\d,]*[1-9][\d,]*/5,000,000 steps", line) or p.poll() is not None:
                break
        assert p.poll() is None, line
        workers = _children(p.pid)
        assert len(workers) == 2, f"expected the 2 pool workers, found {workers}"
        p.kill()
        p.wait(timeout=10)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.5)
        assert not any(_alive(w) for w in workers), "a worker kept running after its main process died"
    finally:
        for w in workers:
            if _alive(w):
                os.kill(w, signal.SIGKILL)
        if p.poll() is None:
            p.kill()
    for seed in (0, 1):
        run = json.loads((out / "runs" / f"vibration_ppo_s{seed}" / "run.json").read_text())
        assert run["status"] == "interrupted" and 0 < run["trained_timesteps"] < 5_000_000
