"""Classical baselines designed from the linearised model (issue 3)."""

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401  (registers the ids)
from flexsat_gym.control import (
    BASELINES,
    design_model,
    first_flexible_mode,
    make_baseline,
    shaper_impulses,
)
from flexsat_gym.dynamics import HybridModel, default_spacecraft


@pytest.fixture(scope="module")
def model():
    return HybridModel(default_spacecraft())


def run_episode(env, ctl, seed, max_steps=None):
    obs, info = env.reset(seed=seed)
    state, start, total, n = None, True, 0.0, 0
    while True:
        a, state = ctl.predict(obs, state, episode_start=np.array([start]))
        start = False
        obs, r, term, trunc, info = env.step(a)
        total += r
        n += 1
        if term or trunc or (max_steps and n >= max_steps):
            return total, info


def test_design_model_matches_the_nonlinear_step(model):
    dm = design_model(model)
    N = model.n_elastic
    assert dm.nz == 6 + 2 * N
    rng = np.random.default_rng(0)
    z = np.concatenate([rng.normal(size=3) * 1e-6, rng.normal(size=3) * 1e-7,
                        rng.normal(size=N) * 1e-6, rng.normal(size=N) * 1e-6])
    u = np.array([0.01, -0.02, 0.03])
    from flexsat_gym.dynamics.rotations import quat_from_rotvec, quat_multiply, quat_to_rotvec

    x = model.state(attitude=quat_from_rotvec(z[0:3]), omega=z[3:6], eta=z[6:6 + N], eta_dot=z[6 + N:])
    x1 = model.simulate(x, [0.0, model.dt], torque=u, method="reference")[-1]
    e1 = quat_to_rotvec(quat_multiply(np.array([1.0, 0, 0, 0]), x1[model.sl_att]))
    z1 = np.concatenate([e1, x1[model.sl_omega], x1[model.sl_eta], x1[model.sl_eta_dot]])
    zl = dm.Ad @ z + dm.Bd @ u
    np.testing.assert_allclose(z1, zl, rtol=1e-6, atol=1e-6 * np.abs(zl).max())


def test_lqr_closed_loop_is_stable(model):
    env = gym.make("FlexSat-Vibration-v0")
    ctl = make_baseline("lqr", env)
    dm, am = ctl.dm, ctl.am
    rho = np.abs(np.linalg.eigvals(am.A - am.B @ ctl.K)).max()
    assert rho < 1.0
    # open loop has rigid-body poles on the unit circle
    assert np.abs(np.linalg.eigvals(dm.Ad)).max() > 0.999999


def test_shaper_impulses_cancel_the_mode():
    wn, zeta = 3.9, 0.01
    for kind in ("zv", "zvd"):
        a, t = shaper_impulses(kind, wn, zeta)
        assert abs(a.sum() - 1.0) < 1e-12
        wd = wn * np.sqrt(1 - zeta**2)
        residual = np.abs(np.sum(a * np.exp(zeta * wn * t) * np.exp(1j * wd * t)))
        assert residual < 1e-12
    # ZVD is also insensitive to the frequency (zero derivative of the residual)
    a, t = shaper_impulses("zvd", wn, 0.0)
    d = np.abs(np.sum(a * 1j * t * np.exp(1j * wn * t)))
    assert d < 1e-12
    with pytest.raises(ValueError, match="expected 'zv' or 'zvd'"):
        shaper_impulses("ei", wn)


def test_first_flexible_mode_is_a_torque_controllable_one(model):
    """The lowest free-free pair (0.615 Hz, symmetric wing bending: the hub only translates) is
    not excited by a yaw torque; the yaw-coupled antisymmetric pair at 1.32 Hz is."""
    wz, zeta = first_flexible_mode(model, [0, 0, 1])
    f = model.natural_frequencies()
    assert np.min(np.abs(f - wz * np.sqrt(1 - zeta**2))) < 1e-9 * wz
    assert abs(wz / (2 * np.pi) - 1.323) < 2e-3
    assert f.min() < 0.7 * wz


@pytest.mark.parametrize("env_id", ["FlexSat-Vibration-v0", "FlexSat-Slew-v0", "FlexSat-Disturbance-v0"])
def test_lqr_beats_zero_torque_on_every_task(env_id):
    env = gym.make(env_id)
    steps = 300
    r_lqr = [run_episode(env, make_baseline("lqr", env), s, steps)[0] for s in (0, 1)]
    r_zero = [run_episode(env, make_baseline("zero", env), s, steps)[0] for s in (0, 1)]
    assert np.mean(r_lqr) > np.mean(r_zero)


