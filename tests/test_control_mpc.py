"""The ``mpc`` baseline (receding horizon from the LQG's estimate on the nominal model) and the
oracle's solver fall-backs."""

import os
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401  (registers the ids)
from flexsat_gym.control import make_baseline
from flexsat_gym.envs.vector import FlexSatVectorEnv

if os.environ.get("FLEXSAT_CI"):        # CI: the oracle extra must be there
    import cvxpy  # noqa: F401
else:
    cvxpy = pytest.importorskip("cvxpy", reason="mpc needs the 'oracle' extra (cvxpy, clarabel)")

RATE = "FlexSat-VibrationRateLimited-v0"
RANDOM = "FlexSat-VibrationActuatorRandomized-v0"


def vec(env_id, n=2, **kw):
    spec = gym.spec(env_id)
    return FlexSatVectorEnv(num_envs=n, **{**spec.kwargs, "max_episode_steps": spec.max_episode_steps, **kw})


def run(venv, pol, seed, steps):
    obs, _ = venv.reset(seed=seed)
    state, first, total, seen = None, np.ones(venv.num_envs, bool), np.zeros(venv.num_envs), []
    for _ in range(steps):
        a, state = pol.predict(obs, state, episode_start=first)
        seen.append((obs.copy(), a.copy()))
        first[:] = False
        obs, r, te, tr, _ = venv.step(a)
        total += r
    return total, seen


def test_unconstrained_mpc_is_the_lqr_gain():
    """Analytic check: with the pointing term's tangent quadratic and the LQR cost-to-go after
    the horizon, a problem whose constraints are all inactive (a tiny state) is the LQR problem,
    so the first planned command is -K s0 of the LQG's own gain (same weights; no rate limit on
    this task, so no rate penalty); a double-counted terminal stage or a wrong weight moves it."""
    venv = vec("FlexSat-Vibration-v0", 1)
    mpc = make_baseline("mpc", venv, mpc_horizon=8)
    K = mpc.lqg.K
    s0 = np.random.default_rng(3).normal(size=K.shape[1]) * 1e-7
    U, status, _ = mpc.problem.solve(s0, np.zeros((8, 3)), np.zeros(3))
    assert status == "optimal"
    np.testing.assert_allclose(U[0], -K @ s0, rtol=1e-3, atol=1e-4 * np.abs(K @ s0).max())


