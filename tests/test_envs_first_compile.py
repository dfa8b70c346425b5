"""The first run on a machine compiles the numba kernels (tens of seconds): a line on stderr says
so at once, and the time it took after; nothing is printed when numba's cache is warm, nor
with FLEXSAT_QUIET_COMPILE=1."""

import io
import os
import queue
import subprocess
import sys
import threading
import time
import types

import pytest

from flexsat_gym.util.progress import QUIET_COMPILE_ENV, CompileNotice, cache_is_cold

# the marker goes to stderr just before the first reset and step
SCRIPT = """
import sys, gymnasium as gym, flexsat_gym
e = gym.make('FlexSat-Vibration-v0')
print('FIRST-STEP', file=sys.stderr, flush=True)
e.reset(seed=0)
e.step(e.action_space.sample())
print('DONE', file=sys.stderr, flush=True)
"""


def _spawn(env: dict) -> tuple[subprocess.Popen, queue.Queue]:
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT], stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **env}, stdout=subprocess.DEVNULL)
    lines: queue.Queue = queue.Queue()

    def pump():
        for line in proc.stderr:
            lines.put((time.monotonic(), line.rstrip("\n")))
        lines.put((time.monotonic(), None))
    threading.Thread(target=pump, daemon=True).start()
    return proc, lines


def _lines_until(lines: queue.Queue, stop, timeout: float) -> list:
    """(time, line) pairs until ``stop(line)`` is true, the stream ends or ``timeout`` passes."""
    got, end = [], time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            t, line = lines.get(timeout=max(end - time.monotonic(), 0.01))
        except queue.Empty:
            break
        if line is None:
            break
        got.append((t, line))
        if stop(line):
            break
    return got


def _stop(proc: subprocess.Popen) -> None:
    proc.kill()
    proc.wait(timeout=30)


@pytest.mark.slow
def test_cold_cache_prints_the_notice_within_two_seconds_of_the_first_step(tmp_path):
    proc, lines = _spawn({"NUMBA_CACHE_DIR": str(tmp_path / "numba"), QUIET_COMPILE_ENV: ""})
    try:
        got = _lines_until(lines, lambda s: s == "FIRST-STEP", 120)
        assert got and got[-1][1] == "FIRST-STEP", got
        t0 = got[-1][0]
        got = _lines_until(lines, lambda s: "compiling" in s, 2.0)
        assert got and "compiling" in got[-1][1], f"no compile notice within 2 s: {got}"
        assert got[-1][0] - t0 < 2.0
        line = got[-1][1]
        assert line.startswith("flexsat_gym: compiling the physics and env kernels for this machine")
        assert "once; cached afterwards, about " in line
    finally:
        _stop(proc)


@pytest.mark.slow
def test_quiet_variable_silences_the_notice(tmp_path):
    proc, lines = _spawn({"NUMBA_CACHE_DIR": str(tmp_path / "numba"), QUIET_COMPILE_ENV: "1"})
    try:
        got = _lines_until(lines, lambda s: s == "FIRST-STEP", 120)
        assert got and got[-1][1] == "FIRST-STEP", got
        assert _lines_until(lines, lambda s: True, 3.0) == []
    finally:
        _stop(proc)


def test_warm_cache_prints_nothing():
    # a first run fills the cache (quietly) if it is cold; the second must then say nothing
    env = {**os.environ, QUIET_COMPILE_ENV: "1"}
    subprocess.run([sys.executable, "-c", SCRIPT], env=env, check=True, capture_output=True,
                   timeout=600)
    env[QUIET_COMPILE_ENV] = ""
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, check=True, capture_output=True,
                         text=True, timeout=600)
    assert out.stderr.splitlines() == ["FIRST-STEP", "DONE"]


# ----------------------------------------------------------------- the notice itself

