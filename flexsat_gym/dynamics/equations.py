"""The hybrid equations of motion written out plainly, from the generic invariants: the oracle.

This module is the *readable* formulation of Eqs. (13)–(15), (17), (21) and (28)–(34) of the
paper, built on the constant arrays of :mod:`.invariants` (``w``, ``J1``, ``J2`` in their generic
form, no structure exploited) and one dense solve of the full ``(6 + N) x (6 + N)`` system per
state.  It is what the compiled hot path (:mod:`.kernels`) is tested against, and what the
complex-step linearisation differentiates (every function here is complex-safe).  It is not on
any hot path: nothing steps an environment through it.

With ``nu = [V, omega, eta_dot]`` and the discretised kinetic energy of Eq. (13)::

    c(eta) = c0 + P eta                                   first moment (Eq. 14a)       [kg m]
    J(eta) = J0 + sum_j J1_j eta_j + sum_ij J2_ij eta_i eta_j   inertia (Eq. 14b)      [kg m²]
    G(eta) = h + sum_i w_i eta_i           (3 x N)        modal angular momenta        [kg m]

    p  = m V + omega x c + P eta_dot                      dT/dV     (linear momentum)
    H  = c x V + J omega + G eta_dot                      dT/domega (angular momentum about O)
    pi = P^T V + G^T omega + Mee eta_dot                  dT/deta_dot

and the balance laws (Eq. 15a–c), written as ``M(eta) nu_dot = f``::

    [ m I        -c~        P   ] [V_dot    ]   [ F - omega x (P eta_dot + p)                    ]
    [ c~          J         G   ] [omega_dot] = [ M + V x (P eta_dot - p) - J_dot omega - omega x H ]
    [ P^T - gA   G^T - gB   Mee ] [eta_ddot ]   [ f_e                                             ]

    f_e,j = Q_j - (K eta)_j - (C eta_dot)_j - 2 omega . (sum_i w_ij eta_dot_i)   (Coriolis)
            + p_j . (V x omega) + 1/2 omega^T (dJ/deta_j) omega                 (dT/deta)
            + alpha0' (G1 eta)_j + alpha1 (G2 eta)_j                          (stiffening)

The terms ``omega . (...)`` and ``p_j . (V x omega)`` are ``-dT/deta`` of Eq. (15c): the
centrifugal softening ``-rho omega~^2 (r + u)`` of the paper comes out of them (it is not added
a second time).  Geometric stiffening (Eq. 28–29, 34, generalised to any root ``r_k`` and axis
``e1``): the axial load of the rigid motion is ``e1 . a(s) = alpha0 + alpha1 s`` with

    alpha0 = e1 . (V_dot + omega x V + omega_dot x r_k + omega x (omega x r_k))
    alpha1 = (omega . e1)^2 - |omega|^2

so ``K_g = -alpha0 G1 - alpha1 G2``.  ``alpha0`` holds the accelerations: that part sits on the
left, in the rows ``-g A``, ``-g B`` with ``g = G1 eta``, ``A = e1^T``, ``B = (r_k x e1)^T`` (which
makes ``M`` non-symmetric); ``alpha0'`` is the rest.  Kinematics (Eq. 17): ``R_dot = C_bi V``,
the attitude rate of :mod:`.rotations`, ``d eta / dt = eta_dot``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import rotations as rot
from .invariants import Invariants

__all__ = ["Motion", "Loads", "WheelArrays", "wheel_arrays", "wheel_speeds", "wheel_friction", "wheel_rates",
           "gyrostat_torque", "gravity_gradient_torque", "mass_properties", "generalized_accelerations",
           "kinematics_rates", "state_rate",
           "exponential_step",
           "point_force_resultants", "ThrusterArrays", "thrust_resultants", "quaternion_matrix"]


def mass_properties(inv: Invariants, eta: np.ndarray):
    """``c(eta)`` (..., 3), ``J(eta)`` (..., 3, 3) and ``G(eta)`` (..., 3, N) of Eq. (14a, b)."""
    c = inv.c0 + eta @ inv.P.T
    J = (inv.J0 + np.einsum("jab,...j->...ab", inv.J1, eta)
         + np.einsum("ijab,...i,...j->...ab", inv.J2, eta, eta))
    G = inv.h + np.einsum("aij,...i->...aj", inv.w, eta)
    return c, J, G


def _skew(v: np.ndarray) -> np.ndarray:
    """v~ with v~ b = v x b, for (..., 3) -> (..., 3, 3)."""
    z = np.zeros_like(v[..., 0])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


class Motion(NamedTuple):
    """The velocities and elastic state of Eqs. (15a–c), body axes: ``V`` [m/s] and ``omega``
    [rad/s] (..., 3) of the hub frame, modal amplitudes ``eta`` and velocities ``eta_dot``
    (..., N)."""

    V: np.ndarray
    omega: np.ndarray
    eta: np.ndarray
    eta_dot: np.ndarray


class Loads(NamedTuple):
    """The external loads of Eqs. (15a–c): body-axis force ``F`` [N] and torque ``M`` [N m] at O
    (..., 3), modal forces ``Q`` [N] (..., N)."""

    F: np.ndarray
    M: np.ndarray
    Q: np.ndarray


def generalized_accelerations(inv: Invariants, motion: Motion, loads: Loads,
                              stiffening: bool = True):
    """Solve Eqs. (15a–c) for ``[V_dot, omega_dot]`` (..., 6) and ``eta_ddot`` (..., N) in the
    state ``motion`` under ``loads``.  One dense solve of the full system per state."""
    V, omega, eta, eta_dot = motion
    F, M, Q = loads
    N = inv.n_elastic
    c, J, G = mass_properties(inv, eta)
    Ped = eta_dot @ inv.P.T
    p = inv.mass * V + np.cross(omega, c) + Ped
    H = np.cross(c, V) + np.einsum("...ab,...b->...a", J, omega) + np.einsum("...aj,...j->...a", G, eta_dot)
    J_dot = (np.einsum("jab,...j->...ab", inv.J1, eta_dot)
             + 2.0 * np.einsum("ijab,...i,...j->...ab", inv.J2, eta, eta_dot))
    f_V = F - np.cross(omega, Ped + p)                                          # (15a)
    f_w = (M + np.cross(V, Ped - p) - np.einsum("...ab,...b->...a", J_dot, omega)
           - np.cross(omega, H))                                                # (15b)
    # dJ/deta_j = J1_j + 2 sum_i J2_ij eta_i (J2 is symmetric in i, j)
    dJ = inv.J1 + 2.0 * np.einsum("ijab,...i->...jab", inv.J2, eta)
    f_e = (Q - eta @ inv.K.T - eta_dot @ inv.C.T
           - 2.0 * np.einsum("...a,aij,...i->...j", omega, inv.w, eta_dot)
           + np.einsum("aj,...a->...j", inv.P, np.cross(V, omega))
           + 0.5 * np.einsum("...a,...jab,...b->...j", omega, dJ, omega))     # (15c)
    # the mass matrix M(eta): rigid block, coupling blocks [P; G], modal mass Mee
    shape = eta.shape[:-1]
    Mm = np.zeros(shape + (6 + N, 6 + N), dtype=np.result_type(eta, omega, V))
    Mm[..., 0:3, 0:3] = inv.mass * np.eye(3)
    Mm[..., 0:3, 3:6] = -_skew(c)
    Mm[..., 3:6, 0:3] = _skew(c)
    Mm[..., 3:6, 3:6] = J
    Mm[..., 0:3, 6:] = inv.P
    Mm[..., 3:6, 6:] = G
    Mm[..., 6:, 0:3] = inv.P.T
    Mm[..., 6:, 3:6] = np.swapaxes(G, -1, -2)
    Mm[..., 6:, 6:] = inv.Mee
    if stiffening and N:
        # K_g = -alpha0 G1 - alpha1 G2 per appendage (Eq. 28-29, 34 generalised)
        k = inv.app_of_coord
        e1, r = inv.axes[k], inv.roots[k]                                      # (N, 3)
        g1, g2 = eta @ inv.G1.T, eta @ inv.G2.T
        wxV = np.cross(omega, V)
        w_e1 = omega @ e1.T                                                    # (..., N)
        w_r = omega @ r.T
        ww = np.sum(omega * omega, -1)[..., None]
        alpha0_rest = wxV @ e1.T + w_e1 * w_r - ww * np.sum(e1 * r, -1)       # e1.(w x V + w x (w x r))
        alpha1 = w_e1 ** 2 - ww
        f_e = f_e + alpha0_rest * g1 + alpha1 * g2
        Mm[..., 6:, 0:3] -= g1[..., :, None] * e1                              # -g e1^T (V_dot part)
        Mm[..., 6:, 3:6] -= g1[..., :, None] * np.cross(r, e1)                 # -g (r x e1)^T
    f = np.concatenate([f_V, f_w, f_e], -1)
    a = np.linalg.solve(Mm, f[..., None])[..., 0]
    return a[..., :6], a[..., 6:]


class WheelArrays(NamedTuple):
    """The reaction wheels' parameters as arrays (nw,): spin axes ``axes`` (nw, 3), axial
    ``inertia`` [kg m²], ``max_torque`` [N m], ``max_speed`` [rad/s], ``viscous``
    [N m s/rad], ``coulomb`` [N m], ``coulomb_speed`` [rad/s]."""

    axes: np.ndarray
    inertia: np.ndarray
    max_torque: np.ndarray
    max_speed: np.ndarray
    viscous: np.ndarray
    coulomb: np.ndarray
    coulomb_speed: np.ndarray


def wheel_arrays(wheels) -> WheelArrays:
    """:class:`WheelArrays` of a sequence of :class:`~.params.ReactionWheel`."""
    wheels = tuple(wheels)
    return WheelArrays(np.array([w.axis for w in wheels], dtype=float).reshape(-1, 3),
                       *(np.array([getattr(w, f) for w in wheels], dtype=float) for f in (
                           "inertia", "max_torque", "max_speed", "viscous_friction",
                           "coulomb_friction", "coulomb_speed")))


def wheel_speeds(wa: WheelArrays, omega: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Eq. (W1): rotor speeds relative to the hub  Omega_i = h_i / I_i - a_i . omega  [rad/s],
    (..., nw), from the absolute axial momenta ``h`` [N m s] and ``omega`` (..., 3)."""
    return h / wa.inertia - omega @ wa.axes.T


