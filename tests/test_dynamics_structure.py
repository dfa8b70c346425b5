"""Independent checks of the discretised equations: the model against direct point-mass sums,
linearisation, rotations (the compiled kernels against the readable equations:
test_dynamics_kernels.py)."""

import numpy as np
import pytest
from conftest import general_spacecraft
from scipy.spatial.transform import Rotation

from flexsat_gym.dynamics import Hub, HybridModel, Spacecraft
from flexsat_gym.dynamics import rotations as rot


def test_kinetic_energy_and_momenta_match_point_mass_sums(craft, rng):
    """Eq. (12)-(13) evaluated directly on the quadrature points: v_P = V + omega x (r+u) + u_dot."""
    model = HybridModel(craft)
    inv = model.inv
    x = model.state(omega=rng.normal(size=3), V=rng.normal(size=3),
                    eta=rng.normal(size=model.n_elastic) * 0.2, eta_dot=rng.normal(size=model.n_elastic))
    V, w = x[model.sl_V], x[model.sl_omega]
    eta, ed = x[model.sl_eta], x[model.sl_eta_dot]
    u = inv.points_phi @ eta
    pos = inv.points_r + u
    vP = V + np.cross(w, pos) + inv.points_phi @ ed
    hub = craft.hub
    T = 0.5 * hub.mass * V @ V + 0.5 * w @ hub.inertia @ w + 0.5 * np.sum(inv.points_mu * np.sum(vP**2, 1))
    p = hub.mass * V + inv.points_mu @ vP
    H = hub.inertia @ w + np.sum(inv.points_mu[:, None] * np.cross(pos, vP), 0)
    pb, Hb, _ = model.momenta(x)
    np.testing.assert_allclose(model.kinetic_energy(x), T, rtol=1e-12)
    np.testing.assert_allclose(pb, p, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Hb, H, rtol=1e-12, atol=1e-12)


def test_elastic_equation_matches_point_mass_virtual_work(craft, rng):
    """Without stiffening, the elastic rows satisfy (15c) written on the points: the generalised
    inertia force sum mu Phi_j . a_P plus K eta + C eta_dot equals Q, with a_P the absolute
    acceleration of each point in body components."""
    model = HybridModel(craft, geometric_stiffening=False)
    inv = model.inv
    N = model.n_elastic
    x = model.state(omega=rng.normal(size=3) * 0.4, V=rng.normal(size=3),
                    eta=rng.normal(size=N) * 0.2, eta_dot=rng.normal(size=N) * 0.3)
    tq = rng.normal(size=3)
    xd = model.rhs(x, tq)
    V, w, eta, ed = x[model.sl_V], x[model.sl_omega], x[model.sl_eta], x[model.sl_eta_dot]
    Vd, wd, edd = xd[model.sl_V], xd[model.sl_omega], xd[model.sl_eta_dot]
    Phi = inv.points_phi
    pos = inv.points_r + Phi @ eta
    vrel = Phi @ ed
    aP = (Vd + np.cross(w, V) + np.cross(wd, pos) + np.cross(w, np.cross(w, pos))
          + 2 * np.cross(w, vrel) + Phi @ edd)
    gen = np.einsum("q,qaj,qa->j", inv.points_mu, Phi, aP)
    np.testing.assert_allclose(gen + inv.K @ eta + inv.C @ ed, 0.0, atol=1e-9 * np.abs(inv.K @ eta).max())
    # and the rigid rows are the momentum balance of all points plus the hub
    F = craft.hub.mass * (Vd + np.cross(w, V)) + inv.points_mu @ aP
    M = (craft.hub.inertia @ wd + np.cross(w, craft.hub.inertia @ w)
         + np.sum(inv.points_mu[:, None] * np.cross(pos, aP), 0))
    np.testing.assert_allclose(F, 0.0, atol=1e-9 * np.abs(craft.hub.mass * Vd).max())
    np.testing.assert_allclose(M, tq, atol=1e-9)


def test_linearize_complex_step_matches_finite_differences(craft, rng):
    model = HybridModel(craft, geometric_stiffening=True)
    N = model.n_elastic
    x = model.state(omega=(0.1, -0.3, 0.2), V=(0.1, 0, 0), eta=rng.normal(size=N) * 0.05,
                    eta_dot=rng.normal(size=N) * 0.05, attitude=(0.8, 0.2, 0.1, -0.3))
    tq = np.array([0.5, -0.2, 0.1])
    A, B = model.linearize(x, tq)
    assert A.shape == (12 + 2 * N, 12 + 2 * N) and B.shape == (12 + 2 * N, 3)
    # central differences of the rhs on the dynamic part
    o = model.sl_dyn.start
    nd = 6 + 2 * N
    h = 1e-6
    Jfd = np.zeros((nd, nd + 3))
    for j in range(nd + 3):
        xp, xm, up, um = x.copy(), x.copy(), tq.copy(), tq.copy()
        if j < nd:
            xp[o + j] += h
            xm[o + j] -= h
        else:
            up[j - nd] += h
            um[j - nd] -= h
        Jfd[:, j] = (model.rhs(xp, up)[o:] - model.rhs(xm, um)[o:]) / (2 * h)
    np.testing.assert_allclose(A[6:, 6:], Jfd[:, :nd], atol=1e-6 * np.abs(Jfd).max())
    np.testing.assert_allclose(B[6:], Jfd[:, nd:], atol=1e-6 * np.abs(Jfd[:, nd:]).max())
    # kinematic rows: attitude error e with q = q_ref ⊗ [1, e/2]
    e = np.array([1e-6, -2e-6, 1.5e-6])
    q2 = rot.quat_multiply(x[model.sl_att], rot.quat_from_rotvec(e))
    x2 = x.copy()
    x2[model.sl_att] = q2
    dR = model.rhs(x2, tq)[model.sl_R] - model.rhs(x, tq)[model.sl_R]
    np.testing.assert_allclose(dR, A[0:3, 3:6] @ e, atol=1e-12)


