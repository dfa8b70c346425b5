"""Conservation laws (Eq. 15a–b: momentum balance; docs/physics.md § 6) and power balance."""

import numpy as np
import pytest
from conftest import general_spacecraft
from hypothesis import given, settings
from hypothesis import strategies as st

from flexsat_gym.dynamics import HybridModel


def tumbling_state(model, rng):
    N = model.n_elastic
    return model.state(omega=(0.3, -0.2, 0.5), V=(0.1, 0.2, -0.1), R=(1.0, -2.0, 0.5),
                       attitude=(0.9, 0.1, -0.3, 0.2),
                       eta=rng.normal(size=N) * 0.05, eta_dot=rng.normal(size=N) * 0.1)


def rel_drift(v):
    return np.abs(v - v[0]).max() / np.linalg.norm(v[0])


@pytest.mark.parametrize("stiffening", [True, False])
def test_torque_free_tumbling_conserves_momentum(craft, rng, stiffening):
    """Two appendages at different roots and axes, tapered, tip mass, initial deflection, no
    damping: inertial linear and angular momentum (about the inertial origin) are conserved to
    the reference integrator's precision; energy too when stiffening is off."""
    model = HybridModel(craft, geometric_stiffening=stiffening)
    x0 = tumbling_state(model, rng)
    t = np.linspace(0.0, 6.0, 13)
    xs = model.simulate(x0, t, method="reference", dt=0.5)
    assert rel_drift(model.linear_momentum(xs)) < 1e-9
    assert rel_drift(model.angular_momentum(xs)) < 1e-9
    E = model.energy(xs)
    if not stiffening:
        assert np.abs(E - E[0]).max() / E[0] < 1e-9
    # the motion is non-trivial: the elastic energy changes by a large fraction
    se = model.strain_energy(xs)
    assert se.max() - se.min() > 0.1 * se.max()


def test_fixed_step_integrator_conserves_momentum_well(craft, rng):
    model = HybridModel(craft, geometric_stiffening=True)
    x0 = tumbling_state(model, rng)
    t = np.arange(0.0, 6.0 + 1e-9, 0.01)
    xs = model.simulate(x0, t, method="rk4", dt=0.01)
    # a violent tumble with large elastic velocities; measured drift ≈ 3e-6
    assert rel_drift(model.linear_momentum(xs)) < 1e-5
    assert rel_drift(model.angular_momentum(xs)) < 1e-5


def test_damping_dissipates_energy(rng):
    model = HybridModel(general_spacecraft(damping=0.05), geometric_stiffening=False)
    x0 = tumbling_state(model, rng)
    t = np.linspace(0.0, 5.0, 11)
    xs = model.simulate(x0, t, method="reference", dt=0.5)
    E = model.energy(xs)
    assert np.all(np.diff(E) < 0)
    assert rel_drift(model.angular_momentum(xs)) < 1e-9   # internal damping keeps momentum


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), tq=st.lists(st.floats(-5, 5), min_size=3, max_size=3),
       fo=st.lists(st.floats(-5, 5), min_size=3, max_size=3))
def test_power_balance(seed, tq, fo):
    """Without stiffening and damping, dE/dt = omega . M + V . F for any state and inputs."""
    rng = np.random.default_rng(seed)
    model = HybridModel(general_spacecraft(), geometric_stiffening=False)
    x = tumbling_state(model, rng)
    x[model.sl_omega] = rng.normal(size=3) * 0.5
    tq, fo = np.array(tq), np.array(fo)
    xd = model.rhs(x, tq, fo)
    h = 1e-6
    dE = (model.energy(x + h * xd) - model.energy(x - h * xd)) / (2 * h)
    power = x[model.sl_omega] @ tq + x[model.sl_V] @ fo
    scale = abs(model.kinetic_energy(x)) + np.abs(tq).sum() + np.abs(fo).sum()
    assert abs(dE - power) < 1e-6 * scale


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_momentum_rates_match_external_loads(seed):
    """d(inertial p)/dt = C sum F_i and dH_origin/dt = sum (R + C (r_i + u_i)) x C F_i for hub
    force/torque and point forces on the appendages (Eq. 21, deformed lever arm)."""
    rng = np.random.default_rng(seed)
    model = HybridModel(general_spacecraft(), force_stations=((0, 8.0), (1, 2.5)))
    x = tumbling_state(model, rng)
    tq, fo, pf = rng.normal(size=3), rng.normal(size=3), rng.normal(size=(2, 3))
    xd = model.rhs(x, tq, fo, point_forces=pf)
    h = 1e-6
    dp = (model.linear_momentum(x + h * xd) - model.linear_momentum(x - h * xd)) / (2 * h)
    dH = (model.angular_momentum(x + h * xd) - model.angular_momentum(x - h * xd)) / (2 * h)
    C = model.body_to_inertial(x)
    R = x[model.sl_R]
    Ftot = C @ (fo + pf.sum(0))
    u = np.einsum("iaj,j->ia", model._fs_phi, x[model.sl_eta])
    pts = model._fs_r + u
    Htot = np.cross(R, C @ fo) + C @ tq + sum(np.cross(R + C @ pts[i], C @ pf[i]) for i in range(2))
    np.testing.assert_allclose(dp, Ftot, atol=1e-6 * (1 + np.abs(Ftot).max()))
    np.testing.assert_allclose(dH, Htot, atol=1e-6 * (1 + np.abs(Htot).max()))
