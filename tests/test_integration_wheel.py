"""A non-editable install works outside the checkout: the hyperparameter files and the
benchmark config ship as package data (issue 10, failure 4)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[1]


def _run(cmd, cwd, env=None, timeout=600):
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{cmd}\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout


def test_flexsat_train_from_a_wheel_outside_the_checkout(tmp_path):
    pytest.importorskip("stable_baselines3")
    # built from a copy: a build in the checkout leaves build/ and a stale flexsat_gym.egg-info
    # there, whose metadata (entry points) then shadows the installed package's
    src = tmp_path / "src"
    shutil.copytree(ROOT, src, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", ".venv", ".ci-venv", ".ci-rllib", "build", "*.egg-info", "__pycache__", "docs", "runs"))
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
          "-w", str(tmp_path / "dist"), str(src)], cwd=tmp_path)
    wheel, = (tmp_path / "dist").glob("flexsat_gym-*.whl")
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], cwd=tmp_path)
    py = venv / "bin" / "python"
    # the dependencies come from this interpreter's site-packages (appended after the venv's)
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          capture_output=True, text=True, check=True).stdout.strip()
    Path(site, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}   # not the checkout
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q",
          str(wheel)], cwd=tmp_path, env=env)
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _run([str(py), "-c", "import flexsat_gym, sys; print(flexsat_gym.__file__)"], work, env)
    assert where.startswith(str(venv)), where
    _run([str(venv / "bin" / "flexsat"), "train", "FlexSat-Vibration-v0", "--algo", "ppo",
          "--timesteps", "64", "--out", "run", "--hyperparams", "n_envs:2", "n_steps:32",
          "batch_size:32", "n_epochs:1", "--eval-every", "64", "--eval-episodes", "1",
          "--checkpoint-every", "0", "--no-progress"], work, env)
    assert (work / "run" / "model.zip").exists() and (work / "run" / "vecnormalize.npz").exists()
    src = (work / "run" / "config.yaml").read_text()
    assert "flexsat_gym/configs/hyperparams/ppo.yml" in src, src
    _run([str(py), "-c", "from flexsat_gym.agents.benchmark import load_benchmark_config; "
          "print(load_benchmark_config('configs/benchmark.yaml'))"], work, env)
