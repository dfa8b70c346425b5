"""Inertia invariants of the discretised hybrid body (Eqs. 13–14; docs/physics.md § 1.2), computed
once by quadrature.

The elastic displacement of appendage k is expanded in assumed modes (Rayleigh–Ritz)::

    u(s, t) = sum_i phi_i(s) (a_i(t) e2 + b_i(t) e3) = Phi(s) eta(t)         Phi(s): 3 x N

Ordering of ``eta`` (length N): appendage by appendage; within one, ``n_modes`` coordinates along
``bending_axis`` (e2) then ``n_modes`` along ``axis x bending_axis`` (e3).  With unit-tip shapes a
coordinate is the tip deflection contributed by its mode [m].

Every space integral of Eqs. (13)–(14) is then a constant.  The body is represented by weighted
points: the Gauss–Legendre nodes of each beam (weight = rho ds) plus each tip mass; all
invariants are sums over those points, which keeps uniform, tapered and tip-loaded beams on one
code path.  With ``mu_q`` the point masses, ``r_q`` their undeformed positions and ``Phi_q``::

    m  = m_hub + sum mu                      c0 = sum mu r                  [kg], [kg m]
    J0 = J_hub + sum mu (|r|² I - r r^T)                                     [kg m²]
    P  = sum mu Phi            (3 x N)       h  = sum mu r x Phi  (3 x N)    [kg], [kg m]
    Mee= sum mu Phi^T Phi      (N x N)       w_ij = sum mu Phi_i x Phi_j     [kg]
    J1_j  = sum mu (2 r.Phi_j I - r Phi_j^T - Phi_j r^T)                     [kg m]
    J2_ij = sum mu (Phi_i.Phi_j I - (Phi_i Phi_j^T + Phi_j Phi_i^T)/2)       [kg]

so that the first moment and inertia of the *deformed* body (Eq. 14a, b) are exactly
``c(eta) = c0 + P eta`` and ``J(eta) = J0 + sum_j J1_j eta_j + sum_ij J2_ij eta_i eta_j``.

Stiffness (Eq. 28, bending part): ``K_ij = int EI phi_i'' phi_j'' ds`` per bending direction.
Geometric stiffening (Eq. 28–29, 34 generalised, docs/physics.md § 2.1): the axial tension is
``P(s) = -alpha0 N0(s) - alpha1 N1(s)`` with ``N0(s) = int_s^L rho + m_tip`` and
``N1(s) = int_s^L rho zeta dzeta + m_tip L``, so ``K_g = -alpha0 G1 - alpha1 G2`` with
``G1_ij = int N0 phi_i' phi_j'`` and ``G2_ij = int N1 phi_i' phi_j'`` (same for both directions).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from .modes import cantilever_shapes
from .params import Appendage, Spacecraft

__all__ = ["Invariants", "compute_invariants", "profile_values"]


def profile_values(profile, s: np.ndarray) -> np.ndarray:
    """Values of a uniform number or a callable profile at stations ``s``."""
    if callable(profile):
        return np.broadcast_to(np.asarray(profile(s), dtype=float), s.shape).copy()
    return np.full(s.shape, float(profile))


def _gauss(n: int, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (b - a) * x + 0.5 * (b + a), 0.5 * (b - a) * w


@dataclass(frozen=True)
class Invariants:
    """Constant arrays of the discretised body; see the module docstring for definitions."""

    mass: float                 # total mass m [kg]
    c0: np.ndarray              # (3,) first moment of the undeformed body about O [kg m]
    J0: np.ndarray              # (3, 3) inertia of the undeformed body about O [kg m²]
    P: np.ndarray               # (3, N) modal first moments p_j [kg]
    h: np.ndarray               # (3, N) modal angular momenta h_j [kg m]
    w: np.ndarray               # (3, N, N) gyroscopic coupling w_ij [kg]
    J1: np.ndarray              # (N, 3, 3) first-order inertia change [kg m]
    J2: np.ndarray              # (N, N, 3, 3) second-order inertia change (symmetric in i, j) [kg]
    Mee: np.ndarray             # (N, N) modal mass matrix [kg]
    K: np.ndarray               # (N, N) bending stiffness [N/m]
    C: np.ndarray               # (N, N) modal damping [N s/m]
    G1: np.ndarray              # (N, N) stiffening shape for alpha0, block diagonal [kg/m]
    G2: np.ndarray              # (N, N) stiffening shape for alpha1, block diagonal [kg]
    app_of_coord: np.ndarray    # (N,) index of the appendage each elastic coordinate belongs to
    roots: np.ndarray           # (n_app, 3) r_k [m]
    axes: np.ndarray            # (n_app, 3) e1_k
    bend2: np.ndarray           # (n_app, 3) e2_k
    bend3: np.ndarray           # (n_app, 3) e3_k
    offsets: np.ndarray         # (n_app + 1,) start of each appendage's block in eta
    points_r: np.ndarray        # (Q, 3) positions of the mass points [m]
    points_mu: np.ndarray       # (Q,) their masses [kg]
    points_phi: np.ndarray      # (Q, 3, N) their mode vectors [-]

    @property
    def n_elastic(self) -> int:
        return self.Mee.shape[0]


def _appendage_blocks(app: Appendage, n_quad: int):
    """Per-appendage quadrature data and 1-D modal matrices (n x n, one bending direction)."""
    L, n = app.length, app.n_modes
    s, ws = _gauss(n_quad, 0.0, L)
    phi, dphi, ddphi = cantilever_shapes(n, L, s)
    rho = profile_values(app.mass_per_length, s)
    ei = [profile_values(app.bending_stiffness[d], s) for d in range(2)]
    mt = app.tip_mass
    tip_phi = cantilever_shapes(n, L, np.array([L]))[0][0]    # = 1 by normalisation
    M1 = (phi * (ws * rho)[:, None]).T @ phi + mt * np.outer(tip_phi, tip_phi)
    K1 = [(ddphi * (ws * e)[:, None]).T @ ddphi for e in ei]
    # Axial load resultants N0(s) = int_s^L rho + m_tip, N1(s) = int_s^L rho zeta + m_tip L,
    # by a Gauss rule on each [s_q, L] (exact for smooth profiles, any taper).
    xg, wg = np.polynomial.legendre.leggauss(n_quad)
    zeta = 0.5 * (L - s)[:, None] * xg[None, :] + 0.5 * (L + s)[:, None]
    wz = 0.5 * (L - s)[:, None] * wg[None, :]
    rz = profile_values(app.mass_per_length, zeta.ravel()).reshape(zeta.shape)
    N0 = np.sum(wz * rz, axis=1) + mt
    N1 = np.sum(wz * rz * zeta, axis=1) + mt * L
    G1 = (dphi * (ws * N0)[:, None]).T @ dphi
    G2 = (dphi * (ws * N1)[:, None]).T @ dphi
    return s, ws * rho, phi, M1, K1, G1, G2, tip_phi


def _damping(M: np.ndarray, K: np.ndarray, zeta: float) -> np.ndarray:
    """Modal damping C = M Psi diag(2 zeta omega) Psi^T M (Psi: mass-normalised clamped modes)."""
    if zeta == 0.0:
        return np.zeros_like(M)
    lam, psi = eigh(K, M)
    om = np.sqrt(np.maximum(lam, 0.0))
    return M @ psi @ np.diag(2.0 * zeta * om) @ psi.T @ M


def compute_invariants(craft: Spacecraft, n_quad: int | None = None) -> Invariants:
    """All constant arrays of the discretised spacecraft (quadrature order ``n_quad`` per beam)."""
    apps = craft.appendages
    N = craft.n_elastic
    offsets = np.cumsum([0] + [2 * a.n_modes for a in apps]).astype(int)
    Mee = np.zeros((N, N))
    K = np.zeros((N, N))
    C = np.zeros((N, N))
    G1 = np.zeros((N, N))
    G2 = np.zeros((N, N))
    app_of = np.zeros(N, dtype=int)
    pts_r, pts_mu, pts_phi = [], [], []
    for k, a in enumerate(apps):
        n = a.n_modes
        nq = n_quad or max(64, 8 * n + 48)
        s, mu, phi, M1, K1, g1, g2, tip_phi = _appendage_blocks(a, nq)
        o = offsets[k]
        for d in range(2):
            sl = slice(o + d * n, o + (d + 1) * n)
            Mee[sl, sl] = M1
            K[sl, sl] = K1[d]
            C[sl, sl] = _damping(M1, K1[d], a.damping_ratio)
            G1[sl, sl] = g1
            G2[sl, sl] = g2
        app_of[o:o + 2 * n] = k
        r, mu_all, ph = _mass_points(a, o, N, (s, mu, phi, tip_phi))
        pts_r.append(r)
        pts_mu.append(mu_all)
        pts_phi.append(ph)
    r = np.vstack(pts_r) if pts_r else np.zeros((0, 3))
    mu = np.concatenate(pts_mu) if pts_mu else np.zeros(0)
    ph = np.concatenate(pts_phi, axis=0) if pts_phi else np.zeros((0, 3, N))
    nap = len(apps)
    return Invariants(
        **_point_integrals(craft.hub, r, mu, ph), Mee=Mee, K=K, C=C,
        G1=G1, G2=G2, app_of_coord=app_of,
        roots=np.array([a.root for a in apps]).reshape(nap, 3),
        axes=np.array([a.axis for a in apps]).reshape(nap, 3),
        bend2=np.array([a.bending_axis for a in apps]).reshape(nap, 3),
        bend3=np.array([a.second_bending_axis for a in apps]).reshape(nap, 3),
        offsets=offsets, points_r=r, points_mu=mu, points_phi=ph,
    )


def _mass_points(a, o: int, N: int, blocks) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mass points of appendage ``a`` (beam nodes, + the tip mass): positions r (q, 3) [m],
    masses mu (q,) [kg] and mode shapes Phi (q, 3, N) (its columns at offset ``o``), from its
    quadrature ``blocks`` = (s, mu, phi, tip_phi) of :func:`_appendage_blocks`."""
    s, mu, phi, tip_phi = blocks
    n = a.n_modes
    e1, e2 = a.axis, a.bending_axis
    e3 = np.cross(e1, e2)
    s_all = np.concatenate([s, [a.length]]) if a.tip_mass > 0 else s
    mu_all = np.concatenate([mu, [a.tip_mass]]) if a.tip_mass > 0 else mu
    phi_all = np.vstack([phi, tip_phi[None]]) if a.tip_mass > 0 else phi
    r = a.root[None, :] + s_all[:, None] * e1[None, :]
    ph = np.zeros((len(s_all), 3, N))
    ph[:, :, o:o + n] = e2[None, :, None] * phi_all[:, None, :]
    ph[:, :, o + n:o + 2 * n] = e3[None, :, None] * phi_all[:, None, :]
    return r, mu_all, ph


