"""Reward-matched, actuator-aware LQR/LQG and the privileged oracle (issue 9)."""

import os

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401  (registers the ids)
from flexsat_gym.control import make_baseline
from flexsat_gym.control.design import actuated_model, design_model, reward_weights
from flexsat_gym.envs import ActuatorConfig, RewardConfig
from flexsat_gym.envs.actuator import Actuator
from flexsat_gym.envs.rewards import RewardInputs, reward_terms
from flexsat_gym.envs.vector import FlexSatVectorEnv

if os.environ.get("FLEXSAT_CI"):        # CI: the oracle extra must be there
    import cvxpy  # noqa: F401
else:
    cvxpy = pytest.importorskip("cvxpy", reason="the oracle needs the 'oracle' extra (cvxpy, clarabel)")


def vec(env_id, n=2, **kw):
    spec = gym.spec(env_id)
    return FlexSatVectorEnv(num_envs=n, **{**spec.kwargs, "max_episode_steps": spec.max_episode_steps, **kw})


def run(venv, pol, seed):
    obs, _ = venv.reset(seed=seed)
    state, first, total = None, np.ones(venv.num_envs, bool), np.zeros(venv.num_envs)
    infos = []
    while True:
        a, state = pol.predict(obs, state, episode_start=first)
        first[:] = False
        obs, r, te, tr, info = venv.step(a)
        total += r
        infos.append((state, info))
        if (te | tr).all():
            return total, infos


@pytest.mark.parametrize("lag,rate,delay", [(0.1, 2.0, 1), (0.0, None, 0), (0.05, None, 3)])
def test_actuated_model_is_the_actuator_and_the_design_model(lag, rate, delay):
    """One step of ActuatedModel == Actuator.apply followed by the ZOH design model (rate limit
    inactive); catches a wrong lag factor, buffer order or torque timing."""
    env = FlexSatVectorEnv(num_envs=1, task="vibration")
    dm = design_model(env.core.model, 0.05)
    cfg = ActuatorConfig(lag_time_constant=lag, rate_limit=rate, delay_steps=delay, max_torque=5.0)
    am = actuated_model(dm, cfg, 0.05)
    act = Actuator(cfg, 0.05, 1)
    rng = np.random.default_rng(0)
    z = rng.normal(size=dm.nz) * 1e-3
    for _ in range(6):
        u = rng.uniform(-0.02, 0.02, 3)       # small: the rate limit (2 N m/s x 0.05 s) is inactive
        s = np.concatenate([z, act.torque[0], act.buffer[0].reshape(-1)])
        s1 = am.A @ s + am.B @ u
        T1 = act.apply((u / 5.0)[None])[0]
        z = dm.Ad @ z + dm.Bd @ T1
        np.testing.assert_allclose(s1, np.concatenate([z, T1, act.buffer[0].reshape(-1)]), atol=1e-13)


def test_reward_weights_reproduce_the_quadratic_reward_terms():
    """-(s^T Q s) == vibration + effort terms of the env's reward, exactly (pointing off)."""
    env = FlexSatVectorEnv(num_envs=1, task="vibration", actuator={"lag_time_constant": 0.1, "delay_steps": 1})
    m = env.core.model
    dm = design_model(m, 0.05)
    am = actuated_model(dm, env.config.actuator, 0.05)
    rc = RewardConfig(pointing_weight=0.0, vibration_weight=0.3, effort_weight=0.02)
    Q, R, _ = reward_weights(rc, m, dm, am, np.ones(3), None)
    rng = np.random.default_rng(1)
    s = rng.normal(size=am.ns) * 1e-2
    N = m.n_elastic
    eta, ed, T = s[6:6 + N], s[6 + N:dm.nz], s[am.sl_T]
    t = reward_terms(rc, RewardInputs(np.zeros(1), np.zeros(1), m.modal_energy(eta[None], ed[None]),
                                      np.zeros((1, 2)), T[None], np.zeros((1, 3)), np.zeros((1, 3)),
                                      np.zeros(1, bool)))
    np.testing.assert_allclose(-(s @ Q @ s), t["vibration"][0] + t["effort"][0], rtol=1e-10)


