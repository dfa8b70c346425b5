"""The compiled per-step work of the core (flexsat_gym.envs.step_kernels) against a readable numpy
formulation of the same formulas (flexsat_gym.envs.sensors and .rewards, the oracle), for
one env and a batch, every sensor switch, both vibration rewards and the divergence check; the
single env's fast info copy; lazy compilation."""

from __future__ import annotations

import copy
import subprocess
import sys

import numpy as np
import pytest

from flexsat_gym.dynamics.rotations import quat_from_rotvec
from flexsat_gym.envs import FlexSatEnv, step_kernels
from flexsat_gym.envs.actuator import validate_action
from flexsat_gym.envs.config import RewardConfig
from flexsat_gym.envs.core import MAX_ROTATION_PER_STEP, left_product_matrix
from flexsat_gym.envs.rewards import (
    REWARD_TERMS,
    RewardInputs,
    elastic_energy,
    reward_terms,
    reward_terms_reference,
)
from flexsat_gym.envs.sensors import SensorInputs, sensors_reference
from flexsat_gym.envs.vector import FlexSatVectorEnv

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


# --------------------------------------------------------------------------- the oracle
def oracle_measure(core, x, q_target, rn, bias, prev_action):
    """Observation, attitude error, strain, energy and the new gyro bias of states ``x`` (n, nx)
    (all on the nominal model) by the readable sensor model (flexsat_gym.envs.sensors), with
    the noise samples of the rows ``rn``."""
    noise = {k: rn[:, sl] for k, sl in core.noise_columns.items() if k != "task"}
    r = sensors_reference(core.layout, core.model, core.dt,
                          SensorInputs(x, q_target, bias, prev_action, noise))
    return r["obs"], r["attitude_error"], r["strain"], r["elastic_energy"], r["gyro_bias"]


def oracle_terms(cfg: RewardConfig, err, rate, energy, strain, torque_frac, action, prev, term):
    """RewardConfig's formulas, term by term (flexsat_gym.envs.rewards)."""
    return reward_terms_reference(cfg, RewardInputs(err, rate, energy, strain, torque_frac, action,
                                                    prev, term))


def _random_states(core, rng, n):
    m = core.model
    x = np.tile(m.state(), (n, 1))
    x[:, m.sl_att] = quat_from_rotvec(rng.normal(0, 0.5, (n, 3)))
    x[:, m.sl_omega] = rng.normal(0, 0.05, (n, 3))
    x[:, m.sl_eta] = rng.normal(0, 0.02, (n, m.n_elastic))
    x[:, m.sl_eta_dot] = rng.normal(0, 0.05, (n, m.n_elastic))
    x[0, m.sl_att] *= -1.0                         # the same attitude the long way round
    return x


SENSOR_CASES = {
    "default": {},
    "quiet": {"noise": False},
    "reordered+true_state": {"sensors": ["strain", "previous_action", "gyro"],
                             "include_true_state": True, "obs_clip": 3.0},
    "attitude-only": {"sensors": ["attitude"], "attitude_noise_std": 1e-2},
}


