"""Integrators: fixed step vs reference (docs/physics.md § 5, § 6), attitude kinds, batching, divergence."""

import numpy as np
import pytest
from conftest import general_spacecraft

from flexsat_gym.dynamics import HybridModel, SimulationDivergedError, default_spacecraft
from flexsat_gym.dynamics.speed import integrator_error


@pytest.fixture(scope="module")
def default_model():
    return HybridModel(default_spacecraft())


@pytest.mark.parametrize("method,att_tol,tip_tol", [("rk4", 1e-6, 1e-4), ("etd2", 2e-5, 5e-3)])
def test_fixed_step_vs_reference_at_env_step(default_model, method, att_tol, tip_tol):
    """A 10 s three-axis bang-bang slew at the env's 0.05 s step: targets are 1e-4 rad and 1 % of
    the tip RMS; the measured errors are far inside them (bench prints the 20 s figures)."""
    r = integrator_error(default_model, duration=10.0, dt=0.05, method=method)
    assert r["attitude_error_rad"] < att_tol
    assert r["tip_error_rel_rms"] < tip_tol
    assert r["tip_rms_m"] > 1e-4        # the slew does excite the arrays


def test_classic_rk4_agrees_when_resolved(default_model):
    r = integrator_error(default_model, duration=4.0, dt=0.05, method="classic-rk4", substeps=4)
    assert r["attitude_error_rad"] < 1e-6 and r["tip_error_rel_rms"] < 1e-2


def test_quaternion_and_angles_give_the_same_trajectory(rng):
    craft = general_spacecraft()
    mq = HybridModel(craft, attitude="quaternion")
    ma = HybridModel(craft, attitude="angles")
    theta0 = np.array([0.2, -0.4, 0.7])
    from flexsat_gym.dynamics.rotations import angles_to_matrix, matrix_to_quat

    q0 = matrix_to_quat(angles_to_matrix(theta0))
    N = mq.n_elastic
    eta, ed = rng.normal(size=N) * 0.02, rng.normal(size=N) * 0.05
    kw = dict(omega=(0.05, 0.1, -0.08), V=(0.01, 0.0, 0.02), eta=eta, eta_dot=ed)
    xq, xa = mq.state(attitude=q0, **kw), ma.state(attitude=theta0, **kw)
    t = np.linspace(0.0, 8.0, 9)
    tq = lambda tk, x: np.array([0.3, -0.2, 0.5]) * np.cos(0.5 * tk)   # noqa: E731
    sq = mq.simulate(xq, t, torque=tq, method="reference", dt=0.25)
    sa = ma.simulate(xa, t, torque=tq, method="reference", dt=0.25)
    assert np.all(np.abs(sa[:, ma.sl_att][:, 0]) < 1.2)     # away from theta1 = ±90°
    np.testing.assert_allclose(mq.body_to_inertial(sq), ma.body_to_inertial(sa), atol=1e-8)
    np.testing.assert_allclose(sq[:, mq.sl_dyn], sa[:, ma.sl_dyn], atol=1e-8)
    np.testing.assert_allclose(sq[:, mq.sl_R], sa[:, ma.sl_R], atol=1e-8)


