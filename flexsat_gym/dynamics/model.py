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

Equations (Eqs. 13–17; docs/physics.md § 2), with nu = [V, omega, eta_dot] and the momenta of the discretised
kinetic energy (Eq. 13)::

    p  = m V + omega x c + P eta_dot                              (linear momentum, body axes)
    H  = c x V + J omega + G(eta) eta_dot,  G = h + sum_i w_i eta_i  (angular momentum about O)
    pi = P^T V + G^T omega + Mee eta_dot

    p_dot + omega x p = F                                         (15a)
    H_dot + omega x H + V x p = M                                 (15b)
    pi_dot - dT/deta + (K + K_g) eta + C eta_dot = Q              (15c)
    R_dot = C_bi V,  attitude_dot = f(attitude, omega),  eta_dot  (17a–c)

written as ``M(eta) nu_dot = f(state, inputs)``.  ``M`` is the kinetic-energy Hessian plus the
acceleration part of the geometric stiffening (which makes it non-symmetric, Eqs. 28–34).  The
equations are written out plainly in :mod:`.equations` (the test oracle, also what the
complex-step linearisation differentiates); the hot path (:meth:`HybridModel.rhs`, every
integrator step) is the compiled kernel of :mod:`.kernels`, which solves them through the 6x6
Schur complement onto the rigid accelerations (``Mee`` is constant).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import equations as eq
from . import kernels
from . import rotations as rot
from .invariants import Invariants, compute_invariants
from .params import Spacecraft

__all__ = ["HybridModel", "State", "DEFAULT_DT"]

#: The environments' control step [s].
DEFAULT_DT = 0.05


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
        self._packed = kernels.pack_model(self)       # constant arrays of the compiled kernels
        self._work = kernels.work_size(self)
        self._no_props = (np.zeros((1, self.nx - o, 2 * N)), np.zeros(1))
        self._q0 = np.zeros((1, N))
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
    def run_kernel(self, kind: int, X: np.ndarray, torque, force, Q, propagators=None) -> np.ndarray:
        """Run compiled kernel ``kind`` (:mod:`.kernels`) on states ``X`` (B, nx) with inputs
        (broadcast to (B, 3), (B, 3), (B, N); ``None`` = zero) and the propagators of an
        exponential step; batches of ``kernels.PARALLEL_MIN_BATCH`` or more use all cores."""
        B = X.shape[0]
        X = np.ascontiguousarray(X, dtype=np.float64)
        tq = np.ascontiguousarray(self._check_input("torque", torque, B), dtype=np.float64)
        F = np.ascontiguousarray(self._check_input("force", force, B), dtype=np.float64)
        Q = (self._zeros_q(B) if Q is None
             else np.ascontiguousarray(np.broadcast_to(Q, (B, self.n_elastic)), dtype=np.float64))
        props, pscal = self._no_props if propagators is None else propagators
        out = np.empty_like(X)
        d0, e0 = self.sl_dyn.start, self.sl_eta.start
        if B >= kernels.PARALLEL_MIN_BATCH:
            nb = kernels.parallel_blocks(B)
            kernels.run_parallel(kind, X, tq, F, Q, *self._packed, props, pscal, d0, e0, out,
                                 np.empty((nb, 9, self.nx)), np.empty((nb, self._work)),
                                 np.empty((nb, 18, self.n_elastic)))
        else:
            kernels.run(kind, X, tq, F, Q, *self._packed, props, pscal, d0, e0, out,
                        np.empty((9, self.nx)), np.empty(self._work), np.empty((18, self.n_elastic)))
        return out

    def _zeros_q(self, B: int) -> np.ndarray:
        if self._q0.shape[0] < B:
            self._q0 = np.zeros((B, self.n_elastic))
        return self._q0[:B]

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
        Q = None
        if point_forces is not None:
            F, tq, Q = self._point_force_terms(X[:, self.sl_eta], F, tq, point_forces, B)
        out = self.run_kernel(kernels.KIND_RHS, X, tq, F, Q)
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
        Fp, Mp, Q = eq.point_force_resultants(self._fs_phi, self._fs_r, eta, pf)   # Eq. (21a-c)
        return F + Fp, tq + Mp, Q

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
        c, J, G = eq.mass_properties(self.inv, eta)
        p = self.inv.mass * V + np.cross(w, c) + ed @ self.inv.P.T
        H = np.cross(c, V) + (J @ w[:, :, None])[:, :, 0] + (G @ ed[:, :, None])[:, :, 0]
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
        """d/dt of [V, omega, eta, eta_dot] for a batch of dynamic parts, from the readable
        equations (complex-safe, for the complex-step derivative)."""
        N = self.n_elastic
        V, w, eta, ed = dyn[:, 0:3], dyn[:, 3:6], dyn[:, 6:6 + N], dyn[:, 6 + N:]
        ar, edd = eq.generalized_accelerations(self.inv, V, w, eta, ed, np.zeros_like(V), torque,
                                               np.zeros_like(eta), self.geometric_stiffening)
        return np.concatenate([ar, ed, edd], axis=1)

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
