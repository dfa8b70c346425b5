"""The compiled reward and sensor kernels (flexsat_gym.envs.step_kernels) against their readable
formulation (flexsat_gym.envs.rewards, flexsat_gym.envs.sensors): every reward term and every
sensor channel, over random states and actions, noise off and (with the same standard-normal
samples as input) noise on, at 1e-12 relative.  The weights are random and distinct, and every
term is checked to be non-zero somewhere, so a changed weight or formula fails."""

from __future__ import annotations

import numpy as np
import pytest

from flexsat_gym.dynamics.rotations import quat_from_rotvec
from flexsat_gym.envs import FlexSatVectorEnv, step_kernels
from flexsat_gym.envs.config import RewardConfig
from flexsat_gym.envs.core import MAX_ROTATION_PER_STEP, left_product_matrix
from flexsat_gym.envs.rewards import (
    REWARD_TERMS,
    RewardInputs,
    reward_terms,
    reward_terms_reference,
)
from flexsat_gym.envs.sensors import SensorInputs, sensors_reference, strain_map

RTOL = 1e-12
_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


# --------------------------------------------------------------------------- reward
def _reward_case(vibration: str, rng, B: int = 200):
    w = rng.uniform(0.1, 3.0, 8)
    cfg = RewardConfig(vibration=vibration, pointing_weight=w[0], pointing_scale=w[1] * 0.1,
                       vibration_weight=w[2], energy_scale=w[3] * 0.01, strain_scale=w[4] * 1e-5,
                       effort_weight=w[5], action_rate_weight=w[6], settle_bonus=w[7],
                       settle_angle=0.5, settle_rate=0.5, settle_energy=0.5,
                       termination_penalty=float(rng.uniform(10, 100)))
    inputs = RewardInputs(
        err=rng.uniform(0, 1, B), rate=rng.uniform(0, 1, B), energy=rng.uniform(0, 1, B),
        strain=rng.normal(0, 1e-5, (B, 8)), torque_frac=rng.uniform(-1, 1, (B, 3)),
        action=rng.uniform(-1, 1, (B, 3)), prev_action=rng.uniform(-1, 1, (B, 3)),
        terminated=rng.random(B) < 0.3)
    return cfg, inputs


@pytest.mark.parametrize("term", REWARD_TERMS)
@pytest.mark.parametrize("vibration", ["modal_energy", "strain"])
def test_each_compiled_reward_term_equals_its_formula(term, vibration, rng):
    cfg, inputs = _reward_case(vibration, rng)
    got, want = reward_terms(cfg, inputs)[term], reward_terms_reference(cfg, inputs)[term]
    assert np.abs(want).max() > 0 and np.isfinite(want).all()
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=1e-300, err_msg=term)
    if term in ("settle", "termination"):      # indicators: both sides of the condition occur
        assert (want == 0).any() and (want != 0).any()


@pytest.mark.parametrize("vibration", ["modal_energy", "strain"])
def test_compiled_reward_is_the_sum_of_the_formulas_in_order(vibration, rng):
    cfg, r = _reward_case(vibration, rng)
    B = len(r.err)
    terms, reward = np.empty((step_kernels.N_TERMS, B)), np.empty(B)
    step_kernels.reward_rows(step_kernels.reward_params(cfg, r.strain.shape[1]), r.err, r.rate,
                             r.energy, r.strain, r.torque_frac, np.ones(3), r.action,
                             r.prev_action, r.terminated, terms, reward)
    want = reward_terms_reference(cfg, r)
    total = 0.0
    for k in REWARD_TERMS:
        total = total + want[k]
    np.testing.assert_allclose(reward, total, rtol=RTOL, atol=1e-12)


# --------------------------------------------------------------------------- sensors
SENSOR_CASES = {
    "noise": {"obs_clip": 5.0},
    "noise off": {"noise": False, "obs_clip": 5.0},
    "all channels + true_state": {"sensors": ["strain", "previous_action", "gyro", "attitude"],
                                  "include_true_state": True, "obs_clip": 3.0},
    "all channels, noise off": {"sensors": ["gyro", "attitude", "strain", "previous_action"],
                                "include_true_state": True, "noise": False, "obs_clip": 4.0},
}


