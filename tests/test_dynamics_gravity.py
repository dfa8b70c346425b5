"""Gravity-gradient torque in a circular orbit (docs/physics.md § 2.5, Eq. G1): the textbook
pitch torque of a rigid body, zero at principal-axis alignment, the deformed inertia, and the
pitch libration frequency n sqrt(3 (Ix - Iz) / Iy)."""

import numpy as np
import pytest
from conftest import general_spacecraft

from flexsat_gym.dynamics import CircularOrbit, Hub, HybridModel, Spacecraft
from flexsat_gym.dynamics import equations as eq
from flexsat_gym.dynamics import rotations as rot

IX, IY, IZ = 100.0, 80.0, 40.0


def rigid(n=0.02, phase=0.3):
    return HybridModel(Spacecraft(Hub(mass=10.0, inertia=[IX, IY, IZ])), orbit=CircularOrbit(n, phase))


def pitched_quaternion(orbit, t, theta):
    """Body = LVLH rotated by theta about its y axis (body x = cos x_L - sin z_L)."""
    c, s = np.cos(theta), np.sin(theta)
    Ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return rot.matrix_to_quat(orbit.lvlh_matrix(t) @ Ry)


def test_orbit_parameters_and_lvlh_frame():
    with pytest.raises(ValueError, match=r"CircularOrbit.rate: expected a positive finite number \[rad/s\]"):
        CircularOrbit(0.0)
    with pytest.raises(ValueError, match=r"CircularOrbit.phase: expected a finite angle"):
        CircularOrbit(1e-3, float("nan"))
    o = CircularOrbit(1e-3, 0.5)
    M = o.lvlh_matrix(100.0)
    np.testing.assert_allclose(M.T @ M, np.eye(3), atol=1e-15)
    assert np.linalg.det(M) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(M[:, 2], -o.zenith(100.0), atol=1e-15)            # z nadir
    # x along the velocity d r^/dt
    u = 0.5 + 1e-3 * 100.0
    np.testing.assert_allclose(M[:, 0], [-np.sin(u), np.cos(u), 0.0], atol=1e-15)


@pytest.mark.parametrize("theta", [0.1, 0.4, -0.7])
def test_rigid_pitch_torque_is_the_textbook_one(theta):
    """Pitch by theta from LVLH: torque (0, 3/2 n^2 (Iz - Ix) sin 2 theta, 0)."""
    model = rigid()
    t = 123.0
    x = model.state(attitude=pitched_quaternion(model.orbit, t, theta))
    g = model.gravity_gradient_torque(x, t)
    n2 = model.orbit.rate ** 2
    np.testing.assert_allclose(g, [0.0, 1.5 * n2 * (IZ - IX) * np.sin(2 * theta), 0.0],
                               atol=1e-13 * n2 * IX)


def test_zero_at_principal_axis_alignment():
    """r^ along any principal axis: no torque (LVLH, and yawed or rolled by 90°)."""
    model = rigid()
    n2 = model.orbit.rate ** 2
    for extra in ([0, 0, 0], [0, 0, np.pi / 2], [np.pi / 2, 0, 0], [0, np.pi / 2, 0]):
        q = rot.quat_multiply(rot.matrix_to_quat(model.orbit.lvlh_matrix(40.0)),
                              rot.quat_from_rotvec(np.array(extra, dtype=float)))
        g = model.gravity_gradient_torque(model.state(attitude=q), 40.0)
        assert np.abs(g).max() < 1e-13 * n2 * IX
    # and a generic attitude does get a torque
    g = model.gravity_gradient_torque(model.state(attitude=(0.9, 0.2, -0.3, 0.1)), 40.0)
    assert np.abs(g).max() > 1e-2 * n2 * IX


def test_deformed_inertia_is_used(rng):
    """With the beams deflected, the torque is 3 n^2 r^ x (J(eta) r^) with the deformed inertia
    of Eq. (14b), not the undeformed J0 (the two differ by a measurable amount here)."""
    model = HybridModel(general_spacecraft(), orbit=CircularOrbit(1e-3))
    eta = rng.normal(size=model.n_elastic) * 0.3
    x = model.state(attitude=(0.9, 0.2, -0.3, 0.1), eta=eta)
    r_b = model.body_to_inertial(x).T @ model.orbit.zenith(7.0)
    _, J, _ = eq.mass_properties(model.inv, eta)
    g = model.gravity_gradient_torque(x, 7.0)
    expect = 3e-6 * np.cross(r_b, J @ r_b)
    rigid_only = 3e-6 * np.cross(r_b, model.inv.J0 @ r_b)
    np.testing.assert_allclose(g, expect, rtol=1e-12, atol=1e-18)
    assert np.abs(expect - rigid_only).max() > 1e-3 * np.abs(expect).max()


def test_no_orbit_no_gravity_gradient():
    model = HybridModel(Spacecraft(Hub(mass=10.0, inertia=[IX, IY, IZ])))
    with pytest.raises(ValueError, match="the model has no orbit"):
        model.gravity_gradient_torque(model.state(), 0.0)


def test_pitch_libration_frequency():
    """Small pitch libration about LVLH of a rigid body (Ix > Iz): theta(t) = theta0 cos(w_p t),
    w_p = n sqrt(3 (Ix - Iz) / Iy), over one period (reference integrator, to 2 % of theta0;
    the rest is the amplitude's nonlinearity and the orbit's roll-yaw coupling)."""
    model = rigid(n=0.02, phase=0.0)
    n, th0 = model.orbit.rate, 0.01
    wp = n * np.sqrt(3.0 * (IX - IZ) / IY)
    x0 = model.state(attitude=pitched_quaternion(model.orbit, 0.0, th0), omega=(0.0, -n, 0.0))
    t = np.linspace(0.0, 2 * np.pi / wp, 41)
    xs = model.simulate(x0, t, method="reference", dt=t[1])
    R = np.einsum("tba,tbc->tac", model.orbit.lvlh_matrix(t), model.body_to_inertial(xs))
    theta = np.arctan2(R[:, 0, 2], R[:, 0, 0])
    np.testing.assert_allclose(theta, th0 * np.cos(wp * t), atol=0.02 * th0)
    # the same with the env's integrator, the torque held over 1 s steps
    xr = model.simulate(x0, np.arange(0.0, 60.0 + 1e-9, 1.0), method="rk4", dt=1.0)
    xf = model.simulate(x0, [0.0, 60.0], method="reference", dt=1.0)
    assert np.abs(model.quaternion(xr[-1]) - model.quaternion(xf[-1])).max() < 1e-4
