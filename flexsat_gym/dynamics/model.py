"""The hybrid equations of motion of a hub with elastic beam appendages (Meirovitch, Eqs. 11–37).

State layout (one state ``(nx,)`` or a batch ``(B, nx)``; one code path, a single state is a
batch of one)::

    attitude="quaternion"  (default)          attitude="angles" (2-1-3, Eq. 24)
    x[0:3]    R      inertial position of O [m]          same
    x[3:7]    q      unit quaternion, body->inertial     x[3:6] theta [rad]
    x[7:10]   V      velocity of O, body axes [m/s]      x[6:9]
    x[10:13]  omega  body angular velocity [rad/s]       x[9:12]
    then      eta    N elastic coordinates [m]           (see invariants.py for the ordering)
    then      eta_dot                [m/s]

Equations (DESIGN §1.1), with nu = [V, omega, eta_dot] and the momenta of the discretised
kinetic energy (Eq. 13)::

    p  = m V + omega x c + P eta_dot                              (linear momentum, body axes)
    H  = c x V + J omega + G(eta) eta_dot,  G = h + sum_i w_i eta_i  (angular momentum about O)
    pi = P^T V + G^T omega + Mee eta_dot

    p_dot + omega x p = F                                         (15a)
    H_dot + omega x H + V x p = M                                 (15b)
    pi_dot - dT/deta + (K + K_g) eta + C eta_dot = Q              (15c)
    R_dot = C_bi V,  attitude_dot = f(attitude, omega),  eta_dot  (17a–c)

written as ``M(eta) nu_dot = f(state, inputs)``.  ``M`` is the kinetic-energy Hessian plus the
acceleration part of the geometric stiffening (which makes it non-symmetric, DESIGN §1.2), and is
solved through the 6x6 Schur complement onto the rigid accelerations (``Mee`` is constant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import rotations as rot
from .invariants import Invariants, compute_invariants
from .params import Spacecraft

__all__ = ["HybridModel", "State", "DEFAULT_DT"]

try:  # the gufunc behind np.linalg.solve, without its ~3 µs Python wrapper (same LAPACK gesv)
    from numpy.linalg import _umath_linalg as _ul

    def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return _ul.solve1(a, b)
except (ImportError, AttributeError):  # pragma: no cover - other numpy layouts
    def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return np.linalg.solve(a, b[..., None])[..., 0]

#: The environments' control step [s].
DEFAULT_DT = 0.05

# (a (x) b).reshape(9) @ _EPS = a x b
_LC = np.zeros((3, 3, 3))
_LC[0, 1, 2] = _LC[1, 2, 0] = _LC[2, 0, 1] = 1.0
_LC[0, 2, 1] = _LC[2, 1, 0] = _LC[1, 0, 2] = -1.0
_EPS = np.einsum("kij->ijk", _LC).reshape(9, 3)
# c @ _SKEW -> flattened skew matrix c~ with c~ b = c x b:  c~[i, j] = -eps_ijk c_k
_SKEW = -np.einsum("ijk->kij", _LC).reshape(3, 9)


def _quat_matrix_coefficients() -> np.ndarray:
    """(q (x) q).reshape(16) @ _QQ = body-to-inertial matrix of a unit quaternion, flattened.

    The entries of C_bi(q) are quadratic forms of q once the diagonal '1' is written as |q|^2."""
    Q = np.zeros((4, 4, 9))
    sq = {0: (1, 1, -1, -1), 4: (1, -1, 1, -1), 8: (1, -1, -1, 1)}   # diagonal entries
    for e, signs in sq.items():
        for a in range(4):
            Q[a, a, e] = signs[a]
    off = {1: [(1, 2, 2), (0, 3, -2)], 2: [(1, 3, 2), (0, 2, 2)],
           3: [(1, 2, 2), (0, 3, 2)], 5: [(2, 3, 2), (0, 1, -2)],
           6: [(1, 3, 2), (0, 2, -2)], 7: [(2, 3, 2), (0, 1, 2)]}
    for e, terms in off.items():
        for a, b, v in terms:
            Q[a, b, e] = v
    return Q.reshape(16, 9)


_QQ = _quat_matrix_coefficients()


def _matvec3(Mf: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Batched 3x3 matrix (flattened, (B, 9)) times vector (B, 3)."""
    return (Mf.reshape(-1, 3, 3) * v[:, None, :]).sum(-1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Batched cross product a x b over the last axis (few numpy calls: one outer, one matmul)."""
    return (a[..., :, None] * b[..., None, :]).reshape(a.shape[:-1] + (9,)) @ _EPS


@dataclass
class State:
    """Named views into a state (or a batch of states). See the module docstring."""

    R: np.ndarray
    attitude: np.ndarray
    V: np.ndarray
    omega: np.ndarray
    eta: np.ndarray
    eta_dot: np.ndarray


class HybridModel:
    """Rigid hub + elastic appendages in body-axis quasi-coordinates.

    Args:
        spacecraft: the physical description.
        geometric_stiffening: include the axial-load stiffening K_g of Eq. (28)–(34) (§1.2).
        attitude: ``"quaternion"`` (default, singularity-free) or ``"angles"`` (the paper's 2-1-3
            angles, Eq. 24–25; singular at theta1 = ±90°).
        dt: the control step [s] used by :meth:`step` and :meth:`simulate` when none is given.
        n_quad: Gauss points per appendage (default: enough for rounding-level invariants).
        force_stations: ``[(appendage_index, s), ...]`` points [m from the root] where point
            forces (Eq. 21) may be applied; ``rhs(..., point_forces=(B, n, 3))``.
    """

    def __init__(
        self,
        spacecraft: Spacecraft,
        geometric_stiffening: bool = True,
        attitude: str = "quaternion",
        dt: float = DEFAULT_DT,
        n_quad: int | None = None,
        force_stations: tuple[tuple[int, float], ...] = (),
    ) -> None:
        if not isinstance(spacecraft, Spacecraft):
            raise ValueError(
                f"HybridModel.spacecraft: expected a Spacecraft, found {type(spacecraft).__name__}"
            )
        if attitude not in ("quaternion", "angles"):
            raise ValueError(
                f"HybridModel.attitude: expected 'quaternion' or 'angles', found {attitude!r}"
            )
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
            raise ValueError(f"HybridModel.dt: expected a positive time step [s], found {dt!r}")
        self.spacecraft = spacecraft
        self.geometric_stiffening = bool(geometric_stiffening)
        self.attitude = attitude
        self.dt = float(dt)
        inv: Invariants = compute_invariants(spacecraft, n_quad)
        self.inv = inv
        N = inv.n_elastic
        self.n_elastic = N
        na = 4 if attitude == "quaternion" else 3
        self._na = na
        self.nx = 3 + na + 6 + 2 * N
        o = 3 + na
        self.sl_R = slice(0, 3)
        self.sl_att = slice(3, o)
        self.sl_V = slice(o, o + 3)
        self.sl_omega = slice(o + 3, o + 6)
        self.sl_eta = slice(o + 6, o + 6 + N)
        self.sl_eta_dot = slice(o + 6 + N, o + 6 + 2 * N)
        self.sl_dyn = slice(o, self.nx)        # the dynamic part [V, omega, eta, eta_dot]
        self._setup_hot_path()
        self._force_stations = tuple((int(k), float(s)) for k, s in force_stations)
        self._setup_force_stations()
        self._linear_cache: dict = {}

    # ------------------------------------------------------------------ state helpers
    def state(self, omega=(0.0, 0.0, 0.0), eta=None, eta_dot=None, V=(0.0, 0.0, 0.0),
              R=(0.0, 0.0, 0.0), attitude=None) -> np.ndarray:
        """Pack a state vector. ``attitude``: quaternion [q0, q1, q2, q3] (normalised here) or
        2-1-3 angles [rad], by the model's attitude kind; identity when omitted."""
        N = self.n_elastic
        x = np.zeros(self.nx)
        x[self.sl_R] = self._vec("R", R, 3)
        if attitude is None:
            att = np.array([1.0, 0.0, 0.0, 0.0]) if self._na == 4 else np.zeros(3)
        else:
            att = self._vec("attitude", attitude, self._na)
            if self._na == 4:
                n = np.linalg.norm(att)
                if n < 1e-12:
                    raise ValueError(f"HybridModel.state attitude: expected a non-zero quaternion, found {attitude!r}")
                att = att / n
        x[self.sl_att] = att
        x[self.sl_V] = self._vec("V", V, 3)
        x[self.sl_omega] = self._vec("omega", omega, 3)
        x[self.sl_eta] = np.zeros(N) if eta is None else self._vec("eta", eta, N)
        x[self.sl_eta_dot] = np.zeros(N) if eta_dot is None else self._vec("eta_dot", eta_dot, N)
        return x

    @staticmethod
    def _vec(name: str, v, n: int) -> np.ndarray:
        a = np.asarray(v, dtype=float).reshape(-1) if np.ndim(v) else np.asarray([v], dtype=float)
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            raise ValueError(f"HybridModel.state {name}: expected {n} finite numbers, found {v!r}")
        return a

    def unpack(self, x: np.ndarray) -> State:
        """Named views ``.R .attitude .V .omega .eta .eta_dot`` of a state or a batch."""
        x = self._check_x(x)
        return State(x[..., self.sl_R], x[..., self.sl_att], x[..., self.sl_V],
                     x[..., self.sl_omega], x[..., self.sl_eta], x[..., self.sl_eta_dot])

    def _check_x(self, x, any_batch: bool = False) -> np.ndarray:
        x = np.asarray(x)
        if (x.ndim < 1 or (x.ndim > 2 and not any_batch)) or x.shape[-1] != self.nx:
            raise ValueError(
                f"HybridModel state: expected shape ({self.nx},) or (B, {self.nx}), found {x.shape}"
            )
        return x

    def _check_input(self, name: str, u, batch: int, width: int = 3) -> np.ndarray:
        if u is None:
            return np.zeros((batch, width))
        u = np.asarray(u)
        if u.ndim == 1 and u.shape == (width,):
            u = np.broadcast_to(u, (batch, width))
        if u.shape != (batch, width):
            raise ValueError(
                f"HybridModel {name}: expected shape ({width},) or ({batch}, {width}), found {u.shape}"
            )
        return u

    # ------------------------------------------------------------------ equations of motion
    def _setup_hot_path(self) -> None:
        """Constant matrices that turn the equations into a few 2-D matmuls per batch.

        The generic invariants w (3 x N x N) and J2 (N x N x 3 x 3) of :mod:`.invariants` have an
        exact low-rank structure for beams whose two bending directions share the mode shapes
        (here always): with [a; b] the e2/e3 coordinates of appendage k and M1 its 1-D modal mass,

            sum_i w_i eta_i       = e1 (x) gamma,   gamma = [-M1 b; M1 a]
            sum_ij J2_ij eta_i eta_j = (s_aa + s_bb) I - s_aa e2 e2^T - s_bb e3 e3^T
                                    - s_ab (e2 e3^T + e3 e2^T),
            s_aa = a^T M1 a,  s_bb = b^T M1 b,  s_ab = a^T M1 b.

        The model uses these forms; tests check them against the generic invariants.
        """
        inv = self.inv
        N = inv.n_elastic
        self._m = inv.mass
        self._c0 = inv.c0
        self._J0f = inv.J0.reshape(9)
        self._P = inv.P.copy()                                   # (3, N)
        self._MeeInv = np.linalg.inv(inv.Mee) if N else np.zeros((0, 0))
        self._MeeInvT = self._MeeInv.T.copy()
        self._idx = inv.app_of_coord
        apps = self.spacecraft.appendages
        swap = np.zeros((N, N))
        sgn = np.zeros(N)
        E1c = np.zeros((3, N))
        Ja = np.zeros((N, 9))
        Jb = np.zeros((N, 9))
        Ee = np.zeros((N, 9))
        I3 = np.eye(3)
        for k, ap in enumerate(apps):
            o, n = int(inv.offsets[k]), ap.n_modes
            ia, ib = np.arange(o, o + n), np.arange(o + n, o + 2 * n)
            swap[ia, ib] = 1.0
            swap[ib, ia] = 1.0
            sgn[ia], sgn[ib] = -1.0, 1.0
            e1, e2, e3 = inv.axes[k], inv.bend2[k], inv.bend3[k]
            E1c[:, o:o + 2 * n] = e1[:, None]
            Ja[ia] = (I3 - np.outer(e2, e2)).ravel()
            Ja[ib] = (I3 - np.outer(e3, e3)).ravel()
            Jb[o:o + 2 * n] = (-0.5 * (np.outer(e2, e3) + np.outer(e3, e2))).ravel()
            Ee[o:o + 2 * n] = np.outer(e1, e1).ravel()
        self._Ja, self._Jb, self._sgn, self._E1c = Ja, Jb, sgn, E1c
        Mee = inv.Mee
        MeeS = Mee @ swap                                        # eta @ MeeS = (M eta) swapped
        J1r = inv.J1.reshape(N, 9)
        # one matmul gives every linear function of eta used on the hot path:
        #   [c - c0 (3) | J1 eta (9) | M eta (N) | (M eta)_swapped (N) | G1 eta (N) | G2 eta (N) | eta swapped (N)]
        self._eta_lin = np.hstack([inv.P.T, J1r, Mee, MeeS, inv.G1, inv.G2, swap])
        #   eta_dot @ [P (3) | h (3) | J1 (9) | M eta_dot swapped (N) | eta_dot swapped (N)]
        self._ed_lin = np.hstack([inv.P.T, inv.h.T, J1r, MeeS, swap])
        # (omega (x) omega) @ [1/2 J1 (N) | Ja (N) | Jb (N)]: centrifugal coefficients
        self._ww_lin = np.hstack([0.5 * J1r.T, Ja.T, Jb.T])
        # omega @ [e1 per coordinate (N) | e1_k (n_app) | r_k (n_app)]
        self._w_lin = np.hstack([E1c, inv.axes.T, inv.roots.T])
        self._e1r = np.einsum("ka,ka->k", inv.axes, inv.roots)
        self._KC = np.vstack([inv.K.T, inv.C.T])                 # [eta, eta_dot] @ _KC = K eta + C eta_dot
        # Schur complement S = Mrr - Mre Mee^-1 Mer', with Mre = R0 + [0; E1c diag(gamma)] ...
        R0 = np.vstack([inv.P, inv.h])                           # (6, N)
        Mi = self._MeeInv
        S0 = np.zeros((6, 6))
        S0[:3, :3] = inv.mass * I3
        self._S0f = (S0 - R0 @ Mi @ R0.T).ravel()                # constant part of S
        MiR0T = Mi @ R0.T                                        # (N, 6)
        T1 = np.zeros((N, 6, 6))                                 # gamma @ T1: R0 Mi R1^T + R1 Mi R0^T
        for j in range(N):
            blk = np.outer(MiR0T[j], E1c[:, j])                  # (6, 3): [r, b]
            T1[j, :, 3:] += blk
            T1[j, 3:, :] += blk.T
        self._T1 = T1.reshape(N, 36)
        Tk = np.zeros((N, 6, 6))                                 # ((gamma Mi) * gamma) @ Tk: R1 Mi R1^T
        Tk[:, 3:, 3:] = Ee.reshape(N, 3, 3)
        self._Tk = Tk.reshape(N, 36)
        A0 = (np.hstack([inv.axes, np.cross(inv.roots, inv.axes)]) if len(apps) else np.zeros((0, 6)))
        A0c = A0[self._idx] if N else np.zeros((0, 6))           # alpha0 = A0c . [V_dot, omega_dot] + ...
        self._A0cT = A0c.T.copy()
        self._T3 = (R0.T[:, :, None] * A0c[:, None, :]).reshape(N, 36)        # stiffening, R0 part
        T4 = np.zeros((N, 6, 6))
        T4[:, 3:, :] = E1c.T[:, :, None] * A0c[:, None, :]
        self._T4 = T4.reshape(N, 36)                                           # stiffening, R1 part
        self._R0T = R0.T.copy()
        self._E1cT = E1c.T.copy()

    def _mass_terms(self, eta):
        """c(eta) (Eq. 14a), J(eta) (Eq. 14b, second order kept) and G(eta) = h + sum_i w_i eta_i,
        for a batch ``(B, N)`` (diagnostics; the hot path uses the same structured forms)."""
        B, N = eta.shape
        el = eta @ self._eta_lin
        c = self._c0 + el[:, 0:3]
        eM, eMs = el[:, 12:12 + N], el[:, 12 + N:12 + 2 * N]
        es = el[:, 12 + 4 * N:12 + 5 * N]
        J = (self._J0f + el[:, 3:12] + (eta * eM) @ self._Ja + (es * eM) @ self._Jb).reshape(B, 3, 3)
        gamma = self._sgn * eMs
        G = self.inv.h[None] + self._E1c[None] * gamma[:, None, :]
        return c, G, J

    def accelerations(self, V, omega, eta, eta_dot, F, M, Q):
        """Solve Eqs. (15a–c) for (V_dot, omega_dot, eta_ddot); every argument is (B, ·).

        Hot path: every product is a 2-D matmul with a constant matrix or an elementwise
        operation on (B, ·) arrays, so the cost per state falls with the batch size; the only
        per-state linear algebra is one batched 6x6 solve (the Schur complement)."""
        B, N = eta.shape
        m = self._m
        # ---- linear functions of the state (three matmuls) ----
        el = eta @ self._eta_lin
        dl = eta_dot @ self._ed_lin
        wl = omega @ self._w_lin
        c = self._c0 + el[:, 0:3]                                    # Eq. (14a): c0 + P eta
        eM, eMs = el[:, 12:12 + N], el[:, 12 + N:12 + 2 * N]         # M eta, (M eta) swapped
        g1, g2 = el[:, 12 + 2 * N:12 + 3 * N], el[:, 12 + 3 * N:12 + 4 * N]
        es = el[:, 12 + 4 * N:12 + 5 * N]
        Ped, hed = dl[:, 0:3], dl[:, 3:6]                            # P eta_dot, h eta_dot
        edMs, eds = dl[:, 15:15 + N], dl[:, 15 + N:15 + 2 * N]
        we1c = wl[:, :N]                                             # omega . e1 per coordinate
        gamma = self._sgn * eMs                                      # G(eta) = h + e1 (x) gamma
        gdot = self._sgn * edMs
        # J(eta), Eq. (14b) with the second-order terms; J_dot
        Jf = self._J0f + el[:, 3:12] + (eta * eM) @ self._Ja + (es * eM) @ self._Jb
        Jdf = dl[:, 6:15] + 2.0 * ((eta_dot * eM) @ self._Ja + (eds * eM) @ self._Jb)
        Jw = _matvec3(Jf, omega)
        Jdw = _matvec3(Jdf, omega)
        Ged = hed + (gamma * eta_dot) @ self._E1cT                   # G(eta) eta_dot
        w_x_c = _cross(omega, c)
        c_x_V = _cross(c, V)
        V_x_w = _cross(V, omega)
        p = m * V + w_x_c + Ped                                      # dT/dV
        H = c_x_V + Jw + Ged                                         # dT/domega (about O)
        # (15a): m V_dot - c~ omega_dot + P eta_ddot = F - omega x (P eta_dot) - omega x p
        fV = F - _cross(omega, Ped + p)
        # (15b): c~ V_dot + J omega_dot + G eta_ddot = M - (P eta_dot) x V - J_dot omega
        #                                              - omega x H - V x p
        fw = M + _cross(V, Ped - p) - Jdw - _cross(omega, H)
        # (15c): P^T V_dot + G^T omega_dot + Mee eta_ddot = Q - 2 (sum_i w_ij eta_dot_i).omega
        #        + p_j.(V x omega) + dT/deta_j(centrifugal: 1/2 omega^T dJ/deta_j omega)
        #        - K eta - C eta_dot - K_g eta
        # (dT/deta carries the softening -rho w~^2 (r + u) of Eq. 15c; the Coriolis term
        #  -2 rho v~^T omega of Eq. 15c is the w-term)
        ww = (omega[:, :, None] * omega[:, None, :]).reshape(B, 9) @ self._ww_lin
        cen = ww[:, :N] + ww[:, N:2 * N] * eM + ww[:, 2 * N:] * eMs
        fe = (Q - 2.0 * we1c * gdot + V_x_w @ self._P + cen
              - np.concatenate([eta, eta_dot], 1) @ self._KC)
        # Schur complement S = Mrr - Mre Mee^-1 Mer' (flattened 6x6), Mre = [P; G(eta)]
        cf = (c @ _SKEW)                                              # c~ flattened
        gM = gamma @ self._MeeInv
        Sf = (self._S0f - gamma @ self._T1 - (gM * gamma) @ self._Tk
              + np.concatenate([np.zeros((B, 3), dtype=cf.dtype), -cf[:, 0:3], np.zeros((B, 3), dtype=cf.dtype),
                                -cf[:, 3:6], np.zeros((B, 3), dtype=cf.dtype), -cf[:, 6:9],
                                cf[:, 0:3], Jf[:, 0:3], cf[:, 3:6], Jf[:, 3:6], cf[:, 6:9], Jf[:, 6:9]], 1))
        if self.geometric_stiffening and N:
            # Eq. (28)-(29), (34) generalised (DESIGN §1.2): K_g = -alpha0 G1 - alpha1 G2 per
            # appendage, alpha0 = e1.(V_dot + omega x V + omega_dot x r_k + omega x (omega x r_k)),
            # alpha1 = (omega.e1)^2 - |omega|^2.  The V_dot, omega_dot part of alpha0 belongs to
            # the (now non-symmetric) mass matrix: Mer' = Mer - (G1 eta) (x) A0.
            na = len(self._e1r)
            we1 = wl[:, N:N + na]
            wr = wl[:, N + na:]
            wsq = omega[:, 0:1] ** 2 + omega[:, 1:2] ** 2 + omega[:, 2:3] ** 2
            alpha1 = we1 * we1 - wsq
            alpha0 = -(V_x_w @ self.inv.axes.T) + we1 * wr - wsq * self._e1r
            idx = self._idx
            fe = fe + alpha0[:, idx] * g1 + alpha1[:, idx] * g2
            y1 = g1 @ self._MeeInvT
            Sf = Sf + y1 @ self._T3 + (gamma * y1) @ self._T4
        y = fe @ self._MeeInvT                                        # Mee^-1 f_e
        fr = np.concatenate([fV, fw], 1) - y @ self._R0T
        fr[:, 3:] -= (gamma * y) @ self._E1cT
        ar = _solve(Sf.reshape(B, 6, 6), fr)
        # eta_ddot = Mee^-1 (f_e - Mer' a_r)
        Mer_a = ar @ self._R0T.T + gamma * (ar[:, 3:] @ self._E1c)
        edd = y - Mer_a @ self._MeeInvT
        if self.geometric_stiffening and N:
            edd = edd + y1 * (ar @ self._A0cT)
        return ar[:, :3], ar[:, 3:], edd

    def _kinematics(self, att, V, omega):
        """Eq. (17a–b): R_dot = C_bi V and the attitude rate."""
        if self._na == 4:
            B = att.shape[0]
            Cbi = ((att[:, :, None] * att[:, None, :]).reshape(B, 16) @ _QQ).reshape(B, 3, 3)
            return (Cbi @ V[:, :, None])[:, :, 0], rot.quat_rate(att, omega)
        Cbi = rot.angles_to_matrix(att)
        return (Cbi @ V[:, :, None])[:, :, 0], rot.angles_rate(att, omega)

    def rhs(self, x, torque=None, force=None, point_forces=None) -> np.ndarray:
        """State derivative. ``torque``/``force``: body-axis hub torque [N m] / force [N] at O,
        ``(3,)`` or ``(B, 3)``; ``point_forces``: ``(n, 3)`` or ``(B, n, 3)`` body-axis forces [N] at
        the model's ``force_stations``."""
        x = self._check_x(x)
        single = x.ndim == 1
        X = x[None] if single else x
        B = X.shape[0]
        tq = self._check_input("torque", torque, B)
        F = self._check_input("force", force, B)
        V, w = X[:, self.sl_V], X[:, self.sl_omega]
        eta, ed = X[:, self.sl_eta], X[:, self.sl_eta_dot]
        if point_forces is not None:
            F, tq, Q = self._point_force_terms(eta, F, tq, point_forces, B)
        else:
            Q = np.zeros_like(eta)
        Vd, wd, edd = self.accelerations(V, w, eta, ed, F, tq, Q)
        Rd, attd = self._kinematics(X[:, self.sl_att], V, w)
        out = np.concatenate([Rd, attd, Vd, wd, ed, edd], axis=1)
        return out[0] if single else out

    # ------------------------------------------------------------------ integration
    def integrator(self, dt: float | None = None):
        """The cached fixed-step exponential RK4 integrator for step ``dt`` [s] (see
        :mod:`flexsat_gym.dynamics.integrators`)."""
        from .integrators import ExponentialRK4

        h = self.dt if dt is None else float(dt)
        key = ("etdrk4", h)
        if key not in self._linear_cache:
            if not (np.isfinite(h) and h > 0):
                raise ValueError(f"HybridModel.step dt: expected a positive time step [s], found {dt!r}")
            self._linear_cache[key] = ExponentialRK4(self, h)
        return self._linear_cache[key]

    def step(self, x, torque=None, dt: float | None = None, force=None) -> np.ndarray:
        """Advance ``(nx,)`` or ``(B, nx)`` states by one control step ``dt`` (default
        ``self.dt``) with the inputs held: one ETDRK4 step ("rk4").  No finiteness check here:
        callers on the hot path test ``np.isfinite`` themselves (see ``check_finite``)."""
        return self.integrator(dt).step(x, torque, force)

    def simulate(self, x0, t, torque=None, method: str = "rk4", dt: float | None = None, **kw):
        """Integrate and sample at times ``t``; see :func:`integrators.simulate`."""
        from .integrators import simulate

        return simulate(self, x0, t, torque=torque, method=method, dt=dt, **kw)

    # ------------------------------------------------------------------ point forces (Eq. 21)
    def _setup_force_stations(self) -> None:
        apps = self.spacecraft.appendages
        from .modes import cantilever_shapes

        rs, phis = [], []
        for i, (k, s) in enumerate(self._force_stations):
            if not 0 <= k < len(apps):
                raise ValueError(f"HybridModel.force_stations[{i}]: expected an appendage index in "
                                 f"[0, {len(apps)}), found {k}")
            a = apps[k]
            if not 0.0 <= s <= a.length:
                raise ValueError(f"HybridModel.force_stations[{i}]: expected s in [0, {a.length}] m, found {s}")
            phi = cantilever_shapes(a.n_modes, a.length, np.array([s]))[0][0]
            ph = np.zeros((3, self.n_elastic))
            o, n = self.inv.offsets[k], a.n_modes
            ph[:, o:o + n] = a.bending_axis[:, None] * phi[None]
            ph[:, o + n:o + 2 * n] = a.second_bending_axis[:, None] * phi[None]
            rs.append(a.root + s * a.axis)
            phis.append(ph)
        self._fs_r = np.array(rs).reshape(-1, 3)
        self._fs_phi = np.array(phis).reshape(-1, 3, self.n_elastic)

    def _point_force_terms(self, eta, F, tq, pf, B):
        n = len(self._force_stations)
        pf = np.asarray(pf)
        if pf.shape == (n, 3):
            pf = np.broadcast_to(pf, (B, n, 3))
        if pf.shape != (B, n, 3):
            raise ValueError(f"HybridModel point_forces: expected shape ({n}, 3) or ({B}, {n}, 3), "
                             f"found {pf.shape}")
        # Eq. (21a-c): resultant force, torque about O (deformed lever arm r_i + u_i, which keeps
        # the momentum balance exact; the paper drops u_i as second order), modal forces.
        u = np.einsum("iaj,bj->bia", self._fs_phi, eta)
        lever = self._fs_r[None] + u
        F = F + pf.sum(axis=1)
        tq = tq + _cross(lever, pf).sum(axis=1)
        Q = np.einsum("iaj,bia->bj", self._fs_phi, pf)
        return F, tq, Q

    # ------------------------------------------------------------------ diagnostics
    def body_to_inertial(self, x) -> np.ndarray:
        """3x3 rotation matrix (B x 3 x 3 for a batch): v_inertial = C @ v_body."""
        att = self._check_x(x, any_batch=True)[..., self.sl_att]
        if self._na == 4:
            q = att / np.linalg.norm(att, axis=-1, keepdims=True)
            return rot.quat_to_matrix(q)
        return rot.angles_to_matrix(att)

    def quaternion(self, x) -> np.ndarray:
        """Body-to-inertial unit quaternion of the state (converted from angles if needed)."""
        att = self._check_x(x, any_batch=True)[..., self.sl_att]
        if self._na == 4:
            return att / np.linalg.norm(att, axis=-1, keepdims=True)
        return rot.matrix_to_quat(rot.angles_to_matrix(att))

    def momenta(self, x):
        """Body-axis momenta (p, H about O, pi) of Eq. (13); any leading batch dimensions."""
        x = self._check_x(x, any_batch=True)
        X = x.reshape(-1, self.nx)
        V, w = X[:, self.sl_V], X[:, self.sl_omega]
        eta, ed = X[:, self.sl_eta], X[:, self.sl_eta_dot]
        c, G, J = self._mass_terms(eta)
        p = self._m * V + _cross(w, c) + ed @ self._P.T
        H = _cross(c, V) + (J @ w[:, :, None])[:, :, 0] + (G @ ed[:, :, None])[:, :, 0]
        pi = V @ self._P + (w[:, None, :] @ G)[:, 0, :] + ed @ self.inv.Mee
        lead = x.shape[:-1]
        return p.reshape(lead + (3,)), H.reshape(lead + (3,)), pi.reshape(lead + (self.n_elastic,))

    def linear_momentum(self, x) -> np.ndarray:
        """Total linear momentum, inertial components [kg m/s]."""
        p, _, _ = self.momenta(x)
        return (self.body_to_inertial(x) @ p[..., None])[..., 0]

    def angular_momentum(self, x) -> np.ndarray:
        """Total angular momentum about the inertial origin, inertial components [kg m²/s]."""
        x = self._check_x(x, any_batch=True)
        p, H, _ = self.momenta(x)
        C = self.body_to_inertial(x)
        p_i = (C @ p[..., None])[..., 0]
        H_i = (C @ H[..., None])[..., 0]
        return np.cross(x[..., self.sl_R], p_i) + H_i

    def kinetic_energy(self, x) -> np.ndarray:
        """Kinetic energy T = 1/2 (V.p + omega.H + eta_dot.pi) of Eq. (13) [J]."""
        x = self._check_x(x, any_batch=True)
        p, H, pi = self.momenta(x)
        return 0.5 * (np.sum(x[..., self.sl_V] * p, -1) + np.sum(x[..., self.sl_omega] * H, -1)
                      + np.sum(x[..., self.sl_eta_dot] * pi, -1))

    def strain_energy(self, x) -> np.ndarray:
        """Bending strain energy 1/2 eta^T K eta [J] (Eq. 28 without the axial-load term)."""
        eta = self._check_x(x, any_batch=True)[..., self.sl_eta]
        return 0.5 * np.sum(eta * (eta @ self.inv.K), -1)

    def energy(self, x) -> np.ndarray:
        """Kinetic + bending strain energy [J]; conserved in torque-free motion without damping
        and without geometric stiffening."""
        return self.kinetic_energy(x) + self.strain_energy(x)

    def _app(self, appendage: int):
        apps = self.spacecraft.appendages
        if not isinstance(appendage, (int, np.integer)) or not 0 <= appendage < len(apps):
            raise ValueError(f"appendage: expected an index in [0, {len(apps)}), found {appendage!r}")
        return apps[appendage], int(self.inv.offsets[appendage])

    def deflection(self, x, appendage: int, stations) -> np.ndarray:
        """Elastic deflection (along e2, along e3) [m] at stations s [m]: shape (..., n_s, 2)."""
        from .modes import cantilever_shapes

        a, o = self._app(appendage)
        s = np.atleast_1d(np.asarray(stations, dtype=float))
        phi = cantilever_shapes(a.n_modes, a.length, s)[0]
        eta = self._check_x(x, any_batch=True)[..., self.sl_eta]
        n = a.n_modes
        return np.stack([eta[..., o:o + n] @ phi.T, eta[..., o + n:o + 2 * n] @ phi.T], axis=-1)

    def tip_deflection(self, x, appendage: int = 0) -> np.ndarray:
        """Tip deflection (along bending_axis, along axis x bending_axis) [m]; shape (..., 2)."""
        a, _ = self._app(appendage)
        return self.deflection(x, appendage, [a.length])[..., 0, :]

    def strain(self, x, appendage: int, stations) -> np.ndarray:
        """Surface bending strain -c u''(s) [m/m] at stations s for both directions: (..., n_s, 2)."""
        from .modes import cantilever_shapes

        a, o = self._app(appendage)
        s = np.atleast_1d(np.asarray(stations, dtype=float))
        dd = cantilever_shapes(a.n_modes, a.length, s)[2]
        eta = self._check_x(x, any_batch=True)[..., self.sl_eta]
        n = a.n_modes
        c2, c3 = a.neutral_axis_distance
        return np.stack([-c2 * (eta[..., o:o + n] @ dd.T), -c3 * (eta[..., o + n:o + 2 * n] @ dd.T)], axis=-1)

    # ------------------------------------------------------------------ linearisation
    @property
    def n_lin(self) -> int:
        """Size of the linearised state [R, attitude error, V, omega, eta, eta_dot]."""
        return 12 + 2 * self.n_elastic

    def linearize(self, x, torque=None):
        """Continuous-time state equations  d(dx)/dt = A dx + B du  about ``(x, torque)``.

        State ``dx = [dR (3), e (3), dV, domega, deta, deta_dot]`` where the attitude error ``e``
        [rad] is the body-frame small rotation with ``q = q_ref ⊗ [1, e/2]`` (the same for both
        attitude kinds); input: body torque [N m].  The dynamic rows (V, omega, eta, eta_dot) are
        differentiated by the complex-step method (exact to rounding: no subtractive error);
        the kinematic rows are analytic:  dR_dot = C dV - C V~ e,  e_dot = domega - omega~ e.
        """
        x = np.asarray(self._check_x(x), dtype=float)
        if x.ndim != 1:
            raise ValueError(f"linearize: expected one state of shape ({self.nx},), found {x.shape}")
        tq = self._check_input("torque", torque, 1)[0].astype(float)
        nd = 6 + 2 * self.n_elastic
        dyn = x[self.sl_dyn]
        h = 1e-30
        # perturb each dynamic variable and each torque component along the imaginary axis
        Z = np.tile(dyn.astype(complex), (nd + 3, 1))
        Z[np.arange(nd), np.arange(nd)] += 1j * h
        T = np.tile(tq.astype(complex), (nd + 3, 1))
        T[nd + np.arange(3), np.arange(3)] += 1j * h
        fd = self._dyn_rhs(Z, T)
        J = (fd.imag / h).T                               # (nd, nd + 3)
        n = self.n_lin
        A = np.zeros((n, n))
        Bm = np.zeros((n, 3))
        A[6:, 6:] = J[:, :nd]
        Bm[6:, :] = J[:, nd:]
        C = self.body_to_inertial(x)
        V, w = x[self.sl_V], x[self.sl_omega]
        A[0:3, 6:9] = C
        A[0:3, 3:6] = -C @ _skew(V)
        A[3:6, 9:12] = np.eye(3)
        A[3:6, 3:6] = -_skew(w)
        return A, Bm

    def _dyn_rhs(self, dyn, torque):
        """d/dt of [V, omega, eta, eta_dot] for a batch of dynamic parts (complex-safe)."""
        N = self.n_elastic
        V, w = dyn[:, 0:3], dyn[:, 3:6]
        eta, ed = dyn[:, 6:6 + N], dyn[:, 6 + N:]
        F = np.zeros_like(V)
        Vd, wd, edd = self.accelerations(V, w, eta, ed, F, torque, np.zeros_like(eta))
        return np.concatenate([Vd, wd, ed, edd], axis=1)

    def linear_part(self) -> np.ndarray:
        """The constant linear part L (nx x nx) at rest: Jacobian of the dynamic rows w.r.t. the
        dynamic variables at V = omega = eta = eta_dot = 0 (kinematic rows/columns zero).  It holds
        the free-free elastic modes with hub coupling and damping, and is what the exponential
        integrator propagates exactly."""
        if "L" not in self._linear_cache:
            A, _ = self.linearize(self.state())
            L = np.zeros((self.nx, self.nx))
            o = self.sl_dyn.start
            L[o:, o:] = A[6:, 6:]
            self._linear_cache["L"] = L
        return self._linear_cache["L"]

    def natural_frequencies(self, x=None, torque=None, elastic_only: bool = False) -> np.ndarray:
        """Natural frequencies [rad/s] of the linearised system about ``x`` (rest by default):
        the positive imaginary parts of the eigenvalues of A, ascending, rigid-body zeros dropped.
        ``elastic_only`` uses the (eta, eta_dot) block: the elastic motion with the rigid motion
        held at its reference (prescribed)."""
        x = self.state() if x is None else x
        A, _ = self.linearize(x, torque)
        if elastic_only:
            N = self.n_elastic
            A = A[12:, 12:]
        ev = np.linalg.eigvals(A)
        f = np.sort(np.abs(ev.imag[ev.imag > 1e-9]))
        return f


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
