"""Closed-form and published results (docs/physics.md § 6: cantilever, Southwell, Kane spin-up,
convergence)."""

import numpy as np
import pytest

from flexsat_gym.dynamics import (
    Appendage,
    Hub,
    HybridModel,
    SimulationDivergedError,
    Spacecraft,
    cantilever_frequency,
    cantilever_roots,
    cantilever_shapes,
    kane_beam,
)

EI, RHO, L = 14000.0, 1.2, 10.0
SCALE = np.sqrt(EI / (RHO * L**4))      # [rad/s], frequencies are quoted as omega / SCALE


def pinned_hub() -> Hub:
    """A hub so heavy that the rigid motion it carries is effectively prescribed."""
    return Hub(mass=1e12, inertia=np.eye(3) * 1e14, radius=0.0)


def test_cantilever_roots_match_tabulated_values():
    np.testing.assert_allclose(cantilever_roots(4), [1.875104, 4.694091, 7.854757, 10.995541],
                               atol=5e-7)
    # beyond the fourth: (2i - 1) pi / 2 to within e^-beta L
    i = np.arange(5, 13)
    np.testing.assert_allclose(cantilever_roots(12)[4:], (2 * i - 1) * np.pi / 2, atol=1e-6)


def test_mode_shapes_are_unit_tip_stable_and_orthogonal():
    s, w = np.polynomial.legendre.leggauss(200)
    s, w = 0.5 * L * (s + 1), 0.5 * L * w
    phi, _, dd = cantilever_shapes(14, L, s)
    tip = cantilever_shapes(14, L, np.array([L, 0.0]))
    np.testing.assert_allclose(tip[0][0], 1.0, atol=1e-12)        # unit tip value
    np.testing.assert_allclose(tip[0][1], 0.0, atol=1e-12)        # clamped: phi(0) = 0
    np.testing.assert_allclose(tip[1][1], 0.0, atol=1e-10)        # phi'(0) = 0
    np.testing.assert_allclose(tip[2][0], 0.0, atol=1e-8)         # free: phi''(L) = 0
    M = (phi * w[:, None]).T @ phi
    K = (dd * w[:, None]).T @ dd
    off = M - np.diag(np.diag(M))
    assert np.abs(off).max() < 1e-10 * np.abs(np.diag(M)).max()
    beta4 = (cantilever_roots(14) / L) ** 4
    np.testing.assert_allclose(np.diag(K) / np.diag(M), beta4, rtol=1e-9)


@pytest.mark.parametrize("n_modes", [1, 4, 6])
def test_clamped_cantilever_frequencies_closed_form(n_modes):
    beam = Appendage(length=L, mass_per_length=RHO, bending_stiffness=(EI, 2 * EI), n_modes=n_modes)
    model = HybridModel(Spacecraft(pinned_hub(), [beam]))
    f = model.natural_frequencies(elastic_only=True)
    exact = np.sort([cantilever_frequency(i, L, RHO, EI * k) for i in range(1, n_modes + 1) for k in (1, 2)])
    np.testing.assert_allclose(f, exact, rtol=1e-6)
    # the full free-free system with the pinned hub gives the same numbers
    np.testing.assert_allclose(model.natural_frequencies()[-len(exact):], exact, rtol=1e-6)


# Southwell rotating cantilever (hub radius 0), first out-of-plane frequency / SCALE vs
# lambda = Omega / SCALE: published values (Southwell)
SOUTHWELL = [(0.0, 3.5160), (1.0, 3.6816), (2.0, 4.1373), (3.0, 4.7973), (4.0, 5.5850)]


@pytest.mark.parametrize("lam,published", SOUTHWELL)
def test_southwell_rotating_cantilever(lam, published):
    # beam along x bending in y (in-plane) and z (out-of-plane), spin about z
    model = HybridModel(Spacecraft(pinned_hub(), [kane_beam(n_modes=6)]), geometric_stiffening=True)
    omega = lam * SCALE
    x = model.state(omega=(0.0, 0.0, omega))
    A, _ = model.linearize(x)
    N = model.n_elastic
    Aee = A[12:, 12:]
    # out-of-plane block (z coordinates: the second half of the appendage's coordinates)
    zi = np.r_[np.arange(6, 12), N + np.arange(6, 12)]
    yi = np.r_[np.arange(0, 6), N + np.arange(0, 6)]
    f_out = np.sort(np.abs(np.linalg.eigvals(Aee[np.ix_(zi, zi)]).imag))[::2][0] / SCALE
    ev_in = np.linalg.eigvals(Aee[np.ix_(yi, yi)])
    f_in = np.sort(np.abs(ev_in.imag))[::2][0] / SCALE
    assert abs(f_out - published) < 1.5e-4                        # 4 published decimals
    np.testing.assert_allclose(f_in**2, f_out**2 - lam**2, rtol=1e-6, atol=1e-9)
    # the elastic frequencies of the whole linearised system agree with the blocks
    f_all = model.natural_frequencies(x, elastic_only=True) / SCALE
    assert np.min(np.abs(f_all - f_out)) < 1e-6
    # without stiffening the out-of-plane frequency stays at the non-rotating value
    m0 = HybridModel(Spacecraft(pinned_hub(), [kane_beam(n_modes=6)]), geometric_stiffening=False)
    A0, _ = m0.linearize(x)
    f0 = np.sort(np.abs(np.linalg.eigvals(A0[12:, 12:][np.ix_(zi, zi)]).imag))[::2][0] / SCALE
    assert abs(f0 - 3.5160) < 1.5e-4