def wheel_friction(wa: WheelArrays, Om: np.ndarray) -> np.ndarray:
    """Eq. (W3): the wheels' friction torques  f_i = c_v Omega_i + c_c tanh(Omega_i / Omega_s)
    [N m] (..., nw) at rotor speeds ``Om`` [rad/s] relative to the hub."""
    return wa.viscous * Om + wa.coulomb * np.tanh(Om / wa.coulomb_speed)


def wheel_rates(wa: WheelArrays, omega: np.ndarray, h: np.ndarray, command: np.ndarray):
    """The motor torques ``tau`` and the momentum rates ``h_dot`` (..., nw) [N m] of the wheels
    (Eqs. W2–W4) for commanded torques ``command`` (..., nw)::

        tau_i = clip(command_i, -max_torque_i, max_torque_i)                          (W2)
                and 0 if Omega_i >= max_speed_i with tau_i > 0 (or <= -max_speed_i, < 0)
        f_i   = c_v Omega_i + c_c tanh(Omega_i / Omega_s)          (friction)       (W3)
        h_dot_i = tau_i - f_i                                                        (W4)

    Complex-safe (the comparisons use the real parts)."""
    Om = wheel_speeds(wa, omega, h)
    cr = np.real(command)
    tau = np.where(cr > wa.max_torque, wa.max_torque + 0.0 * command,
                   np.where(cr < -wa.max_torque, -wa.max_torque + 0.0 * command, command))
    tr, omr = np.real(tau), np.real(Om)
    blocked = ((omr >= wa.max_speed) & (tr > 0)) | ((omr <= -wa.max_speed) & (tr < 0))
    tau = np.where(blocked, 0.0 * tau, tau)
    return tau, tau - wheel_friction(wa, Om)