def test_batch_equals_one_by_one(rng):
    model = HybridModel(general_spacecraft(damping=0.01))
    B = 7
    X = np.stack([model.state(omega=rng.normal(size=3) * 0.2, V=rng.normal(size=3) * 0.1,
                              attitude=rng.normal(size=4), eta=rng.normal(size=model.n_elastic) * 0.05,
                              eta_dot=rng.normal(size=model.n_elastic) * 0.05) for _ in range(B)])
    T = rng.normal(size=(B, 3))
    for fn in (lambda x, u: model.rhs(x, u), lambda x, u: model.step(x, u),
               lambda x, u: model.step(x, u, method="etd2")):
        batch = fn(X, T)
        single = np.stack([fn(X[i], T[i]) for i in range(B)])
        np.testing.assert_allclose(batch, single, rtol=1e-12, atol=1e-14)
    # shared torque broadcasts
    np.testing.assert_allclose(model.step(X, T[0]), model.step(X, np.tile(T[0], (B, 1))), rtol=1e-14)
    # a batch large enough for the parallel driver (blocks of kernels.BLOCK rows)
    from flexsat_gym.dynamics import kernels

    big = kernels.PARALLEL_MIN_BATCH + 5 * kernels.BLOCK + 7
    XB = np.repeat(X, big // B + 1, axis=0)[:big] * (1 + 1e-3 * rng.normal(size=(big, model.nx)))
    TB = rng.normal(size=(big, 3))
    for fn in (model.rhs, model.step):
        whole = fn(XB, TB)
        parts = np.concatenate([fn(XB[a:a + 50], TB[a:a + 50]) for a in range(0, big, 50)])
        np.testing.assert_allclose(whole, parts, rtol=1e-12, atol=1e-14)
    xs = model.simulate(X, np.arange(0, 1.0 + 1e-9, 0.05), torque=T)
    xs1 = model.simulate(X[3], np.arange(0, 1.0 + 1e-9, 0.05), torque=T[3])
    np.testing.assert_allclose(xs[:, 3], xs1, rtol=1e-12, atol=1e-14)


def test_reference_handles_torque_discontinuities(default_model):
    """Zero-order hold: the reference restarts at every control instant, so a torque that jumps
    every step is integrated as accurately as a smooth one (compare with a 10x finer ETDRK4)."""
    m = default_model
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, size=(41, 3))
    t = np.arange(0.0, 2.0 + 1e-9, 0.05)
    tq = lambda tk, x: u[int(round(tk / 0.05))]   # noqa: E731
    ref = m.simulate(m.state(), t, torque=tq, method="reference")
    fine = m.simulate(m.state(), t, torque=tq, method="rk4", substeps=10)
    np.testing.assert_allclose(ref[:, m.sl_dyn], fine[:, m.sl_dyn], atol=1e-9)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_non_finite_state_raises_naming_time_and_component():
    model = HybridModel(general_spacecraft())
    x = model.state()
    with pytest.raises(SimulationDivergedError,
                       match=r"t = 0\.15 s in batch member 0: V_x, .*omega_x and \d+ more diverged"):
        model.simulate(x, np.arange(0, 0.5, 0.05),
                       torque=lambda t, x: np.array([0.0, 0.0, 1e300 if t > 0.09 else 0.0]))
    x2 = model.state()
    x2[model.sl_eta.start + 7] = np.nan
    with pytest.raises(SimulationDivergedError,
                       match=r"eta\[7\] \(appendage 1 .mast., mode 2 along bending_axis\)"):
        model.simulate(x2, [0.0, 0.05])
    with pytest.raises(SimulationDivergedError, match=r"torque at t = 0\.1 s: expected finite"):
        model.simulate(model.state(), [0.0, 0.5], method="reference",
                       torque=lambda t, x: np.array([np.nan if t > 0.07 else 0.0, 0.0, 0.0]))
    # a state that blows up inside a reference interval is caught at once, not after the
    # step size has collapsed
    x3 = model.state()
    x3[model.sl_omega.start] = 1e200
    with pytest.raises(SimulationDivergedError, match="non-finite at t = 0 s"):
        model.simulate(x3, [0.0, 0.5], method="reference")


def test_simulate_rejects_bad_arguments():
    model = HybridModel(general_spacecraft())
    x = model.state()
    with pytest.raises(ValueError, match="method"):
        model.simulate(x, [0, 1], method="euler")
    with pytest.raises(ValueError, match="control grid"):
        model.simulate(x, [0, 0.07])
    with pytest.raises(ValueError, match="dt"):
        model.simulate(x, [0, 1], dt=-1.0)
    with pytest.raises(ValueError, match=r"expected shape \(45,\)|expected shape \(\d+,\)"):
        model.rhs(np.zeros(5))
    with pytest.raises(ValueError, match="torque"):
        model.rhs(x, np.zeros(4))
