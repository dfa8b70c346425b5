"""Reaction wheels (docs/physics.md § 2.4, Eqs. 13', 15b', W1–W5): parameters, the compiled
kernels against the readable equations, analytic gyrostat cases, limits, friction, and the
conservation of total angular momentum and the motor work balance."""

import numpy as np
import pytest
from conftest import general_spacecraft
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial.legendre import leggauss

from flexsat_gym.dynamics import Hub, HybridModel, ReactionWheel, Spacecraft, default_spacecraft, kernels
from flexsat_gym.dynamics import equations as eq
from flexsat_gym.dynamics.presets import pyramid_wheels


def skewed_wheels(friction: bool = True):
    """Three wheels at skewed axes with different sizes, frictions and limits."""
    f = 1.0 if friction else 0.0
    return (ReactionWheel(axis=(1.0, 0.2, -0.1), inertia=0.04, max_torque=0.3, max_speed=500.0,
                          viscous_friction=2e-5 * f, coulomb_friction=3e-3 * f, name="a"),
            ReactionWheel(axis=(0.1, 1.0, 0.3), inertia=0.02, max_torque=0.2, max_speed=700.0,
                          viscous_friction=1e-5 * f, coulomb_friction=1e-3 * f, coulomb_speed=0.5,
                          name="b"),
            ReactionWheel(axis=(-0.2, 0.1, 1.0), inertia=0.06, max_torque=0.4, max_speed=400.0,
                          viscous_friction=3e-5 * f, name="c"))


def wheeled(friction=True, damping=0.0, **kw):
    sc = general_spacecraft(damping=damping)
    return HybridModel(Spacecraft(sc.hub, sc.appendages, wheels=skewed_wheels(friction)), **kw)


def random_states(model, rng, B):
    N = model.n_elastic
    X = np.stack([model.state(omega=rng.normal(size=3) * 0.3, V=rng.normal(size=3) * 0.1,
                              attitude=rng.normal(size=4), eta=rng.normal(size=N) * 0.03,
                              eta_dot=rng.normal(size=N) * 0.05,
                              wheel_speed=rng.uniform(-300, 300, model.n_wheels)) for _ in range(B)])
    return X


def rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