def gyrostat_torque(wa: WheelArrays, omega: np.ndarray, h: np.ndarray, h_dot: np.ndarray) -> np.ndarray:
    """The wheels' torque on the hub and beams, Eq. (15b'):  -A h_dot - omega x (A h)  [N m]
    (..., 3), ``A = [a_1 ... a_nw]``."""
    return -(h_dot @ wa.axes) - np.cross(omega, h @ wa.axes)


def gravity_gradient_torque(J: np.ndarray, r_hat: np.ndarray, orbit_rate: float) -> np.ndarray:
    """Eq. (G1): the gravity-gradient torque  3 n^2 r^ x (J r^)  [N m] (..., 3) on a body of
    inertia ``J`` (..., 3, 3) [kg m²] about its reference point, ``r_hat`` (..., 3) the unit
    vector from the Earth's centre (zenith) in body axes, ``orbit_rate`` n [rad/s] of the
    circular orbit (n^2 = mu / r^3)."""
    return 3.0 * orbit_rate ** 2 * np.cross(r_hat, np.einsum("...ab,...b->...a", J, r_hat))


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """Body-to-inertial matrix of a quaternion (..., 4) as the homogeneous quadratic form
    (the diagonal '1' written as |q|²), which the integrator stages use between
    renormalisations."""
    q0, q1, q2, q3 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3, 2 * (q1 * q2 - q0 * q3), 2 * (q1 * q3 + q0 * q2)], -1),
        np.stack([2 * (q1 * q2 + q0 * q3), q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3, 2 * (q2 * q3 - q0 * q1)], -1),
        np.stack([2 * (q1 * q3 - q0 * q2), 2 * (q2 * q3 + q0 * q1), q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3], -1),
    ], -2)


