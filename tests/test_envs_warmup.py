"""``flexsat compile`` (:func:`flexsat_gym.envs.warmup.warm_up`): after it, the first reset and
step of a single env in a new process compiles nothing (every kernel comes from numba's cache),
and the warm-up says what it compiled; on a warm cache it compiles nothing itself."""

import os
import subprocess
import sys

import pytest

from flexsat_gym.envs.warmup import STAGES, warm_up

# every numba kernel of the physics and the envs: how many of their calls missed the cache
MISSES = """
import sys, gymnasium as gym, numpy as np, flexsat_gym
from flexsat_gym.dynamics import kernels
from flexsat_gym.envs import step_kernels
e = gym.make('FlexSat-Vibration-v0')
e.reset(seed=0)
e.step(np.zeros(3, dtype=np.float32))
ds = [v for m in (kernels, step_kernels) for v in vars(m).values() if hasattr(v, 'stats') and hasattr(v, 'py_func')]
assert len(ds) > 10, ds
hits = sum(sum(d.stats.cache_hits.values()) for d in ds)
misses = sum(sum(d.stats.cache_misses.values()) for d in ds)
print('CACHE', hits, misses)
"""


def _python(code: str, env: dict, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *(["-c", code] if code else []), *args], capture_output=True,
                          text=True, env={**os.environ, **env}, timeout=900)


def _cache_counts(env: dict) -> tuple[int, int]:
    out = _python(MISSES, env)
    assert out.returncode == 0, out.stderr[-2000:]
    line = next(ln for ln in out.stdout.splitlines() if ln.startswith("CACHE "))
    hits, misses = map(int, line.split()[1:])
    return hits, misses


@pytest.mark.slow
def test_after_the_warm_up_a_single_env_compiles_nothing(tmp_path):
    env = {"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "FLEXSAT_QUIET_COMPILE": ""}
    out = _python("", env, "-m", "flexsat_gym.cli", "compile", "--stages", "single")
    assert out.returncode == 0, out.stderr[-2000:]
    assert "compiling the physics and env kernels of a single env" in out.stderr, out.stderr
    assert "compiled and cached for this machine" in out.stdout, out.stdout
    hits, misses = _cache_counts(env)
    assert misses == 0 and hits >= 5, (hits, misses)   # the kernels called from Python
    again = _python("", env, "-m", "flexsat_gym.cli", "compile", "--stages", "single")
    assert again.returncode == 0 and "compiling" not in again.stderr, again.stderr
    assert "loaded from the cache" in again.stdout, again.stdout


@pytest.mark.slow
def test_without_the_warm_up_the_first_step_compiles(tmp_path):
    """The check above can fail: on a cold cache the same script misses."""
    hits, misses = _cache_counts({"NUMBA_CACHE_DIR": str(tmp_path / "numba"), "FLEXSAT_QUIET_COMPILE": "1"})
    assert misses >= 5, (hits, misses)


def test_an_unknown_stage_names_the_stages():
    with pytest.raises(ValueError, match="expected some of single, batch, found nope"):
        warm_up(("single", "nope"))
    assert STAGES == ("single", "batch")