def test_rigid_body_linearisation_is_textbook():
    J = np.diag([10.0, 20.0, 30.0])
    model = HybridModel(Spacecraft(Hub(mass=5.0, inertia=J, radius=0.3), []))
    A, B = model.linearize(model.state())
    np.testing.assert_allclose(B[9:12], np.linalg.inv(J), rtol=1e-12)
    np.testing.assert_allclose(A[3:6, 9:12], np.eye(3), atol=0)
    np.testing.assert_allclose(A[0:3, 6:9], np.eye(3), atol=0)
    # a spinning rigid body: Euler's equations, omega_dot = J^-1 (M - omega x J omega)
    w = np.array([0.1, 0.2, 0.3])
    xd = model.rhs(model.state(omega=w), [1.0, 0.0, 0.0])
    np.testing.assert_allclose(xd[model.sl_omega], np.linalg.solve(J, [1, 0, 0] - np.cross(w, J @ w)),
                               rtol=1e-12)
    assert model.natural_frequencies().size == 0


def test_angles_matrix_is_eq24a_and_the_2_1_3_sequence():
    th = np.array([0.3, -0.7, 1.1])
    Cbi = rot.angles_to_matrix(th)
    # rotation theta2 about y, then theta1 about the new x, then theta3 about the new z
    np.testing.assert_allclose(Cbi, Rotation.from_euler("YXZ", [th[1], th[0], th[2]]).as_matrix(), atol=1e-14)
    # Eq. (25b): R_Y_dot = c1 s3 Vx + c1 c3 Vy - s1 Vz (second row of C^T)
    c1, s1, c3, s3 = np.cos(th[0]), np.sin(th[0]), np.cos(th[2]), np.sin(th[2])
    np.testing.assert_allclose(Cbi[1], [c1 * s3, c1 * c3, -s1], atol=1e-15)
    # Eq. (25a) corrected (the scan misprints it; docs/physics.md § 4): first row
    # (c2 c3 + s1 s2 s3, -(c2 s3 - s1 s2 c3), c1 s2)
    c2, s2 = np.cos(th[1]), np.sin(th[1])
    np.testing.assert_allclose(Cbi[0], [c2 * c3 + s1 * s2 * s3, -(c2 * s3 - s1 * s2 * c3), c1 * s2], atol=1e-15)
    np.testing.assert_allclose(rot.angles_from_matrix(Cbi), th, atol=1e-14)


def test_angle_rates_invert_D_of_eq24b(rng):
    th = np.array([0.4, 0.2, -0.9])
    c1, s1, c3, s3 = np.cos(th[0]), np.sin(th[0]), np.cos(th[2]), np.sin(th[2])
    D = np.array([[c3, c1 * s3, 0], [-s3, c1 * c3, 0], [0, -s1, 1]])    # Eq. (24b)
    w = rng.normal(size=3)
    np.testing.assert_allclose(D @ rot.angles_rate(th, w), w, atol=1e-14)


def test_quaternion_helpers(rng):
    q = rng.normal(size=(6, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    np.testing.assert_allclose(rot.quat_to_matrix(q), Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix(), atol=1e-14)
    w = rng.normal(size=(6, 3))
    ref = 0.5 * rot.quat_multiply(q, np.concatenate([np.zeros((6, 1)), w], 1))
    np.testing.assert_allclose(rot.quat_rate(q, w), ref, atol=1e-15)
    v = rng.normal(size=(6, 3))
    np.testing.assert_allclose(rot.quat_to_rotvec(rot.quat_from_rotvec(v)) % (2 * np.pi),
                               Rotation.from_rotvec(v).as_rotvec() % (2 * np.pi), atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(rot.matrix_to_quat(rot.quat_to_matrix(q)) * q, 1)), 1.0, atol=1e-12)


@pytest.mark.parametrize("kind", ["quaternion", "angles"])
def test_body_to_inertial_and_tip_deflection_interfaces(kind, rng):
    model = HybridModel(general_spacecraft(), attitude=kind)
    x = model.state(eta=np.arange(model.n_elastic) * 0.01)
    assert model.body_to_inertial(x).shape == (3, 3)
    assert model.body_to_inertial(np.stack([x, x])).shape == (2, 3, 3)
    # unit-tip modes: the tip deflection is the sum of the coordinates in each direction
    np.testing.assert_allclose(model.tip_deflection(x, 0), [0.0 + 0.01 + 0.02, 0.03 + 0.04 + 0.05], atol=1e-12)
    p = model.unpack(np.stack([x, x]))
    assert p.eta.shape == (2, model.n_elastic) and p.attitude.shape == (2, 4 if kind == "quaternion" else 3)


def test_modal_energy_is_the_elastic_part_of_the_energy(craft, rng):
    """With the hub at rest and undeformed-frame velocities only from eta_dot, modal_energy equals
    the strain energy plus the kinetic energy of the elastic velocities alone."""
    model = HybridModel(craft)
    N = model.n_elastic
    eta, ed = rng.normal(size=(4, N)) * 0.1, rng.normal(size=(4, N)) * 0.1
    xs = np.stack([model.state(eta=eta[i], eta_dot=ed[i]) for i in range(4)])
    np.testing.assert_allclose(model.modal_energy(eta, ed), model.energy(xs), rtol=1e-12)