# ------------------------------------------------------------------ parameters and layout
def test_wheel_parameters_are_validated_with_the_field_named():
    with pytest.raises(ValueError, match=r"ReactionWheel.axis: expected a non-zero direction"):
        ReactionWheel(axis=(0, 0, 0), inertia=0.05, max_torque=0.1, max_speed=100.0)
    with pytest.raises(ValueError, match=r"ReactionWheel.inertia: expected a positive.*kg m²"):
        ReactionWheel(axis=(0, 0, 1), inertia=0.0, max_torque=0.1, max_speed=100.0)
    with pytest.raises(ValueError, match=r"ReactionWheel.max_speed"):
        ReactionWheel(axis=(0, 0, 1), inertia=0.1, max_torque=0.1, max_speed=-1.0)
    with pytest.raises(ValueError, match=r"ReactionWheel.coulomb_friction: expected a non-negative"):
        ReactionWheel(axis=(0, 0, 1), inertia=0.1, max_torque=0.1, max_speed=1.0, coulomb_friction=-1)
    w = ReactionWheel(axis=(0, 0, 2), inertia=0.1, max_torque=0.1, max_speed=10.0, name="x")
    np.testing.assert_allclose(w.axis, [0, 0, 1], atol=0)
    assert w.max_momentum == pytest.approx(1.0, rel=1e-15)
    hub = Hub(mass=10.0, inertia=[1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match=r"Spacecraft.wheels\[1\].name: expected a unique wheel name"):
        Spacecraft(hub, wheels=(w, w))
    with pytest.raises(ValueError, match=r"Spacecraft.wheels\[0\]: expected a ReactionWheel"):
        Spacecraft(hub, wheels=("wheel",))


def test_pyramid_geometry():
    """Four unit axes at 54.74° from body z, azimuths 45° apart by 90°: the sum of a a^T is
    4/3 I (equal capability about every body axis)."""
    wh = pyramid_wheels()
    A = np.array([w.axis for w in wh])
    np.testing.assert_allclose(A.T @ A, 4.0 / 3.0 * np.eye(3), atol=1e-15)
    np.testing.assert_allclose(np.degrees(np.arccos(A[:, 2])), 54.7356103, atol=1e-6)
    assert [w.name for w in wh] == ["rw1", "rw2", "rw3", "rw4"]


def test_state_layout_is_unchanged_without_wheels_and_appended_with():
    plain = HybridModel(default_spacecraft())
    wh = HybridModel(default_spacecraft(wheels=True))
    assert plain.nx == 13 + 32 and plain.n_wheels == 0 and plain.sl_wheels == slice(45, 45)
    assert wh.nx == plain.nx + 4 and wh.sl_wheels == slice(45, 49) and wh.sl_dyn == plain.sl_dyn
    x = wh.state(omega=(0.1, 0.2, 0.3), wheel_speed=[10.0, 20.0, 30.0, 40.0])
    np.testing.assert_allclose(wh.wheel_speeds(x), [10.0, 20.0, 30.0, 40.0], rtol=1e-13)
    assert wh.unpack(x).wheel_momentum.shape == (4,) and plain.unpack(plain.state()).wheel_momentum is None
    with pytest.raises(ValueError, match="wheel_torque: the spacecraft has no reaction wheels"):
        plain.rhs(plain.state(), wheel_torque=[0.0])
    with pytest.raises(ValueError, match=r"wheel_torque: expected shape \(4,\) or \(1, 4\)"):
        wh.rhs(wh.state(), wheel_torque=[0.0, 1.0])


# ------------------------------------------------------------------ compiled = readable
@pytest.mark.parametrize("stiff", [True, False])
def test_compiled_rhs_with_wheels_equals_readable_equations(stiff, rng):
    """Random states, torques and wheel commands, some past the torque limit and some wheels at
    their speed limit: the compiled derivative equals Eqs. (15b', W1–W4) of equations.py."""
    model = wheeled(geometric_stiffening=stiff)
    X = random_states(model, rng, 8)
    wa = model.wheel_arrays
    X[3, model.sl_wheels] = wa.inertia * (wa.axes @ X[3, model.sl_omega] + wa.max_speed + 1.0)   # past the limit
    T = rng.normal(size=(8, 3))
    W = rng.normal(size=(8, 3)) * 0.4
    W[3] = [1.0, 1.0, 1.0]
    ref = eq.state_rate(model, X, T, wheel_torque=W)
    assert rel(model.rhs(X, T, wheel_torque=W), ref) < 1e-12
    assert rel(model.rhs(X[3], T[3], wheel_torque=W[3]), ref[3]) < 1e-12


@pytest.mark.parametrize("method", ["rk4", "etd2"])
def test_compiled_step_with_wheels_equals_readable_step(method, rng):
    model = wheeled(damping=0.01)
    integ = model.integrator(0.05, method)
    X = random_states(model, rng, 5)
    T, W = rng.normal(size=(5, 3)), rng.normal(size=(5, 3)) * 0.2
    ref = eq.exponential_step(lambda y: eq.state_rate(model, y, T, wheel_torque=W), integ.matrices, X, method)
    ref[:, model.sl_att] /= np.linalg.norm(ref[:, model.sl_att], axis=1, keepdims=True)
    assert rel(model.step(X, T, method=method, wheel_torque=W), ref) < 1e-12


def test_parallel_batch_with_wheels_equals_one_by_one(rng):
    model = wheeled()
    B = kernels.PARALLEL_MIN_BATCH + kernels.BLOCK + 3
    X = random_states(model, rng, B)
    T, W = rng.normal(size=(B, 3)), rng.normal(size=(B, 3)) * 0.3
    whole = model.step(X, T, wheel_torque=W)
    single = np.stack([model.step(X[i], T[i], wheel_torque=W[i]) for i in range(B)])
    np.testing.assert_array_equal(whole, single)


# ------------------------------------------------------------------ analytic gyrostat cases
def rigid_gyrostat(wheels):
    J = np.array([[40.0, 1.0, -2.0], [1.0, 50.0, 0.5], [-2.0, 0.5, 60.0]])
    return HybridModel(Spacecraft(Hub(mass=50.0, inertia=J), wheels=wheels)), J


def test_motor_torque_on_a_hub_at_rest_is_the_reaction():
    """Hub at rest, wheel at rest, no friction: omega_dot = -J^-1 a tau and h_dot = tau."""
    w = ReactionWheel(axis=(0.3, -0.4, 0.8), inertia=0.05, max_torque=1.0, max_speed=100.0)
    model, J = rigid_gyrostat((w,))
    d = model.rhs(model.state(), wheel_torque=[0.7])
    np.testing.assert_allclose(d[model.sl_omega], -np.linalg.solve(J, w.axis * 0.7), rtol=1e-13)
    assert d[model.sl_wheels][0] == pytest.approx(0.7, rel=1e-15)


def test_stored_momentum_is_gyroscopic():
    """A spinning wheel (momentum h along a) on a hub turning at omega, no torque and no
    friction: J omega_dot = -omega x (J omega + a h) (the gyrostat equation), h constant."""
    w = ReactionWheel(axis=(0.0, 0.0, 1.0), inertia=0.05, max_torque=1.0, max_speed=1000.0)
    model, J = rigid_gyrostat((w,))
    om = np.array([0.05, -0.02, 0.01])
    x = model.state(omega=om, wheel_speed=[600.0])
    h = 0.05 * (om[2] + 600.0)
    d = model.rhs(x)
    np.testing.assert_allclose(d[model.sl_omega], np.linalg.solve(J, -np.cross(om, J @ om + w.axis * h)),
                               rtol=1e-12)
    assert abs(d[model.sl_wheels][0]) < 1e-15


def test_torque_clip_speed_limit_and_friction():
    w = ReactionWheel(axis=(1.0, 0.0, 0.0), inertia=0.05, max_torque=0.2, max_speed=100.0,
                      viscous_friction=1e-4, coulomb_friction=2e-3, coulomb_speed=0.5)
    model, _ = rigid_gyrostat((w,))

    def h_dot(speed, cmd):
        return model.rhs(model.state(wheel_speed=[speed]), wheel_torque=[cmd])[model.sl_wheels][0]

    # at rest: no friction (the smoothed Coulomb term is odd), the command past the limit clipped
    assert h_dot(0.0, 5.0) == pytest.approx(0.2, rel=1e-15)
    assert h_dot(0.0, -5.0) == pytest.approx(-0.2, rel=1e-15)
    # friction: viscous + Coulomb smoothed with tanh(Omega / Omega_s)
    assert h_dot(50.0, 0.1) == pytest.approx(0.1 - 1e-4 * 50.0 - 2e-3 * np.tanh(100.0), rel=1e-14)
    assert h_dot(0.25, 0.0) == pytest.approx(-1e-4 * 0.25 - 2e-3 * np.tanh(0.5), rel=1e-14)
    # at the speed limit the motor cannot push further, only back (friction still acts)
    assert h_dot(100.0, 0.1) == pytest.approx(-1e-4 * 100.0 - 2e-3 * np.tanh(200.0), rel=1e-14)
    assert h_dot(100.0, -0.1) == pytest.approx(-0.1 - 1e-4 * 100.0 - 2e-3, rel=1e-12)
    assert h_dot(-100.0, -0.1) == pytest.approx(1e-4 * 100.0 + 2e-3, rel=1e-12)
    clipped, mask = model.clip_wheel_torque([[0.1], [-0.5]])
    np.testing.assert_array_equal(clipped, [[0.1], [-0.2]])
    np.testing.assert_array_equal(mask, [[False], [True]])


# ------------------------------------------------------------------ conservation
@pytest.mark.slow
def test_total_angular_momentum_is_conserved_with_the_wheels_driven(rng):
    """Torque-free tumble, beams vibrating, wheels (with friction) commanded at random within
    their limits every 0.5 s for 20 s: the total angular momentum (hub + beams + wheels, about
    the inertial origin) drifts by at most 1e-10 relative with the reference integrator."""
    model = wheeled()
    x0 = random_states(model, rng, 1)[0]
    cmds = rng.uniform(-1, 1, size=(41, 3)) * model.wheel_arrays.max_torque
    t = np.linspace(0.0, 20.0, 41)
    xs = model.simulate(x0, t, method="reference", dt=0.5, rtol=1e-12, atol=1e-13,
                        wheel_torque=lambda tk, x: cmds[int(round(tk / 0.5))])
    H = model.angular_momentum(xs)
    assert np.abs(H - H[0]).max() / np.linalg.norm(H[0]) < 1e-10
    # the wheels did exchange momentum with the hub: their speeds changed by tens of rad/s
    assert np.abs(np.diff(model.wheel_speeds(xs[[0, -1]]), axis=0)).max() > 10.0


def test_env_step_drift_with_wheels_driven_is_that_of_idle_wheels(rng):
    """ETDRK4 at the env step 0.05 s for 20 s: driving the wheels adds no angular-momentum
    drift beyond the same craft's with the wheels idle (at most 2x plus 1e-9).  The beams start
    at rest (an initial deflection of every mode, the top one at 131 rad/s, makes the idle drift
    alone ~1e-3 and the comparison empty)."""
    model = HybridModel(default_spacecraft(wheels=True))
    x0 = model.state(omega=(0.02, -0.03, 0.05), wheel_speed=[100.0, -50.0, 20.0, 0.0])
    t = np.arange(0.0, 20.0 + 1e-9, 0.05)
    cmds = rng.uniform(-1, 1, size=(len(t), 4)) * 0.25

    def drift(wt):
        xs = model.simulate(x0, t, method="rk4", wheel_torque=wt)
        H = model.angular_momentum(xs)
        return np.abs(H - H[0]).max() / np.linalg.norm(H[0])

    idle = drift(None)
    driven = drift(lambda tk, x: cmds[int(round(tk / 0.05))])
    assert idle < 1e-6                  # measured 2.4e-8 (the same craft without wheels: 1.3e-8)
    assert driven <= 2.0 * idle + 1e-9


def test_motor_work_balances_the_energy(rng):
    """No friction, damping nor stiffening: the change in kinetic + strain energy equals the
    motor work  sum_i int tau_i Omega_i dt  (Eq. W6) to 1e-8 relative (reference integrator,
    the work by 10-point Gauss quadrature of its dense output over each held-torque step of
    0.05 s: Omega carries the beams' vibration, up to ~100 rad/s)."""
    model = wheeled(friction=False, geometric_stiffening=False)
    x0 = random_states(model, rng, 1)[0]
    dt, n = 0.05, 100
    cmds = rng.uniform(-1, 1, size=(n, 3)) * model.wheel_arrays.max_torque
    g, gw = leggauss(10)
    nodes = (np.arange(n)[:, None] + 0.5 * (g[None] + 1.0)) * dt
    t = np.sort(np.concatenate([np.arange(n + 1) * dt, nodes.ravel()]))
    xs = model.simulate(x0, t, method="reference", dt=dt, rtol=1e-12, atol=1e-13,
                        wheel_torque=lambda tk, x: cmds[int(round(tk / dt))])
    Om = model.wheel_speeds(xs)
    work = 0.0
    for k in range(n):
        idx = np.searchsorted(t, nodes[k])
        work += 0.5 * dt * np.sum(gw[:, None] * cmds[k][None] * Om[idx])
    E = model.energy(xs)
    dE = E[-1] - E[0]
    assert abs(work) > 10.0                     # the motors did real work
    assert abs(dE - work) < 1e-8 * abs(work)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_power_balance_with_wheels(seed):
    """No damping nor stiffening: dE/dt = omega . M + V . F + sum_i (tau_i - f_i) Omega_i (Eq. W6),
    and d(total angular momentum)/dt = C M (+ R x C F) for any state: the wheels are internal."""
    rng = np.random.default_rng(seed)
    model = wheeled(geometric_stiffening=False)
    x = random_states(model, rng, 1)[0]
    tq, fo, cmd = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3) * 0.3
    xd = model.rhs(x, tq, fo, wheel_torque=cmd)
    h = 1e-6
    dE = (model.energy(x + h * xd) - model.energy(x - h * xd)) / (2 * h)
    Om = model.wheel_speeds(x)
    power = x[model.sl_omega] @ tq + x[model.sl_V] @ fo + xd[model.sl_wheels] @ Om
    scale = abs(model.kinetic_energy(x)) + np.abs(tq).sum() + np.abs(fo).sum()
    assert abs(dE - power) < 1e-6 * scale
    dH = (model.angular_momentum(x + h * xd) - model.angular_momentum(x - h * xd)) / (2 * h)
    C = model.body_to_inertial(x)
    ext = C @ tq + np.cross(x[model.sl_R], C @ fo)
    np.testing.assert_allclose(dH, ext, atol=1e-6 * (1 + np.abs(model.angular_momentum(x)).max()))


