"""FlexSat envs: registration, the gymnasium and SB3 checkers, spaces, observation layout,
reward terms, errors for bad actions, rendering."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401  (registers the ids)
from flexsat_gym.envs import ENV_IDS, REWARD_TERMS, FlexSatEnv

IDS = list(ENV_IDS)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env_no_warnings(env_id, tmp_path, monkeypatch):
    from gymnasium.utils.env_checker import check_env

    monkeypatch.chdir(tmp_path)       # the render check's "rerun" mode writes its default file
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=False)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env_no_warnings(env_id):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(env_id), warn=True)


def test_make_with_module_prefix_and_registry_values():
    env = gym.make("flexsat_gym:FlexSat-Slew-v0")
    assert env.spec.max_episode_steps == 1000
    assert env.unwrapped.config.task.kind == "slew"
    assert gym.spec("FlexSat-Vibration-v0").vector_entry_point is not None


@pytest.mark.parametrize("env_id", IDS)
def test_reward_terms_sum_to_reward(env_id):
    env = gym.make(env_id, reward={"action_rate_weight": 0.05, "settle_bonus": 0.1})
    _, info = env.reset(seed=3)
    names = set(env.unwrapped.core.reward_terms)
    assert names == set(REWARD_TERMS) | ({"propellant"} if "Thruster" in env_id else set())
    assert set(info["reward_terms"]) == names
    env.action_space.seed(0)
    for _ in range(30):
        _, r, term, trunc, info = env.step(env.action_space.sample())
        assert set(info["reward_terms"]) == names
        assert r == pytest.approx(sum(info["reward_terms"].values()), rel=1e-12, abs=1e-15)
        assert r <= 0.1 + 1e-12


def test_observation_matches_layout_table():
    env = gym.make("FlexSat-Slew-v0", sensors={"noise": False, "include_true_state": True})
    obs, info = env.reset(seed=1)
    u = env.unwrapped
    lay = u.observation_layout()
    assert list(lay) == ["gyro", "attitude", "strain", "previous_action", "true_state"]
    sizes = {k: c.size for k, c in lay.items()}
    m = u.model
    assert sizes == {"gyro": 3, "attitude": 3, "strain": 8, "previous_action": 3,
                     "true_state": m.n_lin}
    assert sum(sizes.values()) == obs.shape[0] == env.observation_space.shape[0]
    # contiguous, in order
    o = 0
    for c in lay.values():
        assert c.slice.start == o
        o = c.slice.stop
    a = np.array([0.5, -0.25, 1.0], np.float32)
    for _ in range(20):
        obs, _, _, _, info = env.step(a)
    x = info["state"]
    np.testing.assert_allclose(obs[lay["gyro"].slice] * lay["gyro"].scale, x[m.sl_omega],
                               rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(obs[lay["attitude"].slice] * lay["attitude"].scale,
                               info["attitude_error"], rtol=1e-6, atol=1e-9)
    st = np.concatenate([m.strain(x, k, [0.0, 0.5 * ap.length]).reshape(-1)
                         for k, ap in enumerate(m.spacecraft.appendages)])
    np.testing.assert_allclose(obs[lay["strain"].slice] * lay["strain"].scale, st, rtol=1e-5,
                               atol=1e-12)
    np.testing.assert_allclose(info["strain"], st, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(obs[lay["previous_action"].slice], a, rtol=0, atol=0)
    ts = obs[lay["true_state"].slice]
    np.testing.assert_allclose(ts[9:12], x[m.sl_omega], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(ts[12:], np.concatenate([x[m.sl_eta], x[m.sl_eta_dot]]),
                               rtol=1e-6, atol=1e-12)
    assert lay["strain"].labels[0] == "wing_+x@0L/e2"
    assert "true_state" not in gym.make("FlexSat-Slew-v0").unwrapped.observation_layout()


def test_attitude_error_matches_linearization_convention():
    from flexsat_gym.dynamics.rotations import quat_from_rotvec, quat_multiply

    env = gym.make("FlexSat-Slew-v0", sensors={"noise": False})
    e = np.array([0.01, -0.02, 0.015])
    env.reset(seed=0)
    qt = env.unwrapped.target_attitude
    x0 = env.unwrapped.model.state(attitude=quat_multiply(qt, quat_from_rotvec(e)))
    _, info = env.reset(seed=0, options={"state": x0, "target": qt})
    np.testing.assert_allclose(info["attitude_error"], e, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("bad", [np.array([np.nan, 0, 0]), [0.0, np.inf, 0.0], np.zeros(2),
                                 np.zeros((1, 3)), "abc"])
def test_bad_actions_raise_value_error(bad):
    env = gym.make("FlexSat-Vibration-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.unwrapped.step(bad)


def test_out_of_range_actions_are_clipped():
    env = FlexSatEnv(task="slew", sensors={"noise": False})
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([5.0, -3.0, 0.5]))
    np.testing.assert_allclose(info["torque"], [1.0, -1.0, 0.5], rtol=0, atol=1e-15)


def test_actuator_lag_rate_limit_delay_saturation():
    env = FlexSatEnv(task="slew", actuator={"max_torque": 2.0, "delay_steps": 2,
                                            "lag_time_constant": 0.1, "rate_limit": 4.0,
                                            "saturation": 1.5})
    env.reset(seed=0)
    tq = [env.step(np.ones(3))[4]["torque"][0] for _ in range(12)]
    assert tq[0] == 0.0 and tq[1] == 0.0                        # two steps of delay
    alpha = 1 - np.exp(-0.05 / 0.1)
    assert tq[2] == pytest.approx(min(alpha * 2.0, 4.0 * 0.05), rel=1e-12)   # lag, rate limit
    assert np.all(np.diff(tq) <= 4.0 * 0.05 + 1e-12)
    assert max(tq) == pytest.approx(1.5, rel=1e-12)            # saturation


def test_bad_reset_options_raise():
    env = FlexSatEnv(task="slew")
    with pytest.raises(ValueError, match="unknown key 'foo'"):
        env.reset(seed=0, options={"foo": 1})
    with pytest.raises(ValueError, match=r"options\['state'\]"):
        env.reset(seed=0, options={"state": [1.0, 2.0]})
    with pytest.raises(ValueError, match=r"\['physics'\]\['damping_ratio'\]"):
        env.reset(seed=0, options={"physics": {"damping_ratio": 2.0}})


def test_structural_limit_terminates_with_reason():
    env = FlexSatEnv(task="vibration", reward={"max_strain": 1e-7})
    env.reset(seed=0)
    _, r, term, trunc, info = env.step(np.zeros(3))
    assert term and not trunc
    assert info["reason"] == "structural_limit"
    assert "microstrain" in info["reason_detail"]
    assert info["reward_terms"]["termination"] == pytest.approx(-100.0, rel=1e-12)


def test_non_finite_physics_terminates_with_reason():
    env = FlexSatEnv(task="slew", dt=1.0, geometric_stiffening=True)
    x = env.unwrapped.model.state(omega=(0, 0, 1e200))
    with np.errstate(all="ignore"):
        env.reset(seed=0, options={"state": x})
        obs, _, term, _, info = env.step(np.zeros(3))
    assert term and info["reason"] == "integrator_unstable"
    assert "non-finite" in info["reason_detail"]
    assert np.all(np.isfinite(obs))


def test_render_rgb_array():
    env = gym.make("FlexSat-Vibration-v0", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.shape == (480, 480, 3) and img.dtype == np.uint8
    assert (img != 255).any()


def test_domain_randomization_and_exact_physics():
    env = FlexSatEnv(task="vibration", randomization={"enabled": True, "pool_size": 4})
    ks = set()
    for s in range(8):
        _, info = env.reset(seed=s)
        ks.add(info["physics"]["bending_stiffness_scale"])
        assert 0.8 <= info["physics"]["bending_stiffness_scale"] <= 1.2
    assert len(ks) >= 2
    _, info = env.reset(seed=0, options={"physics": {"bending_stiffness_scale": 1.1,
                                                     "damping_ratio": 0.0}})
    assert info["physics"]["bending_stiffness_scale"] == 1.1
    ap = env.model.spacecraft.appendages[0]
    assert ap.bending_stiffness[0] == pytest.approx(14000.0 * 1.1, rel=1e-12)
    assert ap.damping_ratio == 0.0
    off = FlexSatEnv(task="vibration")
    _, info = off.reset(seed=0)
    assert info["physics"]["bending_stiffness_scale"] == 1.0


def test_rerun_render_mode_without_viz_gives_install_hint(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "flexsat_gym.viz", None)
    with pytest.raises(gym.error.DependencyNotInstalled, match=r"flexsat-gym\[viz\]"):
        FlexSatEnv(task="slew", render_mode="rerun")


def test_docstring_observation_table_matches_default_layout():
    import re

    rows = re.findall(r"^\s*\| (\d+):(\d+)\s+\| (\w[\w ()]*?)\s+\| ([\w/-]+)\s+\| ([\d.e-]+)",
                      FlexSatEnv.__doc__, flags=re.M)
    lay = FlexSatEnv(task="slew").observation_layout()
    assert len(rows) == len(lay) == 4
    for (a, b, _, unit, scale), ch in zip(rows, lay.values(), strict=True):
        assert (int(a), int(b)) == (ch.slice.start, ch.slice.stop)
        assert unit == ch.unit
        assert float(scale) == pytest.approx(ch.scale[0], rel=1e-12)


def test_bench_table_prints(capsys):
    from flexsat_gym.envs import speed

    assert speed.main(["--seconds", "0.01", "--sizes", "2", "--no-ppo", "--no-startup"]) == 0
    out = capsys.readouterr().out
    assert "Pendulum-v1" in out and "CartPoleVectorEnv" in out and "ratio" in out
    assert "inline" in out and "presampled" in out and "N = 2" in out
