"""A reset that raises leaves the env needing a reset, and bad reset options are named."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest

from flexsat_gym.envs import FlexSatEnv, FlexSatVectorEnv

BAD_OPTIONS = [
    ({"physics": {"bending_stiffness_scale": 1e300}},
     r"options\['physics'\]\['bending_stiffness_scale'\]: expected .*, found 1e\+300"),
    ({"physics": {"mass_per_length_scale": 1e-300}},
     r"options\['physics'\]\['mass_per_length_scale'\]: expected .*, found 1e-300"),
    ({"physics": {"hub_inertia_scale": True}},
     r"options\['physics'\]\['hub_inertia_scale'\]: expected .*, found True"),
    ({"physics": {"damping_ratio": False}},
     r"options\['physics'\]\['damping_ratio'\]: expected .*, found False"),
    ({"state": "bool"}, r"options\['state'\]: expected \d+ finite numbers"),
    ({"state": "complex"}, r"options\['state'\]: expected \d+ finite numbers"),
    ({"target": [True, False, False, False]}, r"options\['target'\]: expected 4 finite numbers"),
]


def _options(opts: dict, nx: int) -> dict:
    if opts.get("state") == "bool":
        return {"state": [True] * nx}
    if opts.get("state") == "complex":
        return {"state": np.ones(nx, dtype=complex)}
    return opts


@pytest.mark.parametrize("options, message", BAD_OPTIONS)
def test_bad_reset_option_named_and_env_needs_reset(options, message):
    env = FlexSatEnv("vibration")
    env.reset(seed=0)
    env.step(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match=message):
        env.reset(options=_options(options, env.core.nx))
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(3, np.float32))
    obs, _ = env.reset(seed=0)              # a good reset makes it steppable again
    assert np.all(np.isfinite(obs))
    _, r, _, _, _ = env.step(np.zeros(3, np.float32))
    assert np.isfinite(r) and abs(r) < 1e3


def test_any_exception_in_reset_leaves_env_needing_reset(monkeypatch):
    """Not only validation errors: whatever raises inside reset (here the core itself)."""
    env = FlexSatEnv("slew")
    env.reset(seed=0)

    def boom(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(env.core, "reset", boom)
    with pytest.raises(RuntimeError, match="boom"):
        env.reset(seed=1)
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros(3, np.float32))


@pytest.mark.parametrize("options, message", BAD_OPTIONS[:3])
def test_vector_env_failed_reset_needs_reset(options, message):
    venv = FlexSatVectorEnv(3, "vibration")
    venv.reset(seed=0)
    venv.step(np.zeros((3, 3), np.float32))
    with pytest.raises(ValueError, match=message):
        venv.reset(options=_options(options, venv.core.nx))
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros((3, 3), np.float32))
    obs, _ = venv.reset(seed=0)
    assert np.all(np.isfinite(obs))
    venv.step(np.zeros((3, 3), np.float32))


def test_vector_env_any_exception_in_masked_reset(monkeypatch):
    venv = FlexSatVectorEnv(2, "vibration")
    venv.reset(seed=0)
    monkeypatch.setattr(venv.core, "reset", lambda *a, **k: (_ for _ in ()).throw(
        RuntimeError("boom")))
    with pytest.raises(RuntimeError, match=re.escape("boom")):
        venv.reset(options={"reset_mask": np.array([True, False])})
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros((2, 3), np.float32))