def kinematics_rates(att: np.ndarray, V: np.ndarray, omega: np.ndarray):
    """Eq. (17a–b): ``R_dot = C_bi V`` and the attitude rate (quaternion (..., 4):
    ``q_dot = 1/2 q ⊗ [0, omega]``; 2-1-3 angles (..., 3): Eq. 25d–f)."""
    if att.shape[-1] == 4:
        C = quaternion_matrix(att)
        q0, qv = att[..., :1], att[..., 1:]
        qd = 0.5 * np.concatenate([-np.sum(qv * omega, -1, keepdims=True),
                                   q0 * omega + np.cross(qv, omega)], -1)
        return np.einsum("...ab,...b->...a", C, V), qd
    C = rot.angles_to_matrix(att)
    return np.einsum("...ab,...b->...a", C, V), rot.angles_rate(att, omega)


def point_force_resultants(phi: np.ndarray, r: np.ndarray, eta: np.ndarray, forces: np.ndarray):
    """Eq. (21a–c) for point forces ``forces`` (..., n, 3) [N] at stations with undeformed
    positions ``r`` (n, 3) [m] and mode vectors ``phi`` (n, 3, N): the resultant force at O, its
    torque about O (deformed lever arm r + u, which keeps the momentum balance exact; the paper
    drops u as second order), and the modal forces Q (..., N)."""
    u = np.einsum("iaj,...j->...ia", phi, eta)
    F = forces.sum(axis=-2)
    M = np.cross(r + u, forces).sum(axis=-2)
    Q = np.einsum("iaj,...ia->...j", phi, forces)
    return F, M, Q