def test_lqr_actuator_copy_tracks_the_env_and_never_hits_the_rate_limit():
    venv = vec("FlexSat-VibrationActuator-v0", 3)
    ctl = make_baseline("lqr", venv)
    obs, _ = venv.reset(seed=5)
    state, first = None, np.ones(3, bool)
    prev = np.zeros((3, 3))
    dmax = 2.0 * 0.05
    for _ in range(200):
        a, state = ctl.predict(obs, state, episode_start=first)
        first[:] = False
        obs, r, te, tr, info = venv.step(a)
        # the command the env got, advanced through the controller's copy = the env's torque
        np.testing.assert_allclose(ctl.advance(state.before, state.cmd).torque, info["torque"], atol=1e-6)
        assert np.abs(info["torque"] - prev).max() <= dmax * (1 + 1e-9)
        prev = info["torque"]


@pytest.mark.parametrize("env_id,better,worse,margin", [
    ("FlexSat-VibrationActuator-v0", "lqr", "pd", 10.0),      # measured -15.5 vs -60.5 (10 episodes)
    ("FlexSat-VibrationActuator-v0", "lqg", "zero", 5.0),     # -16.3 vs -34.0
    ("FlexSat-Disturbance-v0", "lqg", "pd", 0.3),             # -0.22 vs -1.12
])
def test_fair_baselines_beat_the_naive_ones(env_id, better, worse, margin):
    venv = vec(env_id, 4)
    rb, _ = run(venv, make_baseline(better, venv), 1000)
    rw, _ = run(venv, make_baseline(worse, venv), 1000)
    assert rb.mean() > rw.mean() + margin


def test_oracle_replays_the_realised_disturbance():
    """The oracle's disturbance forecast equals what the env then applies, step by step."""
    venv = vec("FlexSat-Disturbance-v0", 2)
    ctl = make_baseline("oracle", venv, replan_every=10**6, plan_horizon=30)
    venv.reset(seed=3)
    fc = [ctl._disturbance(i, 150) for i in range(2)]
    for k in range(150):
        _, _, _, _, info = venv.step(np.zeros((2, 3), np.float32))
        for i in range(2):
            np.testing.assert_allclose(info["disturbance_torque"][i], fc[i][k], atol=1e-14)


def test_oracle_beats_lqr_on_a_short_episode_and_reports_solve_time():
    venv = vec("FlexSat-VibrationActuator-v0", 2, max_episode_steps=120)
    orc = make_baseline("oracle", venv, replan_every=60)
    ro, _ = run(venv, orc, 1000)
    rl, _ = run(venv, make_baseline("lqr", venv), 1000)
    assert np.all(ro >= rl - 1e-3 * np.abs(rl))
    assert orc.solves == 4 and orc.episodes == 2 and orc.solve_time_per_episode_s > 0


def test_oracle_bad_input_names_what_is_missing():
    from flexsat_gym.control.oracle import OracleError

    with pytest.raises(OracleError, match="settle bonus"):
        make_baseline("oracle", vec("FlexSat-Vibration-v0", 1, reward={"settle_bonus": 0.1}))
    with pytest.raises(OracleError, match="no FlexSat core"):
        make_baseline("oracle", gym.make("CartPole-v1"))


def test_oracle_solver_failure_names_the_episode_seed(monkeypatch):
    from flexsat_gym.agents.errors import AgentsError
    from flexsat_gym.agents.evaluate import rollout
    from flexsat_gym.control import oracle

    def fail(self, s0, W, u_prev):
        return None, "infeasible", 0.0

    monkeypatch.setattr(oracle.ConvexProblem, "solve", fail)
    with pytest.raises(AgentsError, match=r"solve failed \(infeasible\) for env 0 .*episode seed 1007"):
        rollout("FlexSat-VibrationActuator-v0", "oracle", 1, 1007, {"max_episode_steps": 20})