# ------------------------------------------------------------------ linearisation, diagnostics
def test_linearisation_holds_the_wheel_momentum():
    """Rigid gyrostat at rest with stored momentum h along a: d(omega_dot)/d(omega) =
    J^-1 (a h)~ (from -omega x (a h)); idle wheels linearise like no wheels; the linear part
    of the exponential integrators has zero wheel rows and columns."""
    w = ReactionWheel(axis=(0.0, 0.6, 0.8), inertia=0.05, max_torque=1.0, max_speed=1000.0)
    model, J = rigid_gyrostat((w,))
    bare, _ = rigid_gyrostat(())
    x = model.state(wheel_speed=[400.0])
    A, Bm = model.linearize(x)
    ah = w.axis * 0.05 * 400.0
    skew = np.array([[0.0, -ah[2], ah[1]], [ah[2], 0.0, -ah[0]], [-ah[1], ah[0], 0.0]])
    np.testing.assert_allclose(A[9:12, 9:12], np.linalg.solve(J, skew), rtol=1e-12, atol=1e-15)
    A0, B0 = model.linearize(model.state())
    Ab, Bb = bare.linearize(bare.state())
    np.testing.assert_allclose(A0, Ab, atol=1e-15)
    np.testing.assert_allclose(Bm, Bb, atol=1e-15)
    L = model.linear_part()
    assert L.shape == (model.nx, model.nx) and not L[model.sl_wheels].any() and not L[:, model.sl_wheels].any()