def _point_integrals(hub, r: np.ndarray, mu: np.ndarray, ph: np.ndarray) -> dict:
    """The mass integrals of the hub plus the mass points (r, mu, Phi): mass, c0, J0, P, h, w,
    J1, J2 (the fields of :class:`Invariants` of the same names)."""
    I3 = np.eye(3)
    mass = hub.mass + mu.sum()
    c0 = mu @ r
    J0 = hub.inertia + np.einsum("q,qab->ab", mu, np.einsum("qc,qc->q", r, r)[:, None, None] * I3
                                 - r[:, :, None] * r[:, None, :])
    P = np.einsum("q,qaj->aj", mu, ph)
    h = np.einsum("q,qaj->aj", mu, np.cross(r[:, :, None], ph, axisa=1, axisb=1, axisc=1))
    # w_ij = sum mu Phi_i x Phi_j
    w = np.einsum("q,abc,qbi,qcj->aij", mu, _levi_civita(), ph, ph)
    rphi = np.einsum("qa,qaj->qj", r, ph)
    J1 = np.einsum("q,qj,ab->jab", mu, 2 * rphi, I3) - np.einsum("q,qa,qbj->jab", mu, r, ph) \
        - np.einsum("q,qaj,qb->jab", mu, ph, r)
    pp = np.einsum("qai,qaj->qij", ph, ph)
    J2 = np.einsum("q,qij,ab->ijab", mu, pp, I3) - 0.5 * (
        np.einsum("q,qai,qbj->ijab", mu, ph, ph) + np.einsum("q,qaj,qbi->ijab", mu, ph, ph))
    return dict(mass=float(mass), c0=c0, J0=J0, P=P, h=h, w=w, J1=J1, J2=J2)


def _levi_civita() -> np.ndarray:
    e = np.zeros((3, 3, 3))
    e[0, 1, 2] = e[1, 2, 0] = e[2, 0, 1] = 1.0
    e[0, 2, 1] = e[2, 1, 0] = e[1, 0, 2] = -1.0
    return e