def test_normalized_score_in_metrics(tmp_path, monkeypatch):
    from flexsat_gym.agents.evaluate import EvalSpec, evaluate
    from flexsat_gym.agents.metrics import normalized_score

    assert normalized_score(-5.0, -10.0, 0.0) == pytest.approx(50.0)
    assert normalized_score(-5.0, -10.0, -10.0) is None
    monkeypatch.setenv("FLEXSAT_ORACLE_CACHE", str(tmp_path / "cache"))
    kw = {"max_episode_steps": 40}
    m = evaluate(EvalSpec("FlexSat-VibrationActuator-v0", "lqr", 2, 1000, env_kwargs=kw, plots=False))
    mo = evaluate(EvalSpec("FlexSat-VibrationActuator-v0", "oracle", 2, 1000, env_kwargs=kw, plots=False))
    mz = evaluate(EvalSpec("FlexSat-VibrationActuator-v0", "zero", 2, 1000, env_kwargs=kw, plots=False))
    assert m["oracle_return"] == pytest.approx(mo["mean_return"], rel=1e-9)
    assert m["zero_return"] == pytest.approx(mz["mean_return"], rel=1e-9)
    assert mo["normalized_score"] == pytest.approx(100.0) and mo["privileged"] is True
    assert mz["normalized_score"] == pytest.approx(0.0, abs=1e-9)
    want = 100 * (m["mean_return"] - mz["mean_return"]) / (mo["mean_return"] - mz["mean_return"])
    assert m["normalized_score"] == pytest.approx(want, rel=1e-9)
    assert len(list((tmp_path / "cache").iterdir())) == 1


def test_oracle_retries_a_failed_solve_at_the_solvers_defaults(monkeypatch):
    """Clarabel at the oracle's tight tolerances failed on one Slew episode (seed 1009); the
    solve is retried once at the solver's own defaults, counted in ``retries``."""
    import cvxpy as cp

    venv = vec("FlexSat-VibrationActuator-v0", 1, max_episode_steps=20)
    orc = make_baseline("oracle", venv, replan_every=20)
    calls = []
    real = cp.Problem.solve

    def first_fails(self, *args, **kwargs):
        calls.append(dict(kwargs))
        if len(calls) == 1:
            raise cp.error.SolverError("tight tolerances stalled")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(cp.Problem, "solve", first_fails)
    ret, _ = run(venv, orc, 1000)
    assert np.isfinite(ret).all() and orc.solves == 1
    assert "tol_feas" in calls[0] and "tol_feas" not in calls[1]       # defaults the second time
    assert calls[0]["warm_start"] is False and calls[1]["warm_start"] is False   # fresh solvers
    assert orc.solve_retries == 1


def test_oracle_plan_does_not_depend_on_what_was_solved_before():
    """Each solve starts a fresh solver, so env 1's plan is the same, bit for bit, solved alone
    or right after env 0's problem.  cvxpy's default (warm_start=True) reuses the previous
    Clarabel solver object with the new data: its plans depend on what it solved before (and it
    failed on Slew episode seed 1009 after seed 1008: the next test)."""
    venv = vec("FlexSat-Slew-v0", 2, max_episode_steps=40)
    venv.reset(seed=[1008, 1009])
    alone = make_baseline("oracle", venv, plan_horizon=20).plan(1)[0]
    orc = make_baseline("oracle", venv, plan_horizon=20)
    orc.plan(0)
    np.testing.assert_array_equal(orc.plan(1)[0], alone)


def test_oracle_solves_slew_seed_1009_after_1008():
    """The Slew evaluation episodes 1000..1009 in one batch: the full 300-step problem of episode
    seed 1009 at step 0, solved right after seed 1008's, is solved at the configured tolerances
    (a reused Clarabel solver stopped there with NumericalError at iteration 3, and its retry
    kept the tight settings)."""
    venv = vec("FlexSat-Slew-v0", 2)
    venv.reset(seed=[1008, 1009])
    orc = make_baseline("oracle", venv)
    orc.plan(0)
    u, _ = orc.plan(1)
    pb = orc._problem(1)
    assert pb.prob.status == "optimal" and orc.solve_retries == 0 and orc.inaccurate_solves == 0
    assert np.all(np.abs(u) <= orc.max_torque + 1e-6)