def test_a_diverged_wheel_is_named():
    from flexsat_gym.dynamics.integrators import SimulationDivergedError, check_finite, describe_component

    model = wheeled()
    assert describe_component(model, model.sl_wheels.start + 1) == "h_wheel[1] (wheel 'b')"
    x = model.state()
    x[model.sl_wheels.start + 2] = np.nan
    with pytest.raises(SimulationDivergedError, match=r"h_wheel\[2\] \(wheel 'c'\)"):
        check_finite(model, x, 1.0)


def test_simulate_takes_wheel_torque_constant_batch_or_callable(rng):
    model = wheeled()
    X = random_states(model, rng, 3)
    W = rng.normal(size=(3, 3)) * 0.2
    t = [0.0, 0.05, 0.1]
    a = model.simulate(X, t, wheel_torque=W)
    np.testing.assert_array_equal(a, model.simulate(X, t, wheel_torque=lambda tk, x: W))
    np.testing.assert_array_equal(a[-1], model.step(model.step(X, wheel_torque=W), wheel_torque=W))
    np.testing.assert_array_equal(model.simulate(X[1], t, wheel_torque=W[1])[-1], a[-1, 1])
    assert np.abs(a[-1] - model.simulate(X, t)[-1]).max() > 1e-6      # the torques act
