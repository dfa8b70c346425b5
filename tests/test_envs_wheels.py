"""Reaction wheels in the envs (``actuator.kind: reaction_wheels``, FlexSat-WheelSlew-v0) and the
wheel allocation of the classical baselines (flexsat_gym.control.allocation)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401  (registers the ids)
from flexsat_gym.control import make_baseline
from flexsat_gym.control.allocation import WheelAllocation
from flexsat_gym.dynamics import pyramid_wheels
from flexsat_gym.envs import ConfigError, FlexSatEnv, FlexSatVectorEnv, load_config
from flexsat_gym.envs.actuator import body_torque_capacity

ID = "FlexSat-WheelSlew-v0"
QUIET = {"noise": False}


def _wheel_env(**kw):
    return FlexSatEnv("slew", actuator={"kind": "reaction_wheels", **kw.pop("actuator", {})}, **kw)


def test_actuator_kind_is_validated():
    assert load_config().actuator.kind == "torque"
    assert load_config(actuator={"kind": "thrusters"}).actuator.command == "on_off"
    with pytest.raises(ConfigError, match="actuator.kind: expected one of"):
        load_config(actuator={"kind": "wheels"})
    with pytest.raises(ConfigError, match="actuator.max_torque: with kind 'reaction_wheels'"):
        load_config(actuator={"kind": "reaction_wheels", "max_torque": 0.5})
    with pytest.raises(ConfigError, match="initial_wheel_speed needs actuator.kind"):
        load_config(task={"kind": "slew", "initial_wheel_speed": [1.0, 2.0, 3.0, 4.0]})


def test_spaces_channels_and_action_errors():
    env = _wheel_env()
    assert env.action_space.shape == (4,)
    ch = env.observation_layout()["wheel_speed"]
    assert ch.unit == "rad/s" and ch.slice.stop - ch.slice.start == 4
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(4,\)"):
        env.step(np.zeros(3, np.float32))
    with pytest.raises(ValueError, match="expected real numbers"):
        env.step(np.array(["a"] * 4))


def test_tachometer_reads_the_wheel_speed_and_commands_drive_the_wheels():
    """Noise off: the observed speed is the model's (Eq. W1), to float32 rounding; a constant
    command c changes each speed by about c tau_max dt / I_w per step (friction is small)."""
    env = _wheel_env(sensors=QUIET)
    env.reset(seed=0)
    ch = env.observation_layout()["wheel_speed"]
    cmd = np.array([1.0, -0.5, 0.25, 0.0], np.float32)
    for _ in range(10):
        obs, _, _, _, info = env.step(cmd)
    true = env.model.wheel_speeds(env.state)
    np.testing.assert_allclose(obs[ch.slice] * ch.scale, true, rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(info["wheel_speed"], true, rtol=0, atol=1e-12)
    w = pyramid_wheels()[0]
    expect = cmd * w.max_torque * 10 * env.config.dt / w.inertia       # rad/s from rest
    np.testing.assert_allclose(true, expect, rtol=0, atol=0.02 * np.abs(expect).max())
    np.testing.assert_allclose(info["wheel_torque"], cmd * w.max_torque, rtol=1e-7)
    effort = -env.config.reward.effort_weight * np.mean(cmd.astype(float) ** 2)
    assert info["reward_terms"]["effort"] == pytest.approx(effort, rel=1e-12)
    axes = np.array([wh.axis for wh in pyramid_wheels()])
    np.testing.assert_allclose(info["torque"], -(cmd * w.max_torque) @ axes, rtol=1e-7,
                               atol=1e-12)


def test_body_torque_capacity_and_render():
    """Each pyramid axis has |a_c| = 1/sqrt(3) on every body axis: 4 x 0.25 / sqrt(3) N m."""
    env = _wheel_env(render_mode="rgb_array")
    np.testing.assert_allclose(env.body_max_torque, 1.0 / np.sqrt(3.0), rtol=1e-12)
    np.testing.assert_array_equal(env.max_torque, 0.25)
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.std() > 0


def test_the_lag_applies_to_the_wheel_commands():
    env = _wheel_env(actuator={"lag_time_constant": 0.5}, sensors=QUIET)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.ones(4, np.float32))
    alpha = 1.0 - np.exp(-env.config.dt / 0.5)
    np.testing.assert_allclose(info["wheel_torque"], alpha * 0.25, rtol=1e-12)


def test_speed_limit_stops_the_wheels_and_is_counted():
    """WheelSlew starts at +-565.5 rad/s: full negative commands take wheels rw2, rw4 to the
    -628.3 rad/s limit within about 63 / (0.25 / 0.05) = 12.6 s (252 steps)."""
    env = gym.make(ID, max_episode_steps=320, sensors=QUIET)
    env.reset(seed=0)
    clipped = 0
    for _ in range(300):
        _, _, _, _, info = env.step(-np.ones(4, np.float32))
        clipped += info["wheel_clipped"]
    lim = pyramid_wheels()[0].max_speed
    assert clipped > 0
    assert np.max(np.abs(info["wheel_speed"])) < lim * 1.001


def test_vector_env_matches_the_single_env():
    acts = np.random.default_rng(3).uniform(-1, 1, (15, 2, 4)).astype(np.float32)
    venv = FlexSatVectorEnv(2, task="slew", config="wheel_slew")
    vo, _ = venv.reset(seed=5)
    singles = [FlexSatEnv("slew", config="wheel_slew") for _ in range(2)]
    so = [e.reset(seed=5 + i)[0] for i, e in enumerate(singles)]
    np.testing.assert_array_equal(vo, np.stack(so))
    for a in acts:
        vo, vr, *_ = venv.step(a)
        for i, e in enumerate(singles):
            o, r, *_ = e.step(a[i])
            np.testing.assert_array_equal(vo[i], o)
            assert vr[i] == r


def test_env_checkers_pass():
    from gymnasium.utils.env_checker import check_env
    check_env(gym.make(ID, max_episode_steps=20).unwrapped, skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    sb3.check_env(gym.make(ID, max_episode_steps=20), warn=False)


def test_allocation_reproduces_the_torque_and_the_null_space_exerts_none():
    wa = pyramid_wheels()
    axes = np.array([w.axis for w in wa])
    alloc = WheelAllocation(axes, np.array([w.max_torque for w in wa]), null_gain=0.05)
    G = alloc.effectiveness
    rng = np.random.default_rng(0)
    tau = rng.uniform(-0.05, 0.05, (50, 3))                # within the capacity
    np.testing.assert_allclose(alloc.distribute(tau) @ G.T, tau, rtol=0, atol=1e-12)
    h = rng.uniform(-30, 30, (50, 4))
    np.testing.assert_allclose(alloc.null_torque(h) @ G.T, 0.0, rtol=0, atol=1e-12)
    for share in (0.0, 0.3):
        a2 = WheelAllocation(axes, alloc.max_torque, null_gain=0.05, null_share=share)
        out = a2.allocate(tau, h)
        np.testing.assert_allclose(out @ G.T, tau, rtol=0, atol=1e-12)   # null term: no torque
        assert np.all(np.abs(out) <= 0.25 + 1e-15)
        assert np.abs(out - alloc.distribute(tau)).max() > 1e-3        # the null term is there
    # the null-space term removes null-space momentum: h . P_N tau_null < 0
    assert np.all(np.einsum("bi,bi->b", h @ alloc.null_projector.T, alloc.null_torque(h)) < 0)
    # saturated: the body torque keeps its direction
    big = np.array([[5.0, 0.0, 0.0]])
    got = alloc.allocate(big, np.zeros((1, 4))) @ G.T
    np.testing.assert_allclose(got[0, 1:], 0.0, atol=1e-12)
    assert 0 < got[0, 0] <= body_torque_capacity(axes, alloc.max_torque)[0] + 1e-12


@pytest.mark.parametrize("name", ["pd", "lqg", "shaped"])
def test_baselines_drive_a_wheel_env(name):
    """With allocation, each baseline turns the craft toward the target: after 200 steps
    (10 s) the attitude error is below the zero action's, and the actions are wheel actions."""
    errs = {}
    for who in ("zero", name):
        env = gym.make(ID, max_episode_steps=200)
        ctl = make_baseline(who, env)
        obs, info = env.reset(seed=1)
        st, start, done = None, True, False
        while not done:
            a, st = ctl.predict(obs, st, np.array([start]))
            assert a.shape == (4,)
            start = False
            obs, _, te, tr, info = env.step(a)
            done = te or tr
        errs[who] = float(np.linalg.norm(info["attitude_error"]))
    assert errs[name] < errs["zero"] - np.radians(0.5)