def test_lqg_without_noise_approaches_lqr():
    env = gym.make("FlexSat-Slew-v0", sensors={"noise": False})
    r_lqr, _ = run_episode(env, make_baseline("lqr", env), 3)
    r_lqg, info = run_episode(env, make_baseline("lqg", env), 3)
    assert abs(r_lqg - r_lqr) < 0.05 * abs(r_lqr)
    assert np.linalg.norm(info["attitude_error"]) < 1e-3


def test_shaped_slew_arrives_quietly():
    env = gym.make("FlexSat-Slew-v0")
    r_sh, info = run_episode(env, make_baseline("shaped", env), 0)
    r_pd, _ = run_episode(env, make_baseline("pd", env), 0)
    assert np.linalg.norm(info["attitude_error"]) < np.radians(0.1)
    assert info["elastic_energy"] < 1e-5
    assert r_sh > r_pd


@pytest.mark.parametrize("name", sorted(BASELINES))
def test_predict_shapes_single_and_vector(name):
    env = gym.make("FlexSat-Slew-v0")
    obs, _ = env.reset(seed=0)
    ctl = make_baseline(name, env)
    a, state = ctl.predict(obs)
    assert a.shape == (3,) and a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
    venv = gym.make_vec("FlexSat-Slew-v0", num_envs=3, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=1)
    ctl = make_baseline(name, venv)
    a, state = ctl.predict(obs, None, episode_start=np.ones(3, bool))
    assert a.shape == (3, 3) and np.all(np.abs(a) <= 1.0)
    obs, *_ = venv.step(a)
    a2, _ = ctl.predict(obs, state, episode_start=np.zeros(3, bool))
    assert a2.shape == (3, 3) and np.all(np.isfinite(a2))


def test_unknown_baseline_suggests():
    env = gym.make("FlexSat-Slew-v0")
    with pytest.raises(ValueError, match="did you mean 'lqr'"):
        make_baseline("lqe", env)


def test_lqg_start_up_gains_converge_to_the_steady_state_gain():
    env = gym.make("FlexSat-Vibration-v0")
    ctl = make_baseline("lqg", env)
    g = ctl.gains
    assert 1 < len(g) < 2000
    np.testing.assert_allclose(g[-2], g[-1], atol=1e-3 * np.abs(g[-1]).max())
    # the start-up gains differ from the steady ones (the initial covariance)
    assert np.abs(g[0] - g[-1]).max() > 0.1 * np.abs(g[-1]).max()


def test_lqg_tracks_lqr_on_vibration():
    env = gym.make("FlexSat-Vibration-v0")
    r_lqr = np.mean([run_episode(env, make_baseline("lqr", env), s, 300)[0] for s in (5, 6)])
    r_lqg = np.mean([run_episode(env, make_baseline("lqg", env), s, 300)[0] for s in (5, 6)])
    assert abs(r_lqg - r_lqr) < 0.25 * abs(r_lqr)


def test_lqg_start_prior_is_the_tasks_and_closes_the_start_up_gap_to_lqr():
    """The Kalman filter starts from the task's own initial-state covariance (a broad diagonal
    guess cost ~0.8 per episode on VibrationActuator, all of it in the first steps, where the
    first commands often had the wrong sign), with domain randomisation too."""
    env = gym.make("FlexSat-VibrationActuator-v0")
    task, broad = make_baseline("lqg", env), make_baseline("lqg", env, prior="broad")
    assert task.prior == "task" and broad.prior == "broad"
    lqr = make_baseline("lqr", env)
    seeds = (0, 1, 2, 3)
    r = {n: np.mean([run_episode(env, c, s, 60)[0] for s in seeds])
         for n, c in (("task", task), ("broad", broad), ("lqr", lqr))}
    # measured (60 steps, seeds 0..3): the task prior is within a few hundredths of the
    # true-state LQR, the broad one several tenths below it
    assert r["task"] - r["broad"] > 0.3, r
    assert abs(r["task"] - r["lqr"]) < 0.1, r
    rand = gym.make("FlexSat-VibrationActuatorRandomized-v0")
    assert make_baseline("lqg", rand).prior == "task"
    with pytest.raises(ValueError, match="prior: expected 'task' or 'broad', found 'tight'"):
        make_baseline("lqg", env, prior="tight")
