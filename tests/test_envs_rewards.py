"""Each reward term against its formula (FlexSatEnv docstring, RewardConfig), with values
computed here by hand from the true state in ``info`` — not from the env's own helpers — so a
wrong weight, scale or quantity in any term fails a test (doubling the vibration term or
tripling the effort term was tried: docs/reliability.md)."""

from __future__ import annotations

import numpy as np
import pytest

from flexsat_gym.envs import FlexSatEnv
from flexsat_gym.envs.config import RewardConfig
from flexsat_gym.envs.rewards import RewardInputs, reward_terms

W = {"pointing_weight": 0.3, "pointing_scale": 0.02, "vibration_weight": 0.7, "energy_scale": 0.005,
     "effort_weight": 0.05, "action_rate_weight": 0.2, "settle_bonus": 0.0, "termination_penalty": 50.0}


def _angle(q_target, q):
    """Rotation angle [rad] of q_target* ⊗ q, by hand (Hamilton product, scalar first)."""
    w1, v1 = q_target[0], -np.asarray(q_target[1:])
    w2, v2 = q[0], np.asarray(q[1:])
    w = w1 * w2 - v1 @ v2
    v = w1 * v2 + w2 * v1 + np.cross(v1, v2)
    return 2.0 * np.arctan2(np.linalg.norm(v), abs(w))


def _energy(model, x):
    eta, ed = x[model.sl_eta], x[model.sl_eta_dot]
    return 0.5 * ed @ model.inv.Mee @ ed + 0.5 * eta @ model.inv.K @ eta


def _rollout(env, steps=25, seed=1):
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    prev = np.zeros(3)
    for _ in range(steps):
        a = rng.uniform(-1.2, 1.2, 3)           # some beyond the range: clipped
        _, r, term, _, info = env.step(a)
        yield np.clip(a, -1, 1), prev, r, info
        prev = np.clip(a, -1, 1)
        if term:
            return


@pytest.mark.parametrize("task", ["vibration", "slew", "disturbance"])
def test_each_term_matches_its_formula_by_hand(task):
    env = FlexSatEnv(task=task, reward=W, actuator={"max_torque": [0.5, 1.0, 2.0]})
    m, tmax = env.model, np.array([0.5, 1.0, 2.0])
    n = 0
    for a, prev, r, info in _rollout(env):
        x, t = info["state"], info["reward_terms"]
        e = _angle(info["target_attitude"], x[m.sl_att])
        assert t["pointing"] == pytest.approx(-0.3 * e / 0.02, rel=1e-9, abs=1e-12)
        assert t["vibration"] == pytest.approx(-0.7 * _energy(m, x) / 0.005, rel=1e-9, abs=1e-14)
        tq = info["torque"]
        np.testing.assert_allclose(tq, a * tmax, rtol=1e-12, atol=1e-15)   # ideal actuator
        assert t["effort"] == pytest.approx(-0.05 * np.mean((tq / tmax) ** 2), rel=1e-12, abs=1e-15)
        assert t["action_rate"] == pytest.approx(-0.2 * np.mean((a - prev) ** 2), rel=1e-12, abs=1e-15)
        assert t["settle"] == 0.0 and t["termination"] == 0.0
        assert r == pytest.approx(sum(t.values()), rel=1e-12)
        n += 1
    assert n == 25
    # the terms are not trivially zero here (the test could not see a wrong weight otherwise)
    assert t["pointing"] < -1e-4 and t["vibration"] < -1e-8 and t["effort"] < -1e-4