def test_actuated_model_of_the_wheels_predicts_the_env_step():
    """With reaction wheels the actuator channels are the motor torques and their hub torque is
    ``-A^T (T - f)``: one step of the wheel ActuatedModel (friction as the known disturbance
    ``A^T f_0`` the oracle adds) against the env's physics.  Random commands from the task's
    start catch a wrong sign or transpose of G (1.9e-4 rad/s off); a step at rest with unequal
    wheel speeds and no command, where friction is all that moves the hub (1.8e-6 rad/s), catches
    a missing or wrong friction term."""
    from flexsat_gym.control.controller import design_state
    from flexsat_gym.control.oracle import ConvexProblem, ProblemOptions

    env = gym.make("FlexSat-WheelSlew-v0")
    env.reset(seed=1000)
    core = env.unwrapped.core
    m = core.model
    pb = ConvexProblem(m, env.unwrapped.config, core.dt, ProblemOptions(2, wheels=True))
    am, wa = pb.am, m.wheel_arrays
    assert am.nu == 4
    Bw = np.zeros((am.ns, 3))
    Bw[:pb.dm.nz] = pb.dm.Bd

    def one_step(a):
        x0 = core.x[0].copy()
        s0 = np.concatenate([design_state(m, x0, core.q_target[0]), core.actuator.torque[0]])
        env.step(a)
        f0 = pb.wheel_friction(x0[m.sl_wheels], x0[m.sl_omega])
        pred = am.A @ s0 + am.B @ (a * wa.max_torque) + Bw @ (wa.axes.T @ f0)
        return np.abs(pred[3:6] - design_state(m, core.x[0], core.q_target[0])[3:6]).max()

    rng = np.random.default_rng(0)
    assert max(one_step(rng.uniform(-1, 1, 4).astype(np.float32)) for _ in range(40)) < 1e-7
    env.reset(seed=1000)
    core.x[0, m.sl_wheels] = wa.inertia * np.array([600.0, 100.0, -300.0, 50.0])    # [rad/s]
    assert one_step(np.zeros(4, np.float32)) < 1e-8


def test_oracle_plans_the_wheels_within_their_speed_limits():
    """The oracle on FlexSat-WheelSlew-v0 plans one motor torque per wheel; from wheels run up
    near their speed limit, the planned and the flown speeds stay within it (no command is
    cut by the limit) while the plan still uses the wheels' full torque."""
    venv = vec("FlexSat-WheelSlew-v0", 1, max_episode_steps=60)
    orc = make_baseline("oracle", venv, replan_every=20, plan_horizon=40)
    obs, _ = venv.reset(seed=1000)
    m, wa = venv.core.model, venv.core.model.wheel_arrays
    # run wheels 1 and 3 up to 99.5 % of their limit (from the task's 90 %)
    venv.core.x[0, m.sl_wheels] += wa.inertia * 0.095 * wa.max_speed * np.array([1, 0, 1, 0])
    state, first, top, clipped, biggest = None, np.ones(1, bool), 0.0, 0, 0.0
    for _ in range(60):
        a, state = orc.predict(obs, state, episode_start=first)
        first[:] = False
        assert a.shape == (1, 4)
        biggest = max(biggest, float(np.abs(a).max()))
        obs, r, te, tr, info = venv.step(a)
        top = max(top, float(np.abs(info["wheel_speed"]).max()))
        clipped += int(info["wheel_clipped"].sum())
    assert orc.solves == 3 and clipped == 0
    assert 0.99 * wa.max_speed[0] < top <= wa.max_speed[0] * (1 + 1e-6)
    assert biggest > 0.99
