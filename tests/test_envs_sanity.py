"""Physical and numerical sanity of the envs (issue cases S1–S3, S6, S7): actions are real
numbers, step before reset raises, reset states and inertias are checked, a diverging
integrator is reported as such, and no NaN or inf reward leaves the env."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

from flexsat_gym.dynamics import Hub
from flexsat_gym.envs import FlexSatEnv
from flexsat_gym.envs.config import ConfigError
from flexsat_gym.envs.vector import FlexSatVectorEnv


# --------------------------------------------------------------------------- S1
@pytest.mark.parametrize("bad", [["0.5", "0", "0"], np.array(["0.5", "0", "0"]), [True, False, True],
                                 np.array([True, False, False]), [0.5j, 0, 0], np.array([1 + 0j, 0, 0]),
                                 [None, 0.0, 0.0], np.array([b"1", b"0", b"0"])],
                         ids=["str-list", "str-array", "bool-list", "bool-array", "complex-list",
                              "complex-array", "none", "bytes"])
def test_s1_actions_must_be_real_numbers(bad):
    env = FlexSatEnv(task="slew")
    env.reset(seed=0)
    with pytest.raises((ValueError, TypeError), match="action"):
        env.step(bad)
    venv = FlexSatVectorEnv(num_envs=2, task="slew")
    venv.reset(seed=0)
    with pytest.raises((ValueError, TypeError), match="action"):
        venv.step(np.stack([np.asarray(bad)] * 2))


@pytest.mark.parametrize("good", [[0.5, 0, 0], np.array([1, 0, -1]), np.float32([0.1, 0.2, 0.3]),
                                  (0, 0, 0), np.int8([1, 0, 0])])
def test_s1_real_number_actions_are_accepted(good):
    env = FlexSatEnv(task="slew", sensors={"noise": False})
    env.reset(seed=0)
    env.step(good)
    np.testing.assert_allclose(env.core.prev_action[0], np.clip(np.asarray(good, float), -1, 1), rtol=0,
                               atol=1e-7)


def test_s1_step_before_reset_raises_single_and_vector():
    with pytest.raises(gym.error.ResetNeeded):
        FlexSatEnv(task="slew").step(np.zeros(3))
    with pytest.raises(gym.error.ResetNeeded):
        FlexSatVectorEnv(num_envs=3, task="slew").step(np.zeros((3, 3)))
    with pytest.raises(gym.error.ResetNeeded):   # gym.make's OrderEnforcing, as before
        gym.make("FlexSat-Slew-v0").step(np.zeros(3))


# --------------------------------------------------------------------------- S3
@pytest.mark.parametrize("J", [[1.0, 1.0, 100.0], [10.0, 1.0, 1.0], [[5, 0, 0], [0, 1, 0], [0, 0, 1]]])
def test_s3_inertia_must_obey_the_triangle_inequality(J):
    with pytest.raises(ValueError, match="triangle inequality"):
        Hub(mass=1.0, inertia=J)
    with pytest.raises(ConfigError, match=r"spacecraft\.hub\.inertia: .*triangle inequality"):
        FlexSatEnv(task="slew", spacecraft={"hub": {"inertia": J}})


def test_s3_flat_and_rotated_bodies_are_fine():
    Hub(mass=1.0, inertia=[1.0, 2.0, 3.0])        # a flat plate: I3 = I1 + I2
    R = np.linalg.qr(np.random.default_rng(0).standard_normal((3, 3)))[0]
    Hub(mass=1.0, inertia=R @ np.diag([2.0, 3.0, 4.0]) @ R.T)
    with pytest.raises(ValueError, match="triangle"):
        Hub(mass=1.0, inertia=R @ np.diag([1.0, 1.0, 2.5]) @ R.T)


# --------------------------------------------------------------------------- S6
@pytest.mark.parametrize("env_cls", ["single", "vector"])
def test_s6_zero_quaternion_reset_state_is_an_error(env_cls):
    env = FlexSatEnv(task="vibration") if env_cls == "single" else FlexSatVectorEnv(2, task="vibration")
    nx = env.core.nx
    with pytest.raises(ValueError, match="quaternion"):
        env.reset(seed=0, options={"state": np.zeros(nx)})


@pytest.mark.parametrize("state, word", [
    (np.zeros(5), "state"), (np.full(45, np.nan), "state"), ("abc", "state"), ([[1, 2], [3]], "state"),
])
def test_s6_reset_state_shape_and_finiteness(state, word):
    env = FlexSatEnv(task="vibration")
    with pytest.raises(ValueError, match=word):
        env.reset(seed=0, options={"state": state})


@pytest.mark.parametrize("target", [[0.0, 0.0, 0.0, 2.225073858507203e-309], [0.0, 1e-9, 0.0, 0.0]])
def test_s6_tiny_target_quaternion_is_an_error(target):
    """Found by the fuzz test: a subnormal target passed the non-zero check and normalised to NaN."""
    env = FlexSatEnv(task="slew")
    with pytest.raises(ValueError, match="non-zero quaternion"):
        env.reset(seed=0, options={"target": target})


def test_s6_huge_target_quaternion_is_normalised_without_overflow():
    env = FlexSatEnv(task="slew", sensors={"noise": False})
    obs, _ = env.reset(seed=0, options={"target": [1e300, 0.0, 0.0, 1e300]})
    assert np.all(np.isfinite(obs))
    np.testing.assert_allclose(env.core.q_target[0], [2 ** -0.5, 0, 0, 2 ** -0.5], rtol=0, atol=1e-15)


def test_s6_unnormalised_quaternion_is_normalised_and_options_must_be_a_dict():
    env = FlexSatEnv(task="slew", sensors={"noise": False})
    m = env.model
    x = m.state()
    x[m.sl_att] = [2.0, 0.0, 0.0, 0.0]
    _, info = env.reset(seed=0, options={"state": x})
    np.testing.assert_allclose(info["state"][m.sl_att], [1, 0, 0, 0], rtol=0, atol=1e-15)
    with pytest.raises(TypeError, match="options"):
        env.reset(seed=0, options="state")
    with pytest.raises(TypeError, match="physics"):
        env.reset(seed=0, options={"physics": [1.0]})


# --------------------------------------------------------------------------- S2, S7
def _first_step(env, **reset):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with np.errstate(all="ignore"):
            env.reset(seed=0, **reset)
            return env.step(np.zeros(3))


def test_s2_tiny_hub_inertia_is_a_divergence_with_a_finite_reward():
    env = FlexSatEnv(task="vibration", spacecraft={"hub": {"inertia": [1e-12] * 3}})
    obs, r, term, trunc, info = _first_step(env)
    assert term and info["reason"] == "integrator_unstable", info["reason"]
    assert np.isfinite(r) and np.all(np.isfinite(obs))
    assert all(np.isfinite(v) for v in info["reward_terms"].values())
    assert info["reward_terms"]["termination"] == pytest.approx(-100.0, rel=1e-12)


@pytest.mark.parametrize("stiffening, rate", [(True, 20.0), (False, 30.0)])
def test_s7_fast_spin_is_integrator_unstable_not_structural(stiffening, rate):
    """20 rad/s (stiffened) and 30 rad/s (not): the reference solver keeps the tip at
    micrometres, the default step diverges; the env says so at once, with the rate."""
    env = FlexSatEnv(task="slew", geometric_stiffening=stiffening)
    x = env.model.state(omega=(rate, 0.0, 0.0) if stiffening else (0.0, 0.0, rate))
    obs, r, term, _, info = _first_step(env, options={"state": x})
    assert term and info["reason"] == "integrator_unstable"
    assert info["fastest_rate"] == pytest.approx(rate, rel=1e-3)
    assert "rad per step" in info["reason_detail"] and np.isfinite(r)
    tip = env.model.tip_deflection(info["state"][None], 0)
    assert np.abs(tip).max() < 0.1                 # was 498 m without stiffening at 30 rad/s


def test_s7_the_old_slow_divergence_case():
    """Issue S7: at 20 rad/s the env integrator diverged at 0.35 s and the env reported
    structural_limit; now the first step ends the episode as integrator_unstable."""
    env = FlexSatEnv(task="vibration")
    env.reset(seed=0)
    x = env.state
    x[env.model.sl_omega] = [0.0, 20.0, 0.0]
    obs, r, term, _, info = _first_step(env, options={"state": x})
    assert term and info["reason"] == "integrator_unstable" and info["time"] == pytest.approx(0.05)


def test_moderate_rates_run_normally():
    """5 rad/s (0.25 rad per step) is inside the stable range: no early end."""
    env = FlexSatEnv(task="slew", sensors={"noise": False})
    x = env.model.state(omega=(0.0, 0.0, 5.0))
    env.reset(seed=0, options={"state": x})
    for _ in range(40):
        _, r, term, _, info = env.step(np.zeros(3))
        assert not term or info["reason"] == "structural_limit"
        assert np.isfinite(r) and info["fastest_rate"] == pytest.approx(5.0, rel=0.05)
        if term:
            break


def test_non_finite_reward_never_leaves_the_env_vector():
    """A finite but huge reset state (elastic coordinates 1e200 m): energy overflows; the env
    ends that episode with a finite reward and leaves the other envs alone."""
    venv = FlexSatVectorEnv(num_envs=2, task="slew", max_episode_steps=None)
    m = venv.core.model
    x = m.state()
    x[m.sl_eta] = 1e200
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        venv.reset(seed=0, options={"state": x})
        venv.core.x[1] = m.state()   # env 1: an ordinary state
        obs, r, term, trunc, info = venv.step(np.zeros((2, 3)))
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(obs))
    assert term.tolist() == [True, False]
    assert info["reason"][0] == "integrator_unstable" and info["reason"][1] == ""


def test_a_kernel_that_raises_on_divergence_ends_only_that_episode(monkeypatch):
    """The compiled kernels may raise SimulationDivergedError for a batch instead of returning
    NaN: the env steps the other members and ends only the diverged one's episode."""
    from flexsat_gym.dynamics.integrators import SimulationDivergedError

    venv = FlexSatVectorEnv(num_envs=3, task="slew", sensors={"noise": False}, max_episode_steps=None)
    venv.reset(seed=0)
    m = venv.core.model
    original = type(m).step

    def step(self, x, *a, **k):
        if np.any(np.abs(x[..., self.sl_omega]) > 1e100):
            raise SimulationDivergedError("diverged")
        return original(self, x, *a, **k)

    monkeypatch.setattr(type(m), "step", step)
    venv.core.x[1] = m.state(omega=(0.0, 0.0, 1e200))
    x0 = venv.core.x.copy()
    obs, r, term, _, info = venv.step(np.zeros((3, 3)))
    assert term.tolist() == [False, True, False] and info["reason"][1] == "integrator_unstable"
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(obs))
    for i in (0, 2):
        np.testing.assert_array_equal(venv.core.x[i], original(m, x0[i:i + 1], np.zeros((1, 3)))[0])