def test_strain_vibration_term_by_hand():
    env = FlexSatEnv(task="vibration", reward={**W, "vibration": "strain", "strain_scale": 2e-5},
                     sensors={"strain_stations": [0.0, 0.25, 0.5]})
    m = env.model
    for _, _, _, info in _rollout(env, steps=10):
        x = info["state"]
        eps = np.concatenate([m.strain(x, k, [f * ap.length for f in (0.0, 0.25, 0.5)]).ravel()
                              for k, ap in enumerate(m.spacecraft.appendages)])
        assert eps.size == 12
        exp = -0.7 * np.mean(eps ** 2) / 2e-5 ** 2
        assert info["reward_terms"]["vibration"] == pytest.approx(exp, rel=1e-9)
        np.testing.assert_allclose(np.sort(np.abs(info["strain"])), np.sort(np.abs(eps)), rtol=1e-9,
                                   atol=1e-15)
    assert exp < -1e-3


def test_settle_bonus_and_termination_penalty():
    cfg = {"settle_bonus": 0.25, "settle_angle": 1e-3, "settle_rate": 1e-3, "settle_energy": 1e-4,
           "termination_penalty": 42.0}
    env = FlexSatEnv(task="slew", reward=cfg, sensors={"noise": False})
    m = env.model
    env.reset(seed=0, options={"state": m.state(), "target": [1, 0, 0, 0]})   # at rest on target
    _, r, _, _, info = env.step(np.zeros(3))
    assert info["reward_terms"]["settle"] == 0.25 and r == pytest.approx(0.25, abs=1e-12)
    # 2e-3 rad off target: not settled
    x = m.state(attitude=[np.cos(1e-3), 0.0, 0.0, np.sin(1e-3)])
    env.reset(seed=0, options={"state": x, "target": [1, 0, 0, 0]})
    assert env.step(np.zeros(3))[4]["reward_terms"]["settle"] == 0.0
    # at rest on target but elastic energy 2e-4 J > settle_energy
    eta = np.zeros(m.n_elastic)
    eta[0] = 1.0
    eta *= np.sqrt(2 * 2e-4 / (eta @ m.inv.K @ eta))
    env.reset(seed=0, options={"state": m.state(eta=eta), "target": [1, 0, 0, 0]})
    assert env.step(np.zeros(3))[4]["reward_terms"]["settle"] == 0.0
    bad = FlexSatEnv(task="vibration", reward={"max_strain": 1e-9, "termination_penalty": 42.0})
    bad.reset(seed=0)
    _, r, term, _, info = bad.step(np.zeros(3))
    assert term and info["reward_terms"]["termination"] == -42.0


def test_reward_terms_function_with_hand_values():
    """The formula itself, for a batch of two, every number worked out by hand."""
    cfg = RewardConfig(pointing_weight=0.1, pointing_scale=0.5, vibration_weight=2.0, energy_scale=4.0,
                       effort_weight=0.3, action_rate_weight=0.6, settle_bonus=1.5, settle_angle=0.1,
                       settle_rate=0.1, settle_energy=0.1, termination_penalty=7.0)
    t = reward_terms(cfg, RewardInputs(
        err=np.array([1.0, 0.05]), rate=np.array([0.0, 0.01]),
        energy=np.array([2.0, 0.01]), strain=np.zeros((2, 4)),
        torque_frac=np.array([[1.0, 0.0, 0.0], [0.5, 0.5, 1.0]]),
        action=np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]),
        prev_action=np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 1.0]]),
        terminated=np.array([True, False])))
    np.testing.assert_allclose(t["pointing"], [-0.2, -0.01], rtol=1e-15)       # -0.1 e / 0.5
    np.testing.assert_allclose(t["vibration"], [-1.0, -0.005], rtol=1e-15)     # -2 E / 4
    np.testing.assert_allclose(t["effort"], [-0.1, -0.15], rtol=1e-15)         # -0.3 mean(u²)
    np.testing.assert_allclose(t["action_rate"], [-0.2, -0.4], rtol=1e-15)     # -0.6 mean(da²)
    np.testing.assert_allclose(t["settle"], [0.0, 1.5], rtol=0)
    np.testing.assert_allclose(t["termination"], [-7.0, 0.0], rtol=0)