class ThrusterArrays(NamedTuple):
    """The thrusters' parameters as arrays: ``force`` (nt, 3) thrust times direction [N] (body
    axes), ``r`` (nt, 3) undeformed points [m], ``phi`` (nt, 3, N) the mode vectors at the points
    (zero for a thruster on the hub), ``mass_flow`` (nt,) [kg/s] and ``min_on_time`` (nt,) [s]."""

    force: np.ndarray
    r: np.ndarray
    phi: np.ndarray
    mass_flow: np.ndarray
    min_on_time: np.ndarray


def thrust_resultants(ta: ThrusterArrays, eta: np.ndarray, firing: np.ndarray):
    """Eq. (21a–c) for thrusters firing at levels ``firing`` (..., nt) (1 on, 0 off): the hub
    force [N], its torque about O with the deformed lever arm [N m] and the modal forces Q [N]
    (:func:`point_force_resultants`)."""
    forces = np.asarray(firing)[..., :, None] * ta.force
    return point_force_resultants(ta.phi, ta.r, eta, forces)


def state_rate(model, x: np.ndarray, torque=None, force=None, Q=None,
               stiffening: bool | None = None, wheel_torque=None) -> np.ndarray:
    """The full state derivative of ``x`` ((nx,) or (B, nx)) under a body torque [N m], a hub
    force [N], modal forces ``Q`` [N] and commanded wheel torques [N m] (each broadcast over the
    batch; zero when ``None``).  With wheels, the hub torque gains the gyrostat terms of
    Eq. (15b') and the wheel momenta follow Eq. (W4)."""
    x = np.asarray(x)
    N = model.n_elastic
    stiff = model.geometric_stiffening if stiffening is None else stiffening
    lead = x.shape[:-1]

    def inp(u, n):
        return np.zeros(lead + (n,), dtype=x.dtype) if u is None else np.broadcast_to(u, lead + (n,))

    V, w = x[..., model.sl_V], x[..., model.sl_omega]
    eta, ed = x[..., model.sl_eta], x[..., model.sl_eta_dot]
    M = inp(torque, 3)
    rates = []
    if model.n_wheels:
        h = x[..., model.sl_wheels]
        _, h_dot = wheel_rates(model.wheel_arrays, w, h, inp(wheel_torque, model.n_wheels))
        M = M + gyrostat_torque(model.wheel_arrays, w, h, h_dot)                # (15b')
        rates = [h_dot]
    a_r, edd = generalized_accelerations(model.inv, Motion(V, w, eta, ed),
                                         Loads(inp(force, 3), M, inp(Q, N)), stiff)
    Rd, attd = kinematics_rates(x[..., model.sl_att], V, w)
    return np.concatenate([Rd, attd, a_r, ed, edd, *rates], -1)


def exponential_step(f, matrices: dict, x: np.ndarray, method: str = "rk4") -> np.ndarray:
    """One ETDRK4 (``"rk4"``) or ETD2RK (``"etd2"``) step of Cox & Matthews written out with the
    dense propagator matrices of an integrator (``E, E2, P2, F1, F2, F3, L`` or ``E, P1, P2, L``,
    each (nx, nx)) and a derivative ``f(x)``; the quaternion (if any) is not renormalised."""
    M = matrices

    def N(y):
        return f(y) - y @ M["L"].T

    Nu = N(x)
    if method == "etd2":
        a = x @ M["E"].T + Nu @ M["P1"].T
        return a + (N(a) - Nu) @ M["P2"].T
    a = x @ M["E2"].T + Nu @ M["P2"].T
    Na = N(a)
    b = x @ M["E2"].T + Na @ M["P2"].T
    Nb = N(b)
    c = a @ M["E2"].T + (2.0 * Nb - Nu) @ M["P2"].T
    Nc = N(c)
    return x @ M["E"].T + Nu @ M["F1"].T + (Na + Nb) @ M["F2"].T + Nc @ M["F3"].T
