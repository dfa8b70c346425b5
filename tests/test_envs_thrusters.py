"""Thrusters in the envs (``actuator.kind: thrusters``, FlexSat-ThrusterVibration-v0) and the
classical scheme that flies them (flexsat_gym.control.modulation: allocation, PWPF)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import flexsat_gym  # noqa: F401  (registers the ids)
from flexsat_gym.control import make_baseline
from flexsat_gym.control.modulation import PWPFModulator, ThrusterAllocation
from flexsat_gym.envs import ConfigError, FlexSatEnv, FlexSatVectorEnv, load_config

ID = "FlexSat-ThrusterVibration-v0"
QUIET = {"noise": False}


def _env(**kw):
    return FlexSatEnv("vibration", config="thruster_vibration", **kw)


def _names(env):
    return [th.name for th in env.nominal_model.spacecraft.thrusters]


def test_spaces_and_action_errors():
    env = gym.make(ID)
    assert env.action_space == gym.spaces.MultiBinary(16)
    assert "wheel_speed" not in env.unwrapped.observation_layout()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected MultiBinary\(16\), found shape \(3,\)"):
        env.step(np.zeros(3, np.int8))
    with pytest.raises(ValueError, match=r"expected MultiBinary\(16\) \(each entry 0 or 1\), found 0\.5"):
        env.step(np.full(16, 0.5))
    with pytest.raises(ValueError, match=r"MultiBinary\(16\).*strings"):
        env.step(np.array(["1"] * 16))
    duty = _env(actuator={"command": "duty_cycle", "pulse_time": None})
    assert duty.action_space == gym.spaces.Box(0.0, 1.0, (16,), np.float32)
    duty.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(16,\)"):
        duty.step(np.zeros(4, np.float32))


def test_a_step_fires_the_pulse_the_physics_integrates():
    """Noise off: one env step with two thrusters on is ``model.step`` with their 20 ms
    on-times, bit for bit (an averaged or full-step pulse would differ), and the propellant is
    booked as thrust / (Isp g0) x on-time."""
    env = _env(sensors=QUIET)
    env.reset(seed=3)
    x0 = env.state
    a = np.zeros(16, np.int8)
    n = _names(env)
    a[[n.index("hub_+y_a"), n.index("tip_wing_+x_-z")]] = 1
    _, reward, _, _, info = env.step(a)
    ton = a * 0.02
    np.testing.assert_array_equal(env.state, env.model.step(x0, thrust_on_time=ton))
    np.testing.assert_array_equal(info["thruster_on_time"], ton)
    used = float(ton @ env.model.thruster_arrays.mass_flow)
    assert info["propellant_used"] == pytest.approx(used, rel=1e-14)
    rc = env.config.reward
    assert info["reward_terms"]["propellant"] == pytest.approx(-rc.propellant_weight * used / rc.propellant_scale,
                                                              rel=1e-14)
    assert reward == pytest.approx(sum(info["reward_terms"].values()), rel=1e-12)
    _, _, _, _, info = env.step(np.zeros(16, np.int8))
    assert info["reward_terms"]["propellant"] == 0.0
    assert info["propellant_used"] == pytest.approx(used, rel=1e-14)     # cumulative


def test_duty_cycles_are_quantised_and_the_minimum_impulse_bit_holds():
    """Duty 0.5 of 50 ms is 25 ms; duty 0.3 (15 ms) is under the 20 ms minimum impulse bit: not
    fired, and counted; the delay holds commands back by its steps."""
    env = _env(actuator={"command": "duty_cycle", "pulse_time": None, "delay_steps": 1}, sensors=QUIET)
    env.reset(seed=0)
    d = np.zeros(16, np.float32)
    d[0], d[1], d[2] = 0.5, 0.3, 0.52
    _, _, _, _, info = env.step(d)
    assert not info["thruster_on_time"].any()           # the delay
    _, _, _, _, info = env.step(np.zeros(16, np.float32))
    np.testing.assert_allclose(info["thruster_on_time"][:3], [0.025, 0.0, 0.025], rtol=0, atol=1e-15)
    assert info["thruster_dropped"] == 1


def test_duty_cycles_are_capped_at_the_pulse_time():
    """With ``pulse_time`` a duty cycle's on-time is at most it (the convex hull of that on/off
    valve's commands): duty 1 and 0.7 (35 ms) fire for 30 ms, duty 0.5 for 25 ms, duty 0.4 for 20 ms."""
    env = _env(actuator={"command": "duty_cycle", "pulse_time": 0.03}, sensors=QUIET)
    env.reset(seed=0)
    d = np.zeros(16, np.float32)
    d[:4] = 1.0, 0.7, 0.5, 0.4
    _, _, _, _, info = env.step(d)
    np.testing.assert_allclose(info["thruster_on_time"][:4], [0.03, 0.03, 0.025, 0.02], rtol=0, atol=1e-15)
    assert not info["thruster_on_time"][4:].any()
    assert env.core.actuator.max_duty == pytest.approx(0.6, rel=1e-15)


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match="actuator.lag_time_constant: with kind 'thrusters'"):
        load_config(actuator={"kind": "thrusters", "lag_time_constant": 0.1})
    with pytest.raises(ConfigError, match="actuator.rate_limit: with kind 'thrusters'"):
        load_config(actuator={"kind": "thrusters", "rate_limit": 0.5})
    with pytest.raises(ConfigError, match="actuator.command: expected one of"):
        load_config(actuator={"kind": "thrusters", "command": "pwm"})
    with pytest.raises(ConfigError, match="actuator.pulse_time: read only with kind 'thrusters'"):
        load_config(actuator={"pulse_time": 0.02})
    with pytest.raises(ConfigError, match=r"pulse_time: expected an on-time within the control step"):
        load_config(actuator={"kind": "thrusters", "pulse_time": 0.06})
    assert load_config(actuator={"kind": "thrusters", "command": "duty_cycle",
                                 "pulse_time": 0.02}).actuator.pulse_time == 0.02
    with pytest.raises(ConfigError, match="propellant_weight is read only with actuator.kind"):
        load_config(reward={"propellant_weight": 0.1})
    with pytest.raises(ValueError, match="actuator.pulse_time: expected at least the thrusters' minimum"):
        _env(actuator={"pulse_time": 0.01})
    with pytest.raises(ValueError, match="actuator.pulse_time: expected at least the thrusters' minimum"):
        _env(actuator={"command": "duty_cycle", "pulse_time": 0.01})   # every on-time dropped