def _spin_up(geometric_stiffening: bool, n_modes: int = 3):
    """Kane–Ryan–Banerjee (1987): smooth spin-up to 6 rad/s in 15 s, prescribed through a hub
    whose inertia dwarfs the beam's (1e8 kg m²) and a feed-forward torque J Omega_ref_dot."""
    T, Ws, dt = 15.0, 6.0, 0.01
    hub = Hub(mass=1e6, inertia=np.eye(3) * 1e8, radius=0.0)
    model = HybridModel(Spacecraft(hub, [kane_beam(n_modes=n_modes)]),
                        geometric_stiffening=geometric_stiffening, dt=dt)
    Jzz = model.inv.J0[2, 2]

    def torque(t, x):
        tm = t + 0.5 * dt   # mid-step value of the smooth profile, held over the step
        wdot = (Ws / T) * (1.0 - np.cos(2 * np.pi * tm / T)) if tm < T else 0.0
        return np.array([0.0, 0.0, Jzz * wdot])

    t = np.arange(0.0, 20.0 + 0.5 * dt, dt)
    xs = model.simulate(model.state(), t, torque=torque, method="rk4")
    return model, t, xs


def test_kane_spin_up_bounded_with_stiffening():
    model, t, xs = _spin_up(True)
    tip = model.tip_deflection(xs, 0)
    np.testing.assert_allclose(xs[-1, model.sl_omega][2], 6.0, rtol=1e-5)   # prescribed spin reached
    peak = np.abs(tip[:, 0]).max()
    assert 0.3 < peak < 1.0, peak        # quasi-static estimate 11 q0 L^4 / (120 EI) ≈ 0.6 m
    assert np.abs(tip[t > 15.0, 0]).max() < 0.02     # returns near zero at constant spin
    np.testing.assert_allclose(tip[:, 1], 0.0, atol=1e-9)   # no out-of-plane motion


def test_kane_spin_up_diverges_without_stiffening():
    try:
        model, t, xs = _spin_up(False)
    except SimulationDivergedError:
        return
    assert np.abs(model.tip_deflection(xs, 0)[:, 0]).max() > 10 * L


def test_static_tip_load_deflection_and_root_strain():
    """A point force at the tip: Rayleigh–Ritz static solution vs F L^3 / (3 EI) and the root
    strain c F L / EI (Eq. 21 point forces, strain recovery)."""
    F = 50.0
    beam = Appendage(length=L, mass_per_length=RHO, bending_stiffness=(EI, EI), n_modes=8,
                     neutral_axis_distance=(0.02, 0.02))
    model = HybridModel(Spacecraft(pinned_hub(), [beam]), force_stations=((0, L),),
                        geometric_stiffening=False)
    N = model.n_elastic
    # static equilibrium of the elastic equations: K eta = Phi(L)^T F
    Q = model._fs_phi[0].T @ np.array([0.0, F, 0.0])
    eta = np.linalg.solve(model.inv.K, Q)
    x = model.state(eta=eta)
    np.testing.assert_allclose(model.tip_deflection(x, 0)[0], F * L**3 / (3 * EI), rtol=1e-4)
    np.testing.assert_allclose(model.strain(x, 0, [0.0])[0, 0], -0.02 * F * L / EI, rtol=0.02)
    # and the dynamics are at rest there: zero elastic acceleration
    xd = model.rhs(x, point_forces=np.array([[0.0, F, 0.0]]))
    assert np.abs(xd[model.sl_eta_dot]).max() < 1e-9 * np.abs(model.inv.K @ eta).max()
    assert N == 16


def test_convergence_with_number_of_modes():
    """Tapered beam (exact modes no longer diagonalise it): the first frequency decreases
    monotonically with the mode count (Rayleigh–Ritz upper bound) and converges; a manoeuvre's
    tip deflection converges too."""
    def craft(n):
        beam = Appendage(length=L, mass_per_length=lambda s: 2.0 - 0.15 * s,
                         bending_stiffness=(lambda s: 20000.0 - 1500.0 * s,) * 2, n_modes=n)
        return Spacecraft(Hub(mass=200.0, inertia=np.eye(3) * 100.0, radius=0.5), [beam])

    f1 = [HybridModel(craft(n)).natural_frequencies(elastic_only=True)[0] for n in range(1, 7)]
    assert np.all(np.diff(f1) <= 1e-9 * f1[0])
    assert abs(f1[-1] - f1[-2]) < 1e-5 * f1[-1]
    assert abs(f1[0] - f1[-1]) > 1e-4 * f1[-1]          # the test can tell one mode from six
    tips = []
    t = np.arange(0.0, 10.0 + 1e-9, 0.05)
    for n in (2, 4, 6):
        m = HybridModel(craft(n))
        xs = m.simulate(m.state(), t, torque=lambda tk, x: np.array([0.0, 0.0, 20.0 if tk < 5 else -20.0]))
        tips.append(m.tip_deflection(xs, 0)[:, 0])
    scale = np.abs(tips[-1]).max()
    assert np.abs(tips[1] - tips[2]).max() < 0.01 * scale
    assert np.abs(tips[0] - tips[2]).max() < 0.1 * scale