class _Dispatcher:
    """What the notice reads of a numba dispatcher: compiled signatures, the cache index."""

    MAGIC = ("cpu", "model", "features")

    def __init__(self, index=None, inspectable=True):
        self.py_func = lambda: None
        self.signatures = []
        self.targetctx = types.SimpleNamespace(
            codegen=lambda: types.SimpleNamespace(magic_tuple=lambda: self.MAGIC))
        load = (lambda: dict(index or {})) if inspectable else None
        self._cache = types.SimpleNamespace(_cache_file=types.SimpleNamespace(_load_index=load))


def test_cache_is_cold_reads_the_index_for_this_machine():
    assert cache_is_cold(_Dispatcher()) is True
    assert cache_is_cold(_Dispatcher({(("sig",), _Dispatcher.MAGIC, "stamp"): "f"})) is False
    assert cache_is_cold(_Dispatcher({(("sig",), ("other cpu",), "stamp"): "f"})) is True
    compiled = _Dispatcher()
    compiled.signatures = ["sig"]
    assert cache_is_cold(compiled) is False
    assert cache_is_cold(_Dispatcher(inspectable=False)) is None
    assert cache_is_cold(lambda: None) is False         # no numba (NUMBA_DISABLE_JIT)


def test_notice_on_a_cold_cache_then_the_time(monkeypatch):
    monkeypatch.delenv(QUIET_COMPILE_ENV, raising=False)
    s = io.StringIO()
    with CompileNotice("the kernels", [(_Dispatcher(), 12.0)], stream=s):
        assert s.getvalue() == ("flexsat_gym: compiling the kernels for this machine (once; "
                                "cached afterwards, about 12s)...\n")
    assert s.getvalue().splitlines()[1].startswith("flexsat_gym: compiled the kernels in ")


def test_notice_silent_when_warm_nested_or_quiet(monkeypatch):
    monkeypatch.delenv(QUIET_COMPILE_ENV, raising=False)
    warm = _Dispatcher({(("sig",), _Dispatcher.MAGIC, "stamp"): "f"})
    s = io.StringIO()
    with CompileNotice("warm", [(warm, 1.0)], stream=s):
        with CompileNotice("inner", [(_Dispatcher(), 1.0)], stream=s):   # a warm outer hides nothing
            pass
    assert s.getvalue().splitlines()[0].startswith("flexsat_gym: compiling inner")
    s = io.StringIO()
    with CompileNotice("outer", [(_Dispatcher(), 1.0)], stream=s):
        with CompileNotice("inner", [(_Dispatcher(), 1.0)], stream=s):
            pass
    assert [ln.split()[2] for ln in s.getvalue().splitlines()] == ["outer", "outer"]
    monkeypatch.setenv(QUIET_COMPILE_ENV, "1")
    s = io.StringIO()
    with CompileNotice("quiet", [(_Dispatcher(), 1.0)], stream=s):
        pass
    assert s.getvalue() == ""


def test_uninspectable_cache_tells_only_a_call_still_running(monkeypatch):
    monkeypatch.delenv(QUIET_COMPILE_ENV, raising=False)
    s = io.StringIO()
    with CompileNotice("fast", [(_Dispatcher(inspectable=False), 1.0)], stream=s, after_s=0.2):
        pass
    time.sleep(0.3)
    assert s.getvalue() == ""
    with CompileNotice("slow", [(_Dispatcher(inspectable=False), 1.0)], stream=s, after_s=0.05):
        time.sleep(0.4)
    assert [ln.split()[1] for ln in s.getvalue().splitlines()] == ["compiling", "compiled"]


def test_a_kernel_that_may_not_be_called_counts_in_the_estimate_only(monkeypatch):
    monkeypatch.delenv(QUIET_COMPILE_ENV, raising=False)
    warm = _Dispatcher({(("sig",), _Dispatcher.MAGIC, "stamp"): "f"})
    s = io.StringIO()
    with CompileNotice("k", [(warm, 1.0)], stream=s, also=[(_Dispatcher(), 30.0)]):
        pass
    assert s.getvalue() == ""
    with CompileNotice("k", [(_Dispatcher(), 1.0)], stream=s, also=[(_Dispatcher(), 30.0)]):
        assert "about 31s" in s.getvalue()
