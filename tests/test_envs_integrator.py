"""EnvConfig.integrator: the env can run its physics with ETD2RK (half the cost of ETDRK4)."""

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401
from flexsat_gym.envs import ConfigError


def _rollout(integrator, steps=60):
    env = gym.make("FlexSat-Slew-v0", integrator=integrator, sensors={"noise": False})
    env.reset(seed=4)
    a = np.array([0.3, -0.2, 0.8], dtype=np.float32)
    for _ in range(steps):
        *_, info = env.step(a)
    return info


def test_etd2_env_tracks_the_rk4_env():
    a, b = _rollout("rk4"), _rollout("etd2")
    assert np.linalg.norm(a["attitude_error"] - b["attitude_error"]) < 1e-5
    assert abs(a["elastic_energy"] - b["elastic_energy"]) < 0.01 * a["elastic_energy"]


def test_vector_env_uses_the_configured_integrator():
    venv = gym.make_vec("FlexSat-Slew-v0", num_envs=2, integrator="etd2",
                        vectorization_mode="vector_entry_point")
    assert venv.unwrapped.config.integrator == "etd2"
    venv.reset(seed=0)
    obs, *_ = venv.step(np.zeros((2, 3), dtype=np.float32))
    assert np.all(np.isfinite(obs))


def test_unknown_integrator_is_named():
    with pytest.raises(ConfigError, match="integrator: expected one of 'rk4', 'etd2', found 'euler'"):
        gym.make("FlexSat-Slew-v0", integrator="euler")
