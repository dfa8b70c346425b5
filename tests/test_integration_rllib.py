"""RLlib PPO with a remote env runner, two iterations, and the package's own env tests, on
RLlib's pinned gymnasium (1.2.2).  ``ray[rllib]`` pins gymnasium==1.2.2 while the project's
environment has a newer one: its extra packages (gymnasium 1.2.2, dm_tree, lz4, ormsgpack) sit
in a separate folder, ``FLEXSAT_RLLIB_PATH`` (default ``/work/venvs/rllib-gym122``; .ci/run
makes ``.ci-rllib``), put first on ``PYTHONPATH`` of a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from _need import need

pytestmark = pytest.mark.integration
ROOT = Path(__file__).resolve().parents[1]
RLLIB_PATH = os.environ.get("FLEXSAT_RLLIB_PATH", "/work/venvs/rllib-gym122")


def _env() -> dict:
    need("ray", "pip install flexsat-gym[ray]")      # RLlib's own code comes from the venv
    if not Path(RLLIB_PATH, "gymnasium").is_dir():
        msg = f"no RLlib environment at {RLLIB_PATH} (FLEXSAT_RLLIB_PATH; see .ci/run)"
        if os.environ.get("FLEXSAT_CI") == "1":
            pytest.fail(f"CI: {msg}")
        pytest.skip(msg)
    return {**os.environ, "PYTHONPATH": os.pathsep.join([RLLIB_PATH, str(ROOT)]),
            "RAY_DEDUP_LOGS": "0"}


def test_rllib_ppo_with_a_remote_env_runner():
    code = textwrap.dedent("""
        import gymnasium, ray
        assert gymnasium.__version__ == "1.2.2", gymnasium.__version__
        from ray.rllib.algorithms.ppo import PPOConfig
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        cfg = (PPOConfig()
               .environment("flexsat_gym:FlexSat-Vibration-v0")   # workers import the package
               .env_runners(num_env_runners=1, num_envs_per_env_runner=2,
                            rollout_fragment_length=50,
                            gym_env_vectorize_mode="vector_entry_point")
               .training(train_batch_size_per_learner=200, minibatch_size=100, num_epochs=1)
               .learners(num_learners=0))
        algo = cfg.build_algo()
        for i in range(2):
            r = algo.train()
        print("STEPS", r["env_runners"]["num_env_steps_sampled_lifetime"])
        algo.stop()
        ray.shutdown()
    """)
    out = subprocess.run([sys.executable, "-c", code], env=_env(), capture_output=True,
                         text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-5000:]
    steps = float(out.stdout.split("STEPS")[-1].split()[0])
    assert steps >= 400, out.stdout[-2000:]


def test_the_env_tests_pass_on_rllibs_gymnasium():
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          "tests/test_envs_vector_infos.py", "tests/test_envs_ecosystem.py",
                          "tests/test_envs_api.py"],
                         env=_env(), capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-4000:]
    assert " passed" in out.stdout and "gymnasium" not in out.stdout.split("passed")[-1]