def test_wheel_info_keys_after_reset_and_step_in_both_layouts():
    for fmt in ("nested", "flat"):
        env = gym.make(ID, info_format=fmt)
        _, i0 = env.reset(seed=0)
        _, _, _, _, i1 = env.step(np.zeros(4, np.float32))
        for k in ("wheel_torque", "wheel_speed", "wheel_momentum", "wheel_clipped"):
            assert k in i0 and k in i1, (fmt, k)
        if fmt == "flat":
            assert set(i0) == set(i1)
        np.testing.assert_allclose(i0["wheel_speed"], [565.5, -565.5, 565.5, -565.5], rtol=1e-12)


def test_compiled_wheel_info_matches_the_readable_equations():
    """The compiled ``info`` of the wheels (``step_kernels.wheel_info``) against the readable
    forms: Eq. (W1) by ``HybridModel.wheel_speeds``, the speed-limit rule of Eq. (W2) and the
    hub reaction ``-A^T tau``; random states with rotors below, just at and past their limits and
    commands of both signs (so each branch of the clipping count is taken)."""
    venv = FlexSatVectorEnv(64, task="slew", config="wheel_slew")
    venv.reset(seed=0)
    core, rng = venv.core, np.random.default_rng(7)
    m, wa = core.model, core.model.wheel_arrays
    x = np.repeat(core.x[:1], 64, axis=0)
    x[:, m.sl_omega] = rng.normal(0, 0.05, (64, 3))
    speed_wanted = wa.max_speed * rng.choice([-1.2, -1 - 1e-9, -0.5, 0.0, 0.5, 1 + 1e-9, 1.2], (64, 4))
    x[:, m.sl_wheels] = wa.inertia * (speed_wanted + x[:, m.sl_omega] @ wa.axes.T)
    cmd = rng.uniform(-1, 1, (64, 4)) * wa.max_torque
    got = core._wheel_info(x, cmd)
    om = m.wheel_speeds(x)
    np.testing.assert_allclose(got["wheel_speed"], om, rtol=1e-12, atol=1e-9)
    blocked = ((om >= wa.max_speed) & (cmd > 0)) | ((om <= -wa.max_speed) & (cmd < 0))
    assert 10 < blocked.sum() < 200          # the draw exercises the rule both ways
    np.testing.assert_array_equal(got["wheel_clipped"], blocked.sum(axis=1))
    np.testing.assert_allclose(got["torque"], -(cmd @ wa.axes), rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(got["wheel_momentum"], x[:, m.sl_wheels])
    np.testing.assert_array_equal(got["wheel_torque"], cmd)
