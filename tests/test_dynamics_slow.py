"""The longer physics checks (marker ``slow``, about 10 s): part of the default run and CI;
``-m 'not slow'`` deselects them."""

import numpy as np
import pytest

from flexsat_gym.dynamics import Hub, HybridModel, Spacecraft, default_spacecraft, kane_beam
from flexsat_gym.dynamics.speed import integrator_error

pytestmark = pytest.mark.slow


def test_twenty_second_slew_meets_the_issue_targets():
    """The benchmark's figure: 20 s three-axis bang-bang slew at dt = 0.05 s."""
    model = HybridModel(default_spacecraft())
    r = integrator_error(model, duration=20.0, dt=0.05, method="rk4")
    assert r["attitude_error_rad"] < 1e-4 and r["tip_error_rel_rms"] < 0.01
    r2 = integrator_error(model, duration=20.0, dt=0.05, method="etd2", reference=r["reference"])
    assert r2["attitude_error_rad"] < 1e-4 and r2["tip_error_rel_rms"] < 0.01


def test_kane_spin_up_fixed_step_matches_reference():
    """The spin-up with stiffening through the env's integrator at 0.01 s vs DOP853."""
    T, Ws, dt = 15.0, 6.0, 0.01
    hub = Hub(mass=1e6, inertia=np.eye(3) * 1e8, radius=0.0)
    model = HybridModel(Spacecraft(hub, [kane_beam(n_modes=3)]), geometric_stiffening=True, dt=dt)
    Jzz = model.inv.J0[2, 2]

    def torque(t, x):
        tm = t + 0.5 * dt
        return np.array([0.0, 0.0, Jzz * (Ws / T) * (1 - np.cos(2 * np.pi * tm / T)) if tm < T else 0.0])

    t = np.arange(0.0, 20.0 + 0.5 * dt, dt)
    xs = model.simulate(model.state(), t, torque=torque, method="rk4")
    ref = model.simulate(model.state(), t[::50], torque=torque, method="reference")
    tip, tip_ref = model.tip_deflection(xs[::50], 0)[:, 0], model.tip_deflection(ref, 0)[:, 0]
    assert np.abs(tip - tip_ref).max() < 1e-3 * np.abs(tip_ref).max()


def test_southwell_converged_with_more_modes():
    """Eight modes move the Southwell values by less than the published rounding."""
    hub = Hub(mass=1e12, inertia=np.eye(3) * 1e14, radius=0.0)
    scale = np.sqrt(14000.0 / (1.2 * 1e4))
    for lam, pub in [(1.0, 3.6816), (4.0, 5.5850)]:
        m = HybridModel(Spacecraft(hub, [kane_beam(n_modes=8)]))
        f = m.natural_frequencies(m.state(omega=(0, 0, lam * scale)), elastic_only=True) / scale
        assert np.min(np.abs(f - pub)) < 1.5e-4
