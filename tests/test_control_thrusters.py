"""The oracle and ``mpc`` with thrusters: the duty-cycle relaxation of on/off firing (the thruster
input map of the design model, the refused on/off oracle and its relaxed twin, the propellant in
the plan's cost) and ``mpc`` planning duties that the PWPF modulator turns into pulses."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401  (registers the ids)
from flexsat_gym.control import make_baseline
from flexsat_gym.control.controller import design_state
from flexsat_gym.control.design import actuated_model, design_model, thruster_input_map
from flexsat_gym.control.oracle import RELAXED_THRUSTERS, OracleError, relaxed_env_kwargs
from flexsat_gym.envs import FlexSatEnv

pytest.importorskip("cvxpy")
ID = "FlexSat-ThrusterVibration-v0"


def _duty_env(actuator=None, **kw):
    """The relaxed twin of ``ID`` (duties with on-times up to its 20 ms pulse), ``actuator``
    merged in."""
    return FlexSatEnv("vibration", config="thruster_vibration",
                      actuator={**RELAXED_THRUSTERS["actuator"], **(actuator or {})}, **kw)


def test_input_map_predicts_a_full_duty_step():
    """A duty of 1 fires the whole step: the design model's one-step prediction with
    :func:`thruster_input_map` matches the env's design state after the step (tip and hub
    thrusters, from rest, noise off) to 1 % of the largest change (measured 0.7 % on one
    attitude component, the env integrator's own error on the attitude under the fast modes the
    tip thruster excites; 1e-8 elsewhere); a map without the modal forces (the tip thruster
    through its hub torque only) is off by more than 10 %."""
    env = _duty_env(actuator={"pulse_time": None}, sensors={"noise": False})    # on-times up to dt
    env.reset(seed=0, options={"state": env.nominal_model.state()})
    m = env.nominal_model
    dm = design_model(m, env.config.dt)
    am = actuated_model(dm, env.config.actuator, env.config.dt, input_map=thruster_input_map(m, dm))
    names = [th.name for th in m.spacecraft.thrusters]
    d = np.zeros(16)
    d[names.index("tip_wing_+x_+z")], d[names.index("hub_-y_b")] = 1.0, 1.0
    s0 = np.concatenate([np.zeros(dm.nz), np.zeros(16)])
    pred = (am.A @ s0 + am.B @ d)[:dm.nz]
    env.step(d.astype(np.float32))
    true = design_state(m, env.state, env.target_attitude)
    assert np.abs(true).max() > 1e-6
    np.testing.assert_allclose(pred, true, rtol=1e-2, atol=1e-6 * np.abs(true).max())
    torque_only = dm.Bd @ (d @ env.unwrapped.core.thruster_torques)
    assert np.abs(torque_only - true).max() > 0.1 * np.abs(true).max()


def test_on_off_oracle_is_refused_and_runs_on_its_relaxation():
    env = gym.make(ID)
    with pytest.raises(OracleError, match="relaxation, run on the same env with duty-cycle commands"):
        make_baseline("oracle", env)
    kw = relaxed_env_kwargs(env.unwrapped.config, {"sensors": {"noise": False}})
    assert kw == {"sensors": {"noise": False}, "actuator": {"command": "duty_cycle"}}
    assert relaxed_env_kwargs(gym.make("FlexSat-Vibration-v0").unwrapped.config) is None


def test_relaxed_oracle_plans_duties_and_beats_the_modulated_lqg():
    """On 150 steps of seed 1000 the relaxation's oracle (duties in [0, 0.4]: on-times up to the
    on/off env's 20 ms pulse, propellant in its cost) returns more than the modulated lqg on the
    on/off env, from the same initial state, and its plan reaches that largest duty."""
    returns, top = {}, 0.0
    for name, env in (("oracle", _duty_env()), ("lqg", FlexSatEnv("vibration", config="thruster_vibration"))):
        env = gym.wrappers.TimeLimit(env, 150)
        c = make_baseline(name, env, **({"plan_horizon": 150} if name == "oracle" else {}))
        obs, _ = env.reset(seed=1000)
        st, total = None, 0.0
        for _ in range(150):
            a, st = c.predict(obs, st)
            if name == "oracle":
                assert a.min() >= -1e-6 and a.max() <= 0.4 + 1e-6
                top = max(top, float(a.max()))
            obs, r, te, tr, _ = env.step(a)
            total += r
        returns[name] = total
    assert returns["oracle"] > returns["lqg"] + 5.0
    assert top > 0.39


def test_mpc_plans_duties_and_the_modulator_fires_them():
    """``mpc`` on the on/off env plans one duty per thruster (its problem has 16 channels and the
    propellant cost) and returns on/off commands; its plan uses a wing-tip thruster (the
    allocation of body torque reserves them)."""
    env = gym.make(ID)
    c = make_baseline("mpc", env)
    assert c.inner.problem.am.nu == 16 and c.inner.problem.thrusters is not None
    obs, _ = env.reset(seed=1001)
    st, tips = None, 0.0
    names = [th.name for th in env.unwrapped.nominal_model.spacecraft.thrusters]
    tip = [j for j, n in enumerate(names) if n.startswith("tip_")]
    for _ in range(40):
        a, st = c.predict(obs, st)
        assert a.dtype == np.int8 and set(np.unique(a)) <= {0, 1}
        tips += st[0].plan[0, 0, tip].sum()
        obs, *_ = env.step(a)
    assert tips > 0.1
    assert c.inner.fallbacks == 0


def test_evaluation_normalises_by_the_relaxations_oracle(tmp_path, monkeypatch):
    """``reference_returns`` on the on/off id runs the oracle on the duty-cycle twin (the on/off
    env would refuse it) and says so; its returns are above zero thrust's on the same episodes."""
    from flexsat_gym.agents.evaluate import reference_returns

    monkeypatch.setenv("FLEXSAT_ORACLE_CACHE", str(tmp_path))
    zero, oracle, info = reference_returns(ID, 2, 1000, {"max_episode_steps": 40})
    assert info["oracle_env_kwargs"] == {"max_episode_steps": 40, **RELAXED_THRUSTERS}
    assert all(o > z for o, z in zip(oracle, zero, strict=True))