def test_checkers_and_vector_env_agree_with_single_envs():
    check_env(gym.make(ID).unwrapped)
    from stable_baselines3.common.env_checker import check_env as sb3_check
    sb3_check(gym.make(ID), warn=True)
    venv = FlexSatVectorEnv(3, "vibration", config="thruster_vibration")
    obs, _ = venv.reset(seed=11)
    singles = [_env() for _ in range(3)]
    s_obs = [e.reset(seed=11 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(obs, np.stack(s_obs))
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = rng.integers(0, 2, (3, 16)).astype(np.int8)
        obs, rew, *_ = venv.step(a)
        for i, e in enumerate(singles):
            o, r, *_ = e.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r


def test_allocation_uses_the_hub_couples_and_pwpf_follows_the_request():
    env = _env()
    c = make_baseline("lqg", env)
    duty = c.allocation.allocate(np.array([[0.0, 0.0, 0.2]]))[0]
    n = _names(env)
    on = {n[j] for j in np.flatnonzero(duty > 1e-3)}
    assert on == {"hub_+z_a", "hub_+z_b"}
    np.testing.assert_allclose(duty[[n.index("hub_+z_a"), n.index("hub_+z_b")]], 0.2, atol=1e-3)
    assert isinstance(c.allocation, ThrusterAllocation)
    m = PWPFModulator(0.05)
    state = (np.zeros((1, 1)), np.zeros((1, 1)))
    fired = []
    for _ in range(2000):
        u, state = m.step(np.array([[0.5]]), state)
        fired.append(u[0, 0])
    assert abs(np.mean(fired[200:]) - 0.5) < 0.06        # the mean follows the request
    with pytest.raises(ValueError, match="PWPFModulator"):
        PWPFModulator(0.05, on=0.1, off=0.2)


def test_lqg_through_the_modulator_damps_the_vibration():
    """On seed 1001 the modulated lqg ends with under 5 % of zero thrust's elastic energy (1.3 %
    measured) and keeps its propellant within 15 g."""
    ends = {}
    for pol in ("zero", "lqg"):
        env = gym.make(ID)
        c = make_baseline(pol, env)
        obs, _ = env.reset(seed=1001)
        st = None
        for _ in range(600):
            a, st = c.predict(obs, st)
            assert a.dtype == np.int8 and a.shape == (16,)
            obs, _, _, _, info = env.step(a)
        ends[pol] = info
    assert ends["lqg"]["elastic_energy"] < 0.05 * ends["zero"]["elastic_energy"]
    assert 0.0 < ends["lqg"]["propellant_used"] < 0.015


def test_previous_action_and_effort_cover_every_thruster():
    """The previous-action channel has one entry per thruster, and the effort term averages
    the duty squared over all 16 (a thruster past the third counts: 0.4² / 16 for the last
    one alone)."""
    env = _env(sensors=QUIET, reward={"effort_weight": 0.5})
    env.reset(seed=0)
    a = np.zeros(16, np.int8)
    a[15] = 1
    obs, _, _, _, info = env.step(a)
    ch = env.observation_layout()["previous_action"]
    assert ch.slice.stop - ch.slice.start == 16 and ch.labels[15] == "a_" + _names(env)[15]
    np.testing.assert_array_equal(obs[ch.slice], a)
    assert info["reward_terms"]["effort"] == pytest.approx(-0.5 * 0.4**2 / 16, rel=1e-12)
