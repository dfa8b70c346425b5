"""Each configuration switch has an effect a test can see: the integrator, every sensor setting
and every actuator stage, checked against an independent computation, so that code ignoring the
switch fails (mutations tried: docs/reliability.md)."""

from __future__ import annotations

import numpy as np
import pytest

from flexsat_gym.envs import FlexSatEnv
from flexsat_gym.envs.vector import FlexSatVectorEnv

QUIET = {"noise": False}


# --------------------------------------------------------------------------- integrator
@pytest.mark.parametrize("method", ["rk4", "etd2"])
@pytest.mark.parametrize("vector", [False, True])
def test_integrator_switch_is_the_stepper_used(method, vector):
    """The env's trajectory is model.step(method=...) from the same state, to rounding, and
    the other method differs by far more than that."""
    other = {"rk4": "etd2", "etd2": "rk4"}[method]
    kw = {"task": "slew", "integrator": method, "sensors": QUIET}
    env = FlexSatVectorEnv(2, **kw) if vector else FlexSatEnv(**kw)
    env.reset(seed=3)
    m = env.core.model
    x = env.core.x.copy()
    a = np.array([[0.9, -0.5, 1.0], [0.2, 0.7, -1.0]])[: env.core.B]
    for _ in range(10):
        env.step(a if vector else a[0])
    mine, theirs = x.copy(), x.copy()
    for _ in range(10):
        mine = m.step(mine, a * env.max_torque, method=method)
        theirs = m.step(theirs, a * env.max_torque, method=other)
    np.testing.assert_allclose(env.core.x, mine, rtol=0, atol=1e-12)
    assert np.abs(env.core.x - theirs).max() > 1e-9   # the switch is visible


# --------------------------------------------------------------------------- sensors
def _layout_obs(sensors, task="disturbance", seed=0, steps=30):
    env = FlexSatEnv(task=task, sensors=sensors)
    obs, _ = env.reset(seed=seed)
    lay = env.observation_layout()
    rows = []
    for _ in range(steps):
        obs, _, _, _, info = env.step(np.array([0.3, -0.2, 0.1]))
        rows.append((obs.astype(float), info, env.state))
    return env, lay, rows


def test_sensor_list_selects_channels():
    env, lay, rows = _layout_obs({"sensors": ["strain", "gyro"], **QUIET})
    assert sorted(lay) == ["gyro", "strain"] and rows[0][0].shape == (3 + 8,)
    env2, lay2, _ = _layout_obs({"sensors": ["attitude"], **QUIET})
    assert list(lay2) == ["attitude"] and env2.observation_space.shape == (3,)


