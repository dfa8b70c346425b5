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

#: Rows per pass through the hot path for large batches: blocks of this size keep every
#: temporary in the CPU cache (measured: ~30 % less CPU at batch 1024 than one pass).  A loop
#: over a handful of blocks, never over states.
HOT_PATH_CHUNK = 128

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
        """Constant matrices that turn Eqs. (15a–c) into a handful of 2-D matmuls per batch.

        The generic invariants w (3 x N x N) and J2 (N x N x 3 x 3) of :mod:`.invariants` have an
        exact low-rank structure for beams whose two bending directions share the mode shapes
        (here always): with [a; b] the e2/e3 coordinates of appendage k and M1 its 1-D modal mass,

            sum_i w_i eta_i          = e1 (x) gamma,   gamma = [-M1 b; M1 a]
            sum_ij J2_ij eta_i eta_j = (s_aa + s_bb) I - s_aa e2 e2^T - s_bb e3 e3^T
                                       - s_ab (e2 e3^T + e3 e2^T),
            s_aa = a^T M1 a,  s_bb = b^T M1 b,  s_ab = a^T M1 b.

        The hot path uses these forms; the tests check them against the generic invariants.
        Per evaluation: one matmul ``dyn @ _BL`` gives every quantity linear in the state, one
        elementwise product of two of its column blocks followed by one matmul gives every
        quadratic-in-eta quantity (J(eta), J_dot, the Schur complement's quadratic part, G eta_dot),
        and two outer-product matmuls give all cross products.
        """
        inv = self.inv
        N = inv.n_elastic
        I3 = np.eye(3)
        apps = self.spacecraft.appendages
        self._m = inv.mass
        self._c0 = inv.c0
        Mi = np.linalg.inv(inv.Mee) if N else np.zeros((0, 0))
        self._MeeInvT = Mi.T.copy()
        # ---- per-coordinate geometry ----
        swap = np.zeros((N, N))
        sgn = np.zeros(N)
        E1c = np.zeros((3, N))        # e1 of the coordinate's appendage
        Ja = np.zeros((N, 9))
        Jb = np.zeros((N, 9))
        Ee = np.zeros((N, 9))
        A1w = np.zeros((9, N))        # (omega (x) omega) @ A1w = alpha1 per coordinate
        A0w = np.zeros((9, N))        # ... = (omega.e1)(omega.r_k) - |omega|^2 (e1.r_k)
        A0c = np.zeros((N, 6))        # alpha0 acceleration part: A0c . [V_dot, omega_dot]
        for k, ap in enumerate(apps):
            o, n = int(inv.offsets[k]), ap.n_modes
            ia, ib, iab = np.arange(o, o + n), np.arange(o + n, o + 2 * n), slice(o, o + 2 * n)
            swap[ia, ib] = swap[ib, ia] = 1.0
            sgn[ia], sgn[ib] = -1.0, 1.0
            e1, e2, e3, rk = inv.axes[k], inv.bend2[k], inv.bend3[k], inv.roots[k]
            E1c[:, iab] = e1[:, None]
            Ja[ia] = (I3 - np.outer(e2, e2)).ravel()
            Ja[ib] = (I3 - np.outer(e3, e3)).ravel()
            Jb[iab] = (-0.5 * (np.outer(e2, e3) + np.outer(e3, e2))).ravel()
            Ee[iab] = np.outer(e1, e1).ravel()
            A1w[:, iab] = (np.outer(e1, e1) - I3).ravel()[:, None]
            A0w[:, iab] = (np.outer(e1, rk) - (e1 @ rk) * I3).ravel()[:, None]
            A0c[iab] = np.concatenate([e1, np.cross(rk, e1)])
        Mee = inv.Mee
        Gam = Mee @ swap * sgn[None, :]           # gamma = eta @ Gam
        J1r = inv.J1.reshape(N, 9)
        R0 = np.vstack([inv.P, inv.h])            # (6, N): Mre = R0 + [0; E1c diag(gamma)]
        stiff = self.geometric_stiffening and N > 0
        Y1 = inv.G1 @ Mi.T if stiff else np.zeros((N, N))     # y1 = Mee^-1 G1 eta = eta @ Y1
        # ---- placement of 3x3 blocks into the flattened 6x6 Schur complement S ----
        PJ = np.zeros((9, 36))                    # J -> S[3:, 3:]
        PC = np.zeros((9, 36))                    # c~ -> S[:3, 3:] = -c~, S[3:, :3] = c~
        for i in range(3):
            for j in range(3):
                PJ[3 * i + j, 6 * (3 + i) + 3 + j] = 1.0
                PC[3 * i + j, 6 * i + 3 + j] = -1.0
                PC[3 * i + j, 6 * (3 + i) + j] = 1.0
        SKP = _SKEW @ PC                          # c @ SKP -> c~ placed
        T1 = np.zeros((N, 6, 6))                  # gamma @ T1 = R0 Mi R1^T + R1 Mi R0^T
        MiR0T = Mi @ R0.T
        for j in range(N):
            blk = np.outer(MiR0T[j], E1c[:, j])
            T1[j, :, 3:] += blk
            T1[j, 3:, :] += blk.T
        Tk = np.zeros((N, 6, 6))                  # ((gamma Mi) * gamma) @ Tk = R1 Mi R1^T
        Tk[:, 3:, 3:] = Ee.reshape(N, 3, 3)
        T3 = R0.T[:, :, None] * A0c[:, None, :]   # y1 @ T3: stiffening, R0 part
        T4 = np.zeros((N, 6, 6))                  # (gamma * y1) @ T4: stiffening, R1 part
        T4[:, 3:, :] = E1c.T[:, :, None] * A0c[:, None, :]
        S0 = np.zeros((6, 6))
        S0[:3, :3] = inv.mass * I3
        self._S0f = (S0 - R0 @ Mi @ R0.T).ravel() + inv.c0 @ SKP + inv.J0.ravel() @ PJ
        # ---- the fused linear maps eta @ _BLe and eta_dot @ _BLd (unique columns only) ----
        def layout(blocks):
            cols, off = {}, 0
            for name, width in blocks:
                cols[name] = slice(off, off + width)
                off += width
            return cols, off

        ce, ne = layout([("c1", 3), ("J1e", 9), ("eta2", 2 * N), ("eM", N), ("eMs", N), ("gamma", N),
                         ("gM", N), ("y1", N), ("g1", N), ("g2", N), ("Slin", 36), ("Ke", N)])
        cd, nd_ = layout([("J1d", 9), ("Ped", 3), ("hed", 3), ("ed2", 2 * N), ("gdot", N), ("Cd", N)])
        BLe, BLd = np.zeros((N, ne)), np.zeros((N, nd_))
        BLe[:, ce["c1"]] = inv.P.T
        BLe[:, ce["J1e"]] = J1r
        BLe[:, ce["eta2"]] = np.hstack([np.eye(N), swap])           # [eta, eta swapped]
        BLe[:, ce["eM"]] = Mee
        BLe[:, ce["eMs"]] = Mee @ swap
        BLe[:, ce["gamma"]] = Gam
        BLe[:, ce["gM"]] = Gam @ Mi
        BLe[:, ce["y1"]] = Y1
        BLe[:, ce["g1"]] = inv.G1
        BLe[:, ce["g2"]] = inv.G2
        Slin = inv.P.T @ SKP + J1r @ PJ - Gam @ T1.reshape(N, 36)
        if stiff:
            Slin = Slin + Y1 @ T3.reshape(N, 36)
        BLe[:, ce["Slin"]] = Slin
        BLe[:, ce["Ke"]] = -inv.K.T
        BLd[:, cd["J1d"]] = J1r
        BLd[:, cd["Ped"]] = inv.P.T
        BLd[:, cd["hed"]] = inv.h.T
        BLd[:, cd["ed2"]] = np.hstack([np.eye(N), swap])            # [eta_dot, eta_dot swapped]
        BLd[:, cd["gdot"]] = Gam
        BLd[:, cd["Cd"]] = -inv.C.T
        self._BLe, self._BLd, self._ce, self._cd = BLe, BLd, ce, cd
        # [eta, eta_s, eta_dot, eta_dot_s] * eM (4N) @ _QA -> [J2 part (9) | J_dot part (9) | J2 part
        # placed in rows 3..5 of S (18)];  [gM, y1] * gamma (2N) @ _QB -> S rows 3..5 (18)
        PJl = PJ[:, 18:36]
        QA = np.zeros((4 * N, 36))
        QA[0:N, 0:9], QA[N:2 * N, 0:9] = Ja, Jb
        QA[2 * N:3 * N, 9:18], QA[3 * N:4 * N, 9:18] = 2.0 * Ja, 2.0 * Jb
        QA[0:N, 18:36], QA[N:2 * N, 18:36] = Ja @ PJl, Jb @ PJl
        QB = np.zeros((2 * N, 18))
        QB[0:N] = -Tk.reshape(N, 36)[:, 18:36]
        if stiff:
            QB[N:2 * N] = T4.reshape(N, 36)[:, 18:36]
        self._QA, self._QB = QA, QB
        self._J0f2 = np.concatenate([inv.J0.ravel(), np.zeros(9)])
        # centrifugal / stiffening coefficients from omega (x) omega
        self._WW = np.hstack([0.5 * J1r.T, Ja.T, Jb.T, A1w, A0w])          # (9, 5N)
        self._VP = np.hstack([inv.P, -E1c])                                # (V x omega) @ _VP
        # cross products: u = [V, omega, c] -> (u (x) u) @ _CR1 = [omega x c, c x V, V x omega]
        CR1 = np.zeros((81, 9))
        CR2 = np.zeros((54, 6))    # z = [V, omega], s = [s1, s2, H]: -> [-omega x s1, V x s2 - omega x H]
        for i in range(3):
            for j in range(3):
                for k in range(3):
                    e = _LC[k, i, j]
                    if e == 0.0:
                        continue
                    CR1[(3 + i) * 9 + 6 + j, k] += e
                    CR1[(6 + i) * 9 + j, 3 + k] += e
                    CR1[i * 9 + 3 + j, 6 + k] += e
                    CR2[(3 + i) * 9 + j, k] -= e
                    CR2[i * 9 + 3 + j, 3 + k] += e
                    CR2[(3 + i) * 9 + 6 + j, 3 + k] -= e
        self._CR1, self._CR2 = CR1, CR2
        self._R0T = R0.T.copy()
        self._E1cT = E1c.T.copy()
        self._RA = np.hstack([R0, np.vstack([np.zeros((3, N)), E1c]), A0c.T])   # a_r @ _RA
        self._stiff = stiff
        self._E1c, self._Ja, self._Jb = E1c, Ja, Jb

    def _mass_terms(self, eta):
        """c(eta) (Eq. 14a), J(eta) (Eq. 14b, second order kept) and G(eta) = h + sum_i w_i eta_i
        for a batch ``(B, N)``, from the same matrices as the hot path."""
        B, N = eta.shape
        ce = self._ce
        le = eta @ self._BLe
        c = self._c0 + le[:, ce["c1"]]
        pe = le[:, ce["eta2"]].reshape(B, 2, N) * le[:, None, ce["eM"]]
        J2 = pe.reshape(B, 2 * N) @ self._QA[:2 * N, 0:9]
        J = (self._J0f2[:9] + le[:, ce["J1e"]] + J2).reshape(B, 3, 3)
        G = self.inv.h[None] + self._E1c[None] * le[:, None, ce["gamma"]]
        return c, G, J

    def accelerations(self, X, F, M, Q):
        """Solve Eqs. (15a–c) for ``[V_dot, omega_dot] (B, 6)`` and ``eta_ddot (B, N)``.

        ``X``: states (B, nx) (only the dynamic part [V, omega, eta, eta_dot] is read);
        ``F``/``M`` body-axis force [N] / torque [N m] at O (B, 3); ``Q`` modal forces (B, N).
        Every product is a 2-D matmul with a constant matrix or an elementwise operation on
        (B, .) arrays; the only per-state linear algebra is one batched 6x6 solve (the Schur
        complement onto the rigid accelerations; Mee is constant)."""
        B = X.shape[0]
        N = self.n_elastic
        ce, cd = self._ce, self._cd
        m = self._m
        V, omega = X[:, self.sl_V], X[:, self.sl_omega]
        le = X[:, self.sl_eta] @ self._BLe                               # linear in eta
        ld = X[:, self.sl_eta_dot] @ self._BLd                           # linear in eta_dot
        eM, gamma = le[:, ce["eM"]], le[:, ce["gamma"]]
        # quadratic terms: J(eta) (Eq. 14b, second order kept), J_dot, and S's quadratic part
        pe = le[:, ce["eta2"]].reshape(B, 2, N) * eM[:, None, :]
        pd = ld[:, cd["ed2"]].reshape(B, 2, N) * eM[:, None, :]
        qa = pe.reshape(B, 2 * N) @ self._QA[:2 * N] + pd.reshape(B, 2 * N) @ self._QA[2 * N:]
        gy = le[:, ce["gM"].start:ce["y1"].stop].reshape(B, 2, N) * gamma[:, None, :]
        qb = gy.reshape(B, 2 * N) @ self._QB
        c = self._c0 + le[:, ce["c1"]]                                   # Eq. (14a): c0 + P eta
        Ped = ld[:, cd["Ped"]]                                           # P eta_dot
        JJ = self._J0f2 + np.concatenate([le[:, ce["J1e"]], ld[:, cd["J1d"]]], 1) + qa[:, 0:18]
        JwJdw = (JJ.reshape(B, 2, 3, 3) * omega[:, None, None, :]).sum(-1)
        u = np.concatenate([V, omega, c], axis=1)
        x_1 = (u[:, :, None] * u[:, None, :]).reshape(B, 81) @ self._CR1
        w_x_c, c_x_V, V_x_w = x_1[:, 0:3], x_1[:, 3:6], x_1[:, 6:9]
        mV = m * V
        p = mV + w_x_c + Ped                                             # dT/dV
        # dT/domega = c x V + J omega + G(eta) eta_dot  (angular momentum about O)
        H = (c_x_V + JwJdw[:, 0] + ld[:, cd["hed"]]
             + (gamma * X[:, self.sl_eta_dot]) @ self._E1cT)
        s3 = np.concatenate([Ped + p, -mV - w_x_c, H], axis=1)           # P eta_dot +- p, H
        # (15a): m V_dot - c~ omega_dot + P eta_ddot = F - omega x (P eta_dot + p)
        # (15b): c~ V_dot + J omega_dot + G eta_ddot = M + V x (P eta_dot - p) - J_dot omega - omega x H
        fr = (X[:, self.sl_V.start:self.sl_omega.stop, None] * s3[:, None, :]).reshape(B, 54) @ self._CR2
        fr[:, 0:3] += F
        fr[:, 3:6] += M - JwJdw[:, 1]
        # (15c): P^T V_dot + G^T omega_dot + Mee eta_ddot = Q - 2 (sum_i w_ij eta_dot_i).omega
        #        + p_j.(V x omega) + 1/2 omega^T dJ/deta_j omega - K eta - C eta_dot - K_g eta.
        # The omega-terms are dT/deta: the centrifugal softening -rho w~^2 (r + u) of Eq. (15c);
        # the w-term is its Coriolis term -2 rho v~^T omega.
        ww = (omega[:, :, None] * omega[:, None, :]).reshape(B, 9) @ self._WW
        vp = V_x_w @ self._VP
        fe = (Q + le[:, ce["Ke"]] + ld[:, cd["Cd"]]
              - 2.0 * (omega @ self._E1c) * ld[:, cd["gdot"]]
              + vp[:, 0:N] + ww[:, 0:N] + ww[:, N:2 * N] * eM + ww[:, 2 * N:3 * N] * le[:, ce["eMs"]])
        Sf = self._S0f + le[:, ce["Slin"]]
        Sf[:, 18:36] += qa[:, 18:36] + qb
        if self._stiff:
            # Eq. (28)-(29), (34) generalised (DESIGN §1.2): K_g = -alpha0 G1 - alpha1 G2 per
            # appendage, alpha0 = e1.(V_dot + omega x V + omega_dot x r_k + omega x (omega x r_k)),
            # alpha1 = (omega.e1)^2 - |omega|^2.  The V_dot, omega_dot part of alpha0 sits in the
            # (non-symmetric) mass matrix: Mer' = Mer - (G1 eta) (x) A0 (in _S0f, Slin, _QB, _RA).
            alpha0 = ww[:, 4 * N:5 * N] + vp[:, N:2 * N]
            fe = fe + alpha0 * le[:, ce["g1"]] + ww[:, 3 * N:4 * N] * le[:, ce["g2"]]
        y = fe @ self._MeeInvT                                           # Mee^-1 f_e
        fr -= y @ self._R0T
        fr[:, 3:6] -= (gamma * y) @ self._E1cT
        ar = _solve(Sf.reshape(B, 6, 6), fr)
        # eta_ddot = Mee^-1 (f_e - Mer' a_r)
        ma = ar @ self._RA
        edd = y - (ma[:, 0:N] + gamma * ma[:, N:2 * N]) @ self._MeeInvT
        if self._stiff:
            edd = edd + le[:, ce["y1"]] * ma[:, 2 * N:]
        return ar, edd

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
        if point_forces is not None:
            F, tq, Q = self._point_force_terms(X[:, self.sl_eta], F, tq, point_forces, B)
        else:
            Q = np.zeros((B, self.n_elastic), dtype=X.dtype)
        if B > 2 * HOT_PATH_CHUNK:   # blocks of rows keep the hot path's temporaries in cache
            ar = np.empty((B, 6), dtype=np.result_type(X, tq, F))
            edd = np.empty((B, self.n_elastic), dtype=ar.dtype)
            for a in range(0, B, HOT_PATH_CHUNK):
                b = slice(a, a + HOT_PATH_CHUNK)
                ar[b], edd[b] = self.accelerations(X[b], F[b], tq[b], Q[b])
        else:
            ar, edd = self.accelerations(X, F, tq, Q)
        Rd, attd = self._kinematics(X[:, self.sl_att], X[:, self.sl_V], X[:, self.sl_omega])
        out = np.concatenate([Rd, attd, ar, X[:, self.sl_eta_dot], edd], axis=1)
        return out[0] if single else out

    # ------------------------------------------------------------------ integration
    def integrator(self, dt: float | None = None, method: str = "rk4"):
        """The cached fixed-step exponential integrator (``"rk4"``: ETDRK4, ``"etd2"``: ETD2RK)
        for step ``dt`` [s]; see :mod:`flexsat_gym.dynamics.integrators`."""
        from .integrators import make_integrator

        h = self.dt if dt is None else dt
        if not (isinstance(h, (int, float, np.floating)) and np.isfinite(h) and h > 0):
            raise ValueError(f"HybridModel.step dt: expected a positive time step [s], found {dt!r}")
        key = (method, float(h))
        if key not in self._linear_cache:
            self._linear_cache[key] = make_integrator(self, float(h), method)
        return self._linear_cache[key]

    def step(self, x, torque=None, dt: float | None = None, force=None,
             method: str = "rk4") -> np.ndarray:
        """Advance ``(nx,)`` or ``(B, nx)`` states by one control step ``dt`` (default
        ``self.dt``) with the inputs held: one ETDRK4 step (``method="rk4"``, the default) or
        one ETD2RK step (``"etd2"``).  No finiteness check here: callers on the hot path test
        ``np.isfinite`` themselves (see ``integrators.check_finite``)."""
        return self.integrator(dt, method).step(x, torque, force)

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
        self._fs_phi = np.array(phis).reshape(len(phis), 3, self.n_elastic)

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
        p = self._m * V + _cross(w, c) + ed @ self.inv.P.T
        H = _cross(c, V) + (J @ w[:, :, None])[:, :, 0] + (G @ ed[:, :, None])[:, :, 0]
        pi = V @ self.inv.P + (w[:, None, :] @ G)[:, 0, :] + ed @ self.inv.Mee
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

    def modal_energy(self, eta, eta_dot) -> np.ndarray:
        """Energy of the elastic coordinates alone [J]: 1/2 eta_dot^T Mee eta_dot + 1/2 eta^T K eta
        (vibration measured relative to the hub); ``eta``, ``eta_dot`` of shape (..., N)."""
        eta, ed = np.asarray(eta), np.asarray(eta_dot)
        return 0.5 * (np.sum(ed * (ed @ self.inv.Mee), -1) + np.sum(eta * (eta @ self.inv.K), -1))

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
        X = np.zeros((dyn.shape[0], self.nx), dtype=dyn.dtype)
        X[:, self.sl_dyn] = dyn
        F = np.zeros_like(dyn[:, 0:3])
        ar, edd = self.accelerations(X, F, torque, np.zeros_like(dyn[:, 6:6 + N]))
        return np.concatenate([ar, dyn[:, 6 + N:], edd], axis=1)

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
            A = A[12:, 12:]
        ev = np.linalg.eigvals(A)
        f = np.sort(np.abs(ev.imag[ev.imag > 1e-9]))
        return f


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