def test_mpc_predicts_for_one_env_and_a_batch_within_the_action_box():
    env = gym.make(RATE, max_episode_steps=20)
    obs, _ = env.reset(seed=0)
    a, _ = make_baseline("mpc", env).predict(obs)
    assert a.shape == (3,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
    venv = vec(RATE, 3, max_episode_steps=20)
    mpc = make_baseline("mpc", venv, mpc_horizon=6, mpc_replan_every=3)
    ret, seen = run(venv, mpc, 5, 7)
    assert all(a.shape == (3, 3) and np.all(np.abs(a) <= 1.0) for _, a in seen)
    assert mpc.solves == 3 * 3 and mpc.fallbacks == 0        # steps 0, 3, 6 of each env
    assert np.isfinite(ret).all()


def test_mpc_options_are_checked():
    venv = vec(RATE, 1)
    with pytest.raises(ValueError, match="mpc_horizon: expected an integer >= 1, found 0"):
        make_baseline("mpc", venv, mpc_horizon=0)
    with pytest.raises(ValueError, match="mpc_replan_every: expected at most mpc_horizon"):
        make_baseline("mpc", venv, mpc_horizon=5, mpc_replan_every=6)


def test_mpc_never_reads_the_truth():
    """The actions are a function of the observations only: a second controller built on an env
    whose hidden truth differs (another episode's randomised structure and initial state, the
    true state tampered with), fed the first env's observations, gives the same actions, bit for
    bit.  The full-state LQR, which reads the true state from its env, fails the same check
    (so the check can fail)."""
    a_env, b_env = vec(RANDOM, 1, max_episode_steps=30), vec(RANDOM, 1, max_episode_steps=30)
    b_env.reset(seed=77)
    b_env.core.x[:] = b_env.core.x + 1e-3
    mpc_a, mpc_b = (make_baseline("mpc", e, mpc_horizon=6) for e in (a_env, b_env))
    _, seen = run(a_env, mpc_a, 11, 12)
    state, first = None, np.ones(1, bool)
    for obs, act in seen:
        got, state = mpc_b.predict(obs, state, episode_start=first)
        first[:] = False
        np.testing.assert_array_equal(got, act)
    lqr_a, lqr_b = make_baseline("lqr", a_env), make_baseline("lqr", b_env)
    assert not np.array_equal(lqr_a.predict(seen[0][0])[0], lqr_b.predict(seen[0][0])[0])


def test_a_failed_solve_falls_back_to_the_lqg_warns_once_and_is_counted(monkeypatch):
    from flexsat_gym.control import oracle

    venv = vec(RATE, 2, max_episode_steps=6)
    mpc = make_baseline("mpc", venv, mpc_horizon=5)
    lqg = make_baseline("lqg", venv)
    monkeypatch.setattr(oracle.ConvexProblem, "solve", lambda self, s0, W, u: (None, "infeasible", 0.0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        _, seen = run(venv, mpc, 1000, 6)
    msgs = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(msgs) == 1 and "failed (infeasible) for env 0 at step 0" in msgs[0]
    assert mpc.fallbacks == 12 and mpc.fallback_events[:2] == [(0, 0, "infeasible"), (1, 0, "infeasible")]
    state, first = None, np.ones(2, bool)
    for obs, act in seen:                     # every command is the LQG's on the same observations
        want, state = lqg.predict(obs, state, episode_start=first)
        first[:] = False
        np.testing.assert_array_equal(act, want)


def test_evaluate_writes_the_fallbacks_timing_and_privilege(monkeypatch):
    from flexsat_gym.agents.evaluate import EvalSpec, evaluate
    from flexsat_gym.control import oracle

    calls = []
    real = oracle.ConvexProblem.solve

    def fail_every_third(self, s0, W, u):
        calls.append(1)
        return (None, "solver error: forced", 0.0) if len(calls) % 3 == 0 else real(self, s0, W, u)

    monkeypatch.setattr(oracle.ConvexProblem, "solve", fail_every_third)
    kw = {"max_episode_steps": 6}
    with pytest.warns(RuntimeWarning, match="solve failed"):
        m = evaluate(EvalSpec(RATE, "mpc", 2, 500, env_kwargs=kw, plots=False, normalize=False,
                              policy_options={"mpc_horizon": 4, "mpc_replan_every": 2}))
    solves = m["mpc_solves"]
    assert m["privileged"] is False and m["policy_options"] == {"mpc_horizon": 4, "mpc_replan_every": 2}
    assert m["mpc_fallbacks"] == len(m["mpc_fallback_events"]) > 0
    assert {e["seed"] for e in m["mpc_fallback_events"]} <= {500, 501}
    assert solves >= 6                        # at least steps 0, 2, 4 of both episodes
    assert 0 < m["policy_ms_per_step"]["mean"] <= m["policy_ms_per_step"]["max"]
    assert m["mpc_solve_ms"]["max"] >= m["mpc_solve_ms"]["mean"] > 0
    z = evaluate(EvalSpec(RATE, "zero", 1, 0, env_kwargs=kw, plots=False, normalize=False))
    assert z["privileged"] is False and "mpc_fallbacks" not in z and z["policy_ms_per_step"]["mean"] >= 0


def test_bad_baseline_options_are_one_error_line(tmp_path):
    from flexsat_gym.agents.errors import AgentsError
    from flexsat_gym.agents.evaluate import EvalSpec, evaluate
    from flexsat_gym.cli.evaluate import baseline_options

    assert baseline_options("mpc_horizon=300,mpc_replan_every=200,x=0.5,y=true,z=word") == {
        "mpc_horizon": 300, "mpc_replan_every": 200, "x": 0.5, "y": True, "z": "word"}
    for bad in ("mpc_horizon", "=3", "a=1,a=2", "a=1,,b=2"):
        with pytest.raises(AgentsError, match="--baseline-options"):
            baseline_options(bad)
    with pytest.raises(AgentsError, match="baseline 'mpc' on .*unexpected keyword argument 'horizon'"):
        evaluate(EvalSpec(RATE, "mpc", 1, 0, env_kwargs={"max_episode_steps": 3}, normalize=False,
                          plots=False, policy_options={"horizon": 3}))
    with pytest.raises(AgentsError, match="policy_options: expected options of a baseline given by name"):
        EvalSpec(RATE, "oracle", 1, 0, policy_options={"mpc_horizon": 3})
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")])}
    r = subprocess.run([sys.executable, "-m", "flexsat_gym.cli", "evaluate", RATE, "--policy", "mpc",
                        "--baseline-options", "mpc_horizon=-1", "--episodes", "1", "--no-normalize",
                        "--out", str(tmp_path / "x")], capture_output=True, text=True, env=env, timeout=300)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("flexsat evaluate: error: baseline 'mpc'") and "mpc_horizon: expected" in last


@pytest.mark.slow
def test_oracle_solves_slew_seed_5000_at_step_200():
    """Clarabel stops with NumericalError before its first iteration on the re-plan of Slew
    episode seed 5000 at step 200 (at the tight tolerances and at its defaults, from a fresh
    solver); a later attempt of the oracle's (more equilibration, else SCS) solves it."""
    venv = vec("FlexSat-Slew-v0", 1)          # the full episode's problem (300-step horizon)
    orc = make_baseline("oracle", venv)
    run(venv, orc, 5000, 201)
    assert orc.solves == 2 and orc.inaccurate_solves == 0
    assert orc.solve_retries >= 1


def test_seed_sweep_reports_each_failed_episode_with_its_seed_and_step(monkeypatch):
    from flexsat_gym.control import oracle

    kw = {"max_episode_steps": 12}
    ok = oracle.seed_sweep("FlexSat-VibrationActuator-v0", [1000], env_kwargs=kw, max_steps=4)
    assert ok["episodes"] == 1 and ok["failures"] == [] and ok["solves"] == 1
    real, calls = oracle.ConvexProblem.solve, []

    def odd_calls_fail(self, s0, W, u):
        calls.append(1)
        return (None, "infeasible", 0.0) if len(calls) % 2 else real(self, s0, W, u)

    monkeypatch.setattr(oracle.ConvexProblem, "solve", odd_calls_fail)
    lines = []
    rep = oracle.seed_sweep("FlexSat-VibrationActuator-v0", [1000, 1001, 1002], env_kwargs=kw,
                            max_steps=2, log=lines.append)
    assert rep["episodes"] == 3 and len(lines) == 3 and "seed 1000: FAILED at step 0" in lines[0]
    assert [(f["seed"], f["step"]) for f in rep["failures"]] == [(1000, 0), (1002, 0)]
    assert all("solve failed (infeasible) for env 0 at step 0" in f["message"] for f in rep["failures"])
    assert rep["solves"] == 3


def test_mpc_plans_the_wheels_from_the_sensors_and_its_actuator_copy():
    """On FlexSat-WheelSlew-v0 (here with a lag, so the actuator state matters) mpc plans one
    motor torque per wheel, its problem holding the wheels' speed limits; its copy of the wheel
    actuator equals the env's at every step; and it reads only the observations: a second mpc
    on an env whose hidden true state (wheel momenta included) differs, fed the first env's
    observations, gives the same actions bit for bit."""
    kw = {"actuator": {"kind": "reaction_wheels", "lag_time_constant": 0.2}, "max_episode_steps": 30}
    a_env, b_env = vec("FlexSat-WheelSlew-v0", 1, **kw), vec("FlexSat-WheelSlew-v0", 1, **kw)
    b_env.reset(seed=77)
    b_env.core.x[:] = b_env.core.x + 1e-3
    mpc_a, mpc_b = (make_baseline("mpc", e, mpc_horizon=6) for e in (a_env, b_env))
    assert mpc_a.nu == 4 and mpc_a.problem.wheels is not None
    obs, _ = a_env.reset(seed=11)
    state, first, seen = None, np.ones(1, bool), []
    for _ in range(12):
        act, state = mpc_a.predict(obs, state, episode_start=first)
        np.testing.assert_allclose(state.own_before[0], a_env.core.actuator.torque, rtol=1e-12, atol=1e-15)
        seen.append((obs.copy(), act.copy()))
        first[:] = False
        obs, *_ = a_env.step(act)
    assert act.shape == (1, 4) and np.abs(np.asarray([a for _, a in seen])).max() > 0.5
    assert np.abs(a_env.core.actuator.torque).max() > 0.05        # the lag state is not zero
    state, first = None, np.ones(1, bool)
    for obs, act in seen:
        got, state = mpc_b.predict(obs, state, episode_start=first)
        first[:] = False
        np.testing.assert_array_equal(got, act)