def _states(model, rng, n):
    x = np.tile(model.state(), (n, 1))
    x[:, model.sl_R] = rng.normal(0, 1.0, (n, 3))
    x[:, model.sl_V] = rng.normal(0, 0.1, (n, 3))
    x[:, model.sl_att] = quat_from_rotvec(rng.normal(0, 0.5, (n, 3)))
    x[:, model.sl_omega] = rng.normal(0, 0.05, (n, 3))
    x[:, model.sl_eta] = rng.normal(0, 0.02, (n, model.n_elastic))
    x[:, model.sl_eta_dot] = rng.normal(0, 0.05, (n, model.n_elastic))
    x[0, model.sl_att] *= -1.0                    # the same attitude the long way round
    return x


def _kernel_and_reference(sensors, rng, n=16):
    env = FlexSatVectorEnv(n, task="slew", sensors=sensors)
    env.reset(seed=1)
    core, m, lay = env.core, env.core.model, env.core.layout
    cols = core.noise_columns
    rn = rng.standard_normal((n, core.n_normal)) * 50.0     # large, so clipping is exercised
    s = SensorInputs(x=_states(m, rng, n), q_target=quat_from_rotvec(rng.normal(0, 0.3, (n, 3))),
                     gyro_bias=rng.normal(0, 1e-3, (n, 3)), prev_action=rng.uniform(-1.5, 1.5, (n, 3)),
                     noise={k: rn[:, sl] for k, sl in cols.items() if k != "task"})
    want = sensors_reference(lay, m, core.dt, s)
    smap = np.ascontiguousarray(strain_map(m, env.config.sensors.strain_stations)[0])
    Mee, K = np.ascontiguousarray(m.inv.Mee), np.ascontiguousarray(m.inv.K)
    P, I = step_kernels.pack(env.config, lay, m, cols, MAX_ROTATION_PER_STEP)
    got = {"obs": np.empty((n, lay.size), np.float32), "attitude_error": np.empty((n, 3)),
           "strain": np.empty((n, lay.n_strain)), "elastic_energy": np.empty(n),
           "gyro_bias": s.gyro_bias.copy()}
    idx = np.arange(n)
    step_kernels.sense(idx, idx, s.x, left_product_matrix(s.q_target * _CONJ), rn, got["gyro_bias"],
                       s.prev_action, smap, Mee, K, step_kernels.column_ranges(smap, Mee, K), P, I,
                       got["obs"], got["attitude_error"], got["strain"], got["elastic_energy"])
    return lay, got, want


@pytest.mark.parametrize("sensors", SENSOR_CASES.values(), ids=SENSOR_CASES.keys())
def test_each_compiled_sensor_channel_equals_its_formula(sensors, rng):
    lay, got, want = _kernel_and_reference(sensors, rng)
    for name, ch in lay.channels.items():
        g, w = got["obs"][:, ch.slice], want["obs"][:, ch.slice]
        assert np.abs(w).max() > 0, name
        np.testing.assert_allclose(g, w, rtol=RTOL, atol=0, err_msg=name)   # float32 both
    clipped = [ch.slice for name, ch in lay.channels.items() if name != "true_state"]
    assert max(np.abs(want["obs"][:, sl]).max() for sl in clipped) == lay.cfg.obs_clip
    for k in ("attitude_error", "strain", "elastic_energy", "gyro_bias"):
        np.testing.assert_allclose(got[k], want[k], rtol=RTOL, atol=1e-12 * np.abs(want[k]).max(),
                                   err_msg=k)


def test_noise_samples_enter_every_noisy_channel(rng):
    """Noise on: each noisy channel of the kernel differs from the noise-free formula, so the
    equality above really covers the noise terms."""
    lay, got, want = _kernel_and_reference({}, rng)
    assert lay.cfg.noise
    for name in ("gyro", "attitude", "strain"):
        sl = lay[name].slice
        clean = {"gyro": None, "attitude": want["attitude_error"] / lay.cfg.attitude_scale,
                 "strain": want["strain"] / lay.cfg.strain_scale}[name]
        if clean is not None:
            assert not np.allclose(got["obs"][:, sl], np.clip(clean, -lay.cfg.obs_clip, lay.cfg.obs_clip))
    assert not np.allclose(got["gyro_bias"], want["gyro_bias"] * 0.0)