def test_include_true_state_appends_the_state():
    env, lay, rows = _layout_obs({"sensors": ["gyro"], "include_true_state": True, **QUIET})
    m = env.model
    obs, info, x = rows[-1]
    ts = obs[3:]
    assert ts.shape == (12 + 2 * m.n_elastic,)
    np.testing.assert_allclose(ts[9:12], x[m.sl_omega], rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(ts[12:12 + m.n_elastic], x[m.sl_eta], rtol=1e-6, atol=1e-12)


SCALES = {"rate_scale": 0.5, "attitude_scale": 0.003, "strain_scale": 3e-6}
ZERO_NOISE = {"noise": True, "gyro_noise_std": 0.0, "gyro_bias_std": 0.0, "gyro_bias_walk": 0.0,
              "attitude_noise_std": 0.0, "strain_noise_std": 0.0}


@pytest.mark.parametrize("noise", [QUIET, ZERO_NOISE], ids=["noise-off", "noise-on-zero-std"])
def test_scales_divide_the_true_values(noise):
    """Both sensing paths (noise off, and noise on with zero stds) apply the scales."""
    env, lay, rows = _layout_obs({**SCALES, **noise}, task="slew")
    m = env.model
    for obs, info, x in rows:
        np.testing.assert_allclose(obs[lay["gyro"].slice] * 0.5, x[m.sl_omega], rtol=1e-5, atol=1e-12)
        np.testing.assert_allclose(obs[lay["attitude"].slice] * 0.003, info["attitude_error"], rtol=1e-5,
                                   atol=1e-12)
        np.testing.assert_allclose(obs[lay["strain"].slice] * 3e-6, info["strain"], rtol=1e-5, atol=1e-15)
    assert np.abs(rows[-1][1]["attitude_error"]).max() > 1e-4   # not trivially zero


def test_obs_clip():
    env, lay, rows = _layout_obs({"obs_clip": 0.01, **QUIET}, task="slew")
    assert max(np.abs(o).max() for o, _, _ in rows) == pytest.approx(0.01, rel=1e-6)


def test_strain_stations_are_where_the_gauges_are():
    st = (0.1, 0.9)
    env, lay, rows = _layout_obs({"strain_stations": list(st), **QUIET}, task="vibration")
    m = env.model
    _, info, x = rows[-1]
    exp = np.concatenate([m.strain(x, k, [f * a.length for f in st]).ravel()
                          for k, a in enumerate(m.spacecraft.appendages)])
    np.testing.assert_allclose(info["strain"], exp, rtol=1e-9, atol=1e-15)


NOISES = {"gyro_noise_std": ("gyro", 1e-3), "attitude_noise_std": ("attitude", 1e-3),
          "strain_noise_std": ("strain", 1e-6)}


@pytest.mark.parametrize("name", list(NOISES))
def test_each_noise_std_sets_that_channels_noise(name):
    """One noise source on (the others 0): its channel's error has that std (±25 % over
    240 samples), the other channels are exact."""
    channel, std = NOISES[name]
    zero = {k: 0.0 for k in (*NOISES, "gyro_bias_std", "gyro_bias_walk")}
    env, lay, rows = _layout_obs({**zero, name: std}, task="slew", steps=80)
    m = env.model
    truth = {"gyro": lambda info, x: x[m.sl_omega], "attitude": lambda info, x: info["attitude_error"],
             "strain": lambda info, x: info["strain"]}
    for ch in ("gyro", "attitude", "strain"):
        err = np.concatenate([o[lay[ch].slice] * lay[ch].scale - truth[ch](info, x) for o, info, x in rows])
        if ch == channel:
            assert np.std(err) == pytest.approx(std, rel=0.25), ch
        else:
            assert np.abs(err).max() < 1e-6 * np.min(lay[ch].scale), ch


def test_gyro_bias_and_walk():
    zero = {k: 0.0 for k in NOISES}
    biased = FlexSatEnv(task="slew", sensors={**zero, "gyro_bias_std": 1e-2, "gyro_bias_walk": 0.0})
    obs0, _ = biased.reset(seed=5)
    lay = biased.observation_layout()["gyro"]
    b0 = obs0[lay.slice] * lay.scale
    assert np.abs(b0).max() > 1e-4
    for _ in range(5):
        o, *_ = biased.step(np.zeros(3))
        np.testing.assert_allclose(o[lay.slice] * lay.scale - biased.state[biased.model.sl_omega], b0,
                                   rtol=1e-5, atol=1e-9)    # constant without walk
    walk = FlexSatEnv(task="slew", sensors={**zero, "gyro_bias_std": 0.0, "gyro_bias_walk": 1e-2})
    walk.reset(seed=5)
    errs = []
    for _ in range(200):
        o, *_ = walk.step(np.zeros(3))
        errs.append(o[lay.slice] * lay.scale - walk.state[walk.model.sl_omega])
    inc = np.diff(np.array(errs), axis=0)
    assert np.std(inc) == pytest.approx(1e-2 * np.sqrt(0.05), rel=0.25)   # sigma sqrt(dt) per step


def test_noise_switch_off_is_exact_and_on_is_not():
    _, lay, rows = _layout_obs(QUIET, task="slew")
    _, lay2, rows2 = _layout_obs({"noise": True}, task="slew")
    g = lay["gyro"].slice
    d = max(np.abs(a[0][g] - b[0][g]).max() for a, b in zip(rows, rows2, strict=True))
    assert d * np.min(lay["gyro"].scale) > 1e-6


# --------------------------------------------------------------------------- actuator
def _torques(actuator, steps=8, action=(1.0, -0.5, 0.25)):
    env = FlexSatEnv(task="slew", actuator=actuator, sensors=QUIET)
    env.reset(seed=0)
    return np.array([env.step(np.array(action))[4]["torque"] for _ in range(steps)])


def test_max_torque_scales_per_axis():
    tq = _torques({"max_torque": [2.0, 4.0, 0.5]})
    np.testing.assert_allclose(tq, np.tile([2.0, -2.0, 0.125], (8, 1)), rtol=1e-15)


def test_delay_alone():
    tq = _torques({"delay_steps": 3})
    np.testing.assert_array_equal(tq[:3], 0.0)
    np.testing.assert_allclose(tq[3:], np.tile([1.0, -0.5, 0.25], (5, 1)), rtol=1e-15)


def test_lag_alone():
    tau = 0.2
    alpha = 1 - np.exp(-0.05 / tau)
    tq = _torques({"lag_time_constant": tau})
    exp = np.array([1.0, -0.5, 0.25]) * (1 - (1 - alpha) ** np.arange(1, 9))[:, None]
    np.testing.assert_allclose(tq, exp, rtol=1e-12)


def test_rate_limit_alone():
    tq = _torques({"rate_limit": 3.0})   # 0.15 N m per step
    exp = np.minimum(0.15 * np.arange(1, 9)[:, None], [1.0, 0.5, 0.25]) * np.sign([1.0, -0.5, 0.25])
    np.testing.assert_allclose(tq, exp, rtol=1e-12)


def test_saturation_alone():
    tq = _torques({"max_torque": 2.0, "saturation": [1.5, 0.3, 2.0]})
    np.testing.assert_allclose(tq, np.tile([1.5, -0.3, 0.5], (8, 1)), rtol=1e-15)


def test_applied_torque_drives_the_physics():
    """The torque after the stages (not the command) is what the model integrates."""
    env = FlexSatEnv(task="slew", actuator={"delay_steps": 2}, sensors=QUIET)
    env.reset(seed=0)
    x0 = env.state
    env.step(np.ones(3))
    np.testing.assert_allclose(env.state, env.model.step(x0[None], np.zeros((1, 3)))[0], rtol=0,
                               atol=1e-15)