@pytest.mark.parametrize("sensors", SENSOR_CASES.values(), ids=SENSOR_CASES.keys())
@pytest.mark.parametrize("n", [1, 5])
def test_compiled_sensors_equal_the_numpy_formulation(sensors, n, rng):
    env = FlexSatVectorEnv(n, task="slew", sensors=sensors)
    env.reset(seed=1)
    core = env.core
    core.x[:] = _random_states(core, rng, n)
    core.q_target[:] = quat_from_rotvec(rng.normal(0, 0.3, (n, 3)))
    core._Lt[:] = left_product_matrix(core.q_target * _CONJ)
    core.prev_action[:] = rng.uniform(-1, 1, (n, 3))
    core.gyro_bias[:] = rng.normal(0, 1e-3, (n, 3))
    rn = rng.standard_normal((n, core.n_normal)) * 50.0      # large, so clipping is exercised
    want = oracle_measure(core, core.x, core.q_target, rn, core.gyro_bias, core.prev_action)
    got = core._measure(np.arange(n), rn)
    np.testing.assert_array_equal(got["obs"], want[0])      # float32: equal after rounding
    np.testing.assert_allclose(got["err"], want[1], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(got["strain"], want[2], rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(got["energy"], want[3], rtol=1e-12, atol=0)
    np.testing.assert_array_equal(core.gyro_bias, want[4])
    if "sensors" in sensors and "gyro" in sensors["sensors"]:   # at the layout's slice
        assert np.abs(got["obs"][:, core.layout["gyro"].slice]).max() > 0


@pytest.mark.parametrize("noise", [True, False])
def test_compiled_tachometer_equals_the_numpy_formulation(noise, rng):
    """Reaction wheels: the tachometer channel (Eq. W1 plus noise, scaled and clipped) and the
    other channels of the compiled sensors against the readable ones, on random states whose
    rotors run from standstill to past the clip (so the clip is exercised)."""
    n = 6
    env = FlexSatVectorEnv(n, task="slew", config="wheel_slew", sensors={"noise": noise})
    env.reset(seed=2)
    core = env.core
    m = core.model
    core.x[:] = _random_states(core, rng, n)
    core.x[:, m.sl_wheels] = rng.normal(0, 1.0, (n, m.n_wheels)) * m.wheel_arrays.max_speed \
        * m.wheel_arrays.inertia * rng.choice([0.5, 150.0], (n, 1))
    core.q_target[:] = quat_from_rotvec(rng.normal(0, 0.3, (n, 3)))
    core._Lt[:] = left_product_matrix(core.q_target * _CONJ)
    core.prev_action[:] = rng.uniform(-1, 1, (n, m.n_wheels))
    rn = rng.standard_normal((n, core.n_normal)) * 50.0
    want = oracle_measure(core, core.x, core.q_target, rn, core.gyro_bias, core.prev_action)
    got = core._measure(np.arange(n), rn)
    sl = core.layout["wheel_speed"].slice
    clip = core.layout.cfg.obs_clip
    assert (np.abs(want[0][:, sl]) == clip).any() and (np.abs(want[0][:, sl]) < 0.9 * clip).any()
    # the kernel multiplies by 1 / I where numpy divides by I: equal to float32 rounding
    np.testing.assert_allclose(got["obs"][:, sl], want[0][:, sl], rtol=3e-7, atol=1e-7)
    rest = np.ones(core.layout.size, bool)
    rest[sl] = False
    np.testing.assert_array_equal(got["obs"][:, rest], want[0][:, rest])
    if noise:     # the noise reaches the channel: an observation without it differs
        quiet = oracle_measure(core, core.x, core.q_target, rn * 0, core.gyro_bias, core.prev_action)[0]
        assert np.abs(quiet[:, sl] - want[0][:, sl]).max() > 1e-6


@pytest.mark.parametrize("vibration", ["modal_energy", "strain"])
def test_compiled_reward_terms_equal_the_formulas(vibration, rng):
    cfg = RewardConfig(vibration=vibration, action_rate_weight=0.3, settle_bonus=2.0,
                       settle_angle=0.5, settle_rate=0.5, settle_energy=0.5)
    B = 64
    args = (rng.uniform(0, 1, B), rng.uniform(0, 1, B), rng.uniform(0, 1, B),
            rng.normal(0, 1e-5, (B, 8)), rng.uniform(-1, 1, (B, 3)), rng.uniform(-1, 1, (B, 3)),
            rng.uniform(-1, 1, (B, 3)), rng.random(B) < 0.3)
    got, want = reward_terms(cfg, RewardInputs(*args)), oracle_terms(cfg, *args)
    assert list(got) == list(REWARD_TERMS)
    for k in REWARD_TERMS:
        np.testing.assert_allclose(got[k], want[k], rtol=1e-14, atol=0, err_msg=k)
    assert (got["settle"] > 0).any() and (got["settle"] == 0).any()
    assert (got["termination"] < 0).any() and (got["termination"] == 0).any()


def test_elastic_energy_equals_the_dynamics_modal_energy(rng):
    env = FlexSatEnv()
    m = env.core.model
    eta, ed = rng.normal(0, 0.02, (7, m.n_elastic)), rng.normal(0, 0.05, (7, m.n_elastic))
    np.testing.assert_allclose(elastic_energy(m, eta, ed), m.modal_energy(eta, ed), rtol=1e-13)


@pytest.mark.parametrize("vector", [False, True])
def test_step_reward_is_the_sum_of_the_terms_and_the_formulas(vector, rng):
    """A whole step: the reward terms in info are the formulas evaluated on the info's true
    quantities, and the reward is their sum in the order of the names."""
    kw = {"task": "disturbance", "reward": {"action_rate_weight": 0.2}}
    env = FlexSatVectorEnv(3, **kw) if vector else FlexSatEnv(**kw)
    env.reset(seed=4)
    core = env.core
    prev = np.zeros((core.B, 3))
    for _ in range(20):
        a = rng.uniform(-1, 1, (core.B, 3))
        _, r, term, _, info = env.step(a if vector else a[0])
        tq = np.atleast_2d(info["torque"])
        e = np.atleast_2d(info["attitude_error"])
        omega = np.atleast_2d(info["state"])[:, core.model.sl_omega]
        want = oracle_terms(env.config.reward, np.linalg.norm(e, axis=1),
                            np.linalg.norm(omega, axis=1), np.atleast_1d(info["elastic_energy"]),
                            np.atleast_2d(info["strain"]), tq / core.actuator.max_torque, a, prev,
                            np.atleast_1d(term))
        got = info["reward_terms"]
        total = 0
        for k in REWARD_TERMS:
            np.testing.assert_allclose(got[k], want[k], rtol=1e-12, atol=1e-15, err_msg=k)
            total = total + np.asarray(got[k])
        np.testing.assert_array_equal(r, total)
        prev = a


def test_divergence_check_restores_the_state_and_names_the_component():
    """A non-finite stepped state (component 17) and a too fast hub rate: both rows get their
    previous state back, with the status bits the core words as reasons."""
    env = FlexSatVectorEnv(3, task="vibration")
    env.reset(seed=0)
    core = env.core
    m = core.model
    X0 = core.x.copy()
    X = X0 + 1e-3
    X[0, 17] = np.nan
    X[1, m.sl_omega] = [0.0, 0.0, 1.01 * MAX_ROTATION_PER_STEP / core.dt]
    B, ns = 3, core.layout.n_strain
    out = dict(obs=np.empty((B, core.layout.size), np.float32), err=np.empty((B, 3)),
               strain=np.empty((B, ns)), energy=np.empty(B), fastest=np.empty(B),
               status=np.empty(B, np.int64), terms=np.empty((step_kernels.N_TERMS, B)),
               reward=np.empty(B))
    a = np.zeros((B, 3))
    n = step_kernels.post_step(np.arange(B), X, X0, np.ones(B, bool), core._Lt,
                           np.zeros((B, core.n_normal)), core.gyro_bias.copy(), a, a, a,
                           core.actuator.max_torque, *core._entries[0].arrays, core._P, core._I,
                           steps := np.array([4, 5, 6]), *out.values())
    st = out["status"]
    assert n == 2
    np.testing.assert_array_equal(steps, [5, 6, 7])
    assert st[0] & step_kernels.BAD_NONFINITE and st[0] >> step_kernels.STATUS_SHIFT == 17
    assert st[1] == step_kernels.BAD_FAST and st[2] == 0
    np.testing.assert_array_equal(X[:2], X0[:2])
    np.testing.assert_array_equal(X[2], X0[2] + 1e-3)
    assert out["fastest"][0] == np.inf
    np.testing.assert_allclose(out["fastest"][1], 1.01 * MAX_ROTATION_PER_STEP / core.dt, rtol=1e-15)
    np.testing.assert_array_equal(out["terms"][5], [-100.0, -100.0, 0.0])


def test_clip_action_reports_the_first_non_finite_entry():
    a = np.array([[0.5, 2.0, -3.0], [0.1, np.inf, np.nan]])
    assert step_kernels.clip_action(a) == 4
    np.testing.assert_array_equal(a[0], [0.5, 2.0, -3.0])     # nothing clipped then
    b = np.array([0.5, 2.0, -3.0])
    assert step_kernels.clip_action(b) == -1
    np.testing.assert_array_equal(b, [0.5, 1.0, -1.0])
    with pytest.raises(ValueError, match=r"found np.float64\(inf\) at index \[1, 1\]"):
        validate_action(a, (2, 3))
    src = np.array([2.0, 0.0, -2.0], dtype=np.float32)
    np.testing.assert_array_equal(validate_action(src, (3,)), [1.0, 0.0, -1.0])
    np.testing.assert_array_equal(src, [2.0, 0.0, -2.0])     # the caller's array is untouched


def test_info_deep_copy_is_a_deep_copy():
    """SB3's DummyVecEnv deep-copies infos: the single env's quick copy is equal and shares
    nothing mutable, including what a wrapper adds."""
    env = FlexSatEnv()
    env.reset(seed=0)
    info = env.step(np.zeros(3))[4]
    info["episode"] = {"r": 1.0, "l": 3, "nested": [1, 2]}
    c = copy.deepcopy(info)
    assert isinstance(c, dict) and list(c) == list(info)
    for k, v in info.items():
        if isinstance(v, np.ndarray):
            np.testing.assert_array_equal(c[k], v)
            assert c[k] is not v and not np.shares_memory(c[k], v)
        else:
            assert c[k] == v
    assert c["reward_terms"] is not info["reward_terms"]
    assert c["episode"]["nested"] is not info["episode"]["nested"]
    c["state"][0] = 123.0
    assert info["state"][0] != 123.0


def test_import_compiles_no_env_kernel():
    """The env kernels compile lazily: none after ``import flexsat_gym``; a single env's steps
    compile (or load) one signature of each it uses."""
    code = (
        "import gymnasium as gym, flexsat_gym\n"
        "from flexsat_gym.envs import step_kernels as c\n"
        "ks = (c.post_step, c.sense, c.clip_action)\n"
        "print(*[len(k.signatures) for k in ks])\n"
        "env = gym.make('FlexSat-Vibration-v0'); env.reset(seed=0)\n"
        "for _ in range(3): env.step(env.action_space.sample())\n"
        "print(*[len(k.signatures) for k in ks])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["0", "0", "0", "1", "1", "1"]


def test_envs_with_the_same_physics_share_one_model_and_keep_their_results():
    """Cores asking for the same physics share one model entry (one set of propagators for
    SB3's 8 envs); a different spacecraft or dt gets its own; a shared model gives the same
    trajectory as a freshly built one."""
    a, b = FlexSatEnv(), FlexSatEnv()
    assert a.core.model is b.core.model
    assert FlexSatEnv(dt=0.04).core.model is not a.core.model
    stiff = {"name": "stiff", "appendages": [{"bending_stiffness": 2e4, "name": "w"}]}
    assert FlexSatEnv(spacecraft=stiff).core.model is not a.core.model
    from flexsat_gym.envs import core as core_mod

    def run(env):
        env.reset(seed=3)
        return np.array([env.step(np.array([0.3, -0.2, 0.5]))[0] for _ in range(20)])

    shared = run(b)
    core_mod._SHARED_MODELS.clear()
    fresh = FlexSatEnv()
    assert fresh.core.model is not a.core.model
    np.testing.assert_array_equal(run(fresh), shared)


def test_noise_rows_come_in_order_and_blocks_refill_from_the_env_generator():
    """Each step consumes the next row of the env's block; a used-up block is redrawn from the
    env's own generator (so the single env and env i of a vector env share the stream)."""
    from flexsat_gym.envs.core import NOISE_BLOCK

    env = FlexSatVectorEnv(2, task="disturbance")
    env.reset(seed=9)
    core = env.core
    rngs = [np.random.default_rng(1), np.random.default_rng(2)]
    block0 = core._blockN.copy()
    core._ptr[:] = [NOISE_BLOCK - 1, 3]
    rn, _ = core._rows(core._all, rngs)
    np.testing.assert_array_equal(rn[0], block0[0, NOISE_BLOCK - 1])
    np.testing.assert_array_equal(rn[1], block0[1, 3])
    rn, ru = core._rows(core._all, rngs)          # env 0's block is used up: redrawn from rngs[0]
    fresh = np.random.default_rng(1)
    np.testing.assert_array_equal(rn[0], fresh.standard_normal((NOISE_BLOCK, core.n_normal))[0])
    np.testing.assert_array_equal(ru[0], fresh.random((NOISE_BLOCK, core.n_uniform))[0])
    np.testing.assert_array_equal(rn[1], block0[1, 4])
    np.testing.assert_array_equal(core._ptr, [1, 5])


def test_compiled_actuator_equals_the_documented_stages(rng):
    """Delay 2 steps, lag (alpha), rate limit and saturation, against the numpy stages."""
    from flexsat_gym.envs.actuator import Actuator
    from flexsat_gym.envs.config import ActuatorConfig

    cfg = ActuatorConfig(max_torque=[1.0, 2.0, 0.5], delay_steps=2, lag_time_constant=0.1,
                         rate_limit=3.0, saturation=[0.8, 1.5, 0.4])
    act = Actuator(cfg, 0.05, 4)
    alpha, md = 1.0 - np.exp(-0.05 / 0.1), 3.0 * 0.05
    buf, tq = np.zeros((4, 2, 3)), np.zeros((4, 3))
    for _ in range(30):
        a = rng.uniform(-1, 1, (4, 3))
        cmd, buf = buf[:, 0].copy(), np.concatenate([buf[:, 1:], (a * cfg.max_torque)[:, None]], 1)
        want = tq + alpha * (cmd - tq)
        want = tq + np.clip(want - tq, -md, md)
        tq = np.clip(want, -np.array(cfg.saturation), np.array(cfg.saturation))
        np.testing.assert_array_equal(act.apply(a), tq)
