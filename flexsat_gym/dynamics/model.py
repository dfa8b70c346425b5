"""The hybrid equations of motion of a hub with elastic beam appendages (Meirovitch, Eqs. 11–37).

State layout: :mod:`.state` (one state ``(nx,)`` or a batch ``(B, nx)``; a single state is a
batch of one).  Diagnostics: :mod:`.diagnostics`; stepping and simulation: :mod:`.integrators`.

Equations (Eqs. 13–17; docs/physics.md § 2), with nu = [V, omega, eta_dot] and the momenta of the discretised
kinetic energy (Eq. 13)::

    p  = m V + omega x c + P eta_dot                              (linear momentum, body axes)
    H  = c x V + J omega + G(eta) eta_dot,  G = h + sum_i w_i eta_i  (angular momentum about O)
    pi = P^T V + G^T omega + Mee eta_dot

    p_dot + omega x p = F                                         (15a)
    H_dot + omega x H + V x p = M                                 (15b)
    pi_dot - dT/deta + (K + K_g) eta + C eta_dot = Q              (15c)
    R_dot = C_bi V,  attitude_dot = f(attitude, omega),  eta_dot  (17a–c)

With reaction wheels (``Spacecraft.wheels``; docs/physics.md § 2.4) the state ends with the
wheels' absolute axial momenta h, the hub torque M gains ``-A h_dot - omega x (A h)`` (15b') and
``h_dot = tau - friction`` (W1–W4).

written as ``M(eta) nu_dot = f(state, inputs)``.  ``M`` is the kinetic-energy Hessian plus the
acceleration part of the geometric stiffening (which makes it non-symmetric, Eqs. 28–34).  The
equations are written out plainly in :mod:`.equations` (the test oracle, also what the
complex-step linearisation differentiates); the hot path (:meth:`HybridModel.rhs`, every
integrator step) is the compiled kernel of :mod:`.kernels`, which solves them through the 6x6
Schur complement onto the rigid accelerations (``Mee`` is constant).
"""

from __future__ import annotations

import numpy as np

from . import equations as eq
from . import integrators, kernels
from .diagnostics import StateDiagnostics
from .invariants import Invariants, compute_invariants
from .modes import cantilever_shapes
from .params import CircularOrbit, Spacecraft
from .state import State, StateLayout

__all__ = ["HybridModel", "State", "DEFAULT_DT"]

#: The environments' control step [s].
DEFAULT_DT = 0.05


class HybridModel(StateDiagnostics):
    """Rigid hub + elastic appendages in body-axis quasi-coordinates.

    Args:
        spacecraft: the physical description.
        geometric_stiffening: include the axial-load stiffening K_g of Eq. (28)–(34) (docs/physics.md § 2.1).
        attitude: ``"quaternion"`` (default, singularity-free) or ``"angles"`` (the paper's 2-1-3
            angles, Eq. 24–25; singular at theta1 = ±90°).
        dt: the control step [s] used by :meth:`step` and :meth:`simulate` when none is given.
        n_quad: Gauss points per appendage (default: enough for rounding-level invariants).
        force_stations: ``[(appendage_index, s), ...]`` points [m from the root] where point
            forces (Eq. 21) may be applied; ``rhs(..., point_forces=(B, n, 3))``.
        orbit: a :class:`~.params.CircularOrbit` for the gravity-gradient torque (Eq. G1;
            :meth:`gravity_gradient_torque`), which :meth:`simulate` then adds to the body
            torque; ``None`` (default): no gravity.
    """

    def __init__(
        self,
        spacecraft: Spacecraft,
        geometric_stiffening: bool = True,
        attitude: str = "quaternion",
        dt: float = DEFAULT_DT,
        n_quad: int | None = None,
        force_stations: tuple[tuple[int, float], ...] = (),
        orbit: CircularOrbit | None = None,
    ) -> None:
        if not isinstance(spacecraft, Spacecraft):
            raise ValueError(
                f"HybridModel.spacecraft: expected a Spacecraft, found {type(spacecraft).__name__}"
            )
        if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
            raise ValueError(f"HybridModel.dt: expected a positive time step [s], found {dt!r}")
        if orbit is not None and not isinstance(orbit, CircularOrbit):
            raise ValueError(f"HybridModel.orbit: expected a CircularOrbit or None, found "
                             f"{type(orbit).__name__}")
        self.orbit = orbit
        self.spacecraft = spacecraft
        self.geometric_stiffening = bool(geometric_stiffening)
        self.attitude = attitude
        self.dt = float(dt)
        inv: Invariants = compute_invariants(spacecraft, n_quad)
        self.inv = inv
        N = inv.n_elastic
        self.n_elastic = N
        self.n_wheels = spacecraft.n_wheels
        self.n_thrusters = spacecraft.n_thrusters
        self.wheel_arrays = eq.wheel_arrays(spacecraft.wheels)
        self.layout = lay = StateLayout(attitude, N, self.n_wheels)
        self.nx = lay.nx
        self.sl_wheels = lay.sl_wheels         # wheel momenta h [N m s] (empty without wheels)
        self.sl_R, self.sl_att, self.sl_V, self.sl_omega = lay.sl_R, lay.sl_att, lay.sl_V, lay.sl_omega
        self.sl_eta, self.sl_eta_dot = lay.sl_eta, lay.sl_eta_dot
        self.sl_dyn = lay.sl_dyn               # the dynamic part [V, omega, eta, eta_dot]
        self.compiled = kernels.CompiledModel(self)   # the compiled kernels' arrays
        self._force_stations = tuple((int(k), float(s)) for k, s in force_stations)
        self._setup_force_stations()
        #: the thrusters' Eq. (21) arrays (:class:`~.equations.ThrusterArrays`)
        self.thruster_arrays = self._thruster_arrays()
        self._linear_cache: dict = {}

    # ------------------------------------------------------------------ state helpers
    def state(self, omega=(0.0, 0.0, 0.0), eta=None, eta_dot=None, V=(0.0, 0.0, 0.0),
              R=(0.0, 0.0, 0.0), attitude=None, wheel_speed=None) -> np.ndarray:
        """Pack a state vector. ``attitude``: quaternion [q0, q1, q2, q3] (normalised here) or
        2-1-3 angles [rad], by the model's attitude kind; identity when omitted.
        ``wheel_speed``: the wheels' speeds relative to the hub [rad/s] (zero when omitted),
        stored as the absolute momenta h = I_w (a . omega + Omega) (Eq. W1)."""
        x = self.layout.pack(omega, eta, eta_dot, V, R, attitude)
        if self.n_wheels:
            Om = np.zeros(self.n_wheels) if wheel_speed is None else np.asarray(wheel_speed, dtype=float)
            if Om.shape != (self.n_wheels,) or not np.all(np.isfinite(Om)):
                raise ValueError(f"HybridModel.state wheel_speed: expected {self.n_wheels} finite "
                                 f"numbers [rad/s], found {wheel_speed!r}")
            wa = self.wheel_arrays
            x[self.sl_wheels] = wa.inertia * (wa.axes @ x[self.sl_omega] + Om)
        elif wheel_speed is not None and np.size(wheel_speed):
            raise ValueError(f"HybridModel.state wheel_speed: the spacecraft has no wheels, "
                             f"found {wheel_speed!r}")
        return x

    def unpack(self, x: np.ndarray) -> State:
        """Named views ``.R .attitude .V .omega .eta .eta_dot`` of a state or a batch."""
        return self.layout.unpack(x)

    def check_state(self, x, any_batch: bool = False) -> np.ndarray:
        """``x`` as an array of shape ``(nx,)`` or ``(B, nx)``; see :meth:`StateLayout.check_state`."""
        return self.layout.check_state(x, any_batch)

    def check_input(self, name: str, u, batch: int, width: int = 3) -> np.ndarray:
        """An input as ``(batch, width)``; see :meth:`StateLayout.check_input`."""
        return self.layout.check_input(name, u, batch, width)

    # ------------------------------------------------------------------ equations of motion
    def check_wheel_torque(self, wheel_torque, batch: int):
        """Wheel torque commands [N m] as ``(batch, n_wheels)`` (``None``: zero, ``None`` again
        without wheels); ``ValueError`` naming the expected and the found shape otherwise."""
        if wheel_torque is None:
            return None
        if not self.n_wheels:
            raise ValueError("HybridModel wheel_torque: the spacecraft has no reaction wheels "
                             "(Spacecraft.wheels is empty)")
        return self.check_input("wheel_torque", wheel_torque, batch, self.n_wheels)

    def clip_wheel_torque(self, command):
        """The commands [N m] (..., n_wheels) clipped to each wheel's ``max_torque`` (Eq. W2), and
        the boolean mask of the entries that were clipped.  The kernels clip the same way, so a
        caller only needs this to count the clipped commands."""
        c = np.asarray(command, dtype=float)
        lim = self.wheel_arrays.max_torque
        if c.shape[-1:] != (self.n_wheels,):
            raise ValueError(f"HybridModel wheel_torque: expected shape (..., {self.n_wheels}), "
                             f"found {c.shape}")
        return np.clip(c, -lim, lim), np.abs(c) > lim

    def wheel_speeds(self, x) -> np.ndarray:
        """The wheels' speeds relative to the hub Omega [rad/s] (..., n_wheels) (Eq. W1)."""
        x = self.check_state(x, any_batch=True)
        return eq.wheel_speeds(self.wheel_arrays, x[..., self.sl_omega], x[..., self.sl_wheels])

    def gravity_gradient_torque(self, x, t) -> np.ndarray:
        """The gravity-gradient torque about O, body axes [N m] (..., 3), of Eq. (G1) at time
        ``t`` [s] in the model's orbit: ``3 n² r^ x (I r^)`` with the deformed inertia
        ``I = J(eta)`` (Eq. 14b) plus the wheels' axial inertia ``sum I_w a a^T``, ``r^`` the
        zenith in body axes.  The point-mass force on the first moment c(eta) is not modelled
        (its torque about O is of order (|c| / m) / r_orbit smaller)."""
        if self.orbit is None:
            raise ValueError("HybridModel.gravity_gradient_torque: the model has no orbit "
                             "(HybridModel(orbit=CircularOrbit(...)))")
        x = self.check_state(x, any_batch=True)
        _, J, _ = eq.mass_properties(self.inv, x[..., self.sl_eta])
        wa = self.wheel_arrays
        J = J + np.einsum("i,ia,ib->ab", wa.inertia, wa.axes, wa.axes)
        C = self.body_to_inertial(x)
        r_b = np.einsum("...ba,...b->...a", C, self.orbit.zenith(t))       # C^T r^
        return eq.gravity_gradient_torque(J, r_b, self.orbit.rate)

    def rhs(self, x, torque=None, force=None, point_forces=None, wheel_torque=None,
            thrust=None) -> np.ndarray:
        """State derivative. ``torque``/``force``: body-axis hub torque [N m] / force [N] at O,
        ``(3,)`` or ``(B, 3)``; ``point_forces``: ``(n, 3)`` or ``(B, n, 3)`` body-axis forces [N] at
        the model's ``force_stations``; ``wheel_torque``: motor torque commands [N m] of the
        reaction wheels, ``(n_wheels,)`` or ``(B, n_wheels)`` (clipped to their limits);
        ``thrust``: the thrusters' firing levels now, ``(n_thrusters,)`` or ``(B, n_thrusters)``
        in [0, 1] (1: firing), through Eq. (21) with the deformed lever arms."""
        x = self.check_state(x)
        single = x.ndim == 1
        X = x[None] if single else x
        B = X.shape[0]
        tq = self.check_input("torque", torque, B)
        F = self.check_input("force", force, B)
        Q = None
        if point_forces is not None:
            F, tq, Q = self._point_force_terms(X[:, self.sl_eta], F, tq, point_forces, B)
        if thrust is not None:
            F, tq, Qt = self.thrust_loads(X, self.check_thrust(thrust, B), F, tq)
            Q = Qt if Q is None else Q + Qt
        out = self.compiled.run(kernels.KIND_RHS, X, tq, F, Q,
                                wheel_torque=self.check_wheel_torque(wheel_torque, B))
        return out[0] if single else out

    def check_thrust(self, levels, batch: int) -> np.ndarray:
        """Thruster firing levels as ``(batch, n_thrusters)`` in [0, 1]; ``ValueError`` naming the
        expected shape or range otherwise."""
        if not self.n_thrusters:
            raise ValueError("HybridModel thrust: the spacecraft has no thrusters "
                             "(Spacecraft.thrusters is empty)")
        u = self.check_input("thrust", levels, batch, self.n_thrusters)
        if not np.all((u >= 0.0) & (u <= 1.0)):
            raise ValueError(f"HybridModel thrust: expected firing levels in [0, 1], found values in "
                             f"[{np.min(u)}, {np.max(u)}]")
        return u

    def thrust_loads(self, X: np.ndarray, levels: np.ndarray, force: np.ndarray, torque: np.ndarray):
        """``force`` and ``torque`` (B, 3) plus the Eq. (21) resultants of the thrusters firing at
        ``levels`` (B, n_thrusters) in states ``X`` (B, nx), and their modal forces Q (B, N) [N]."""
        Fp, Mp, Q = eq.thrust_resultants(self.thruster_arrays, X[:, self.sl_eta], levels)
        return force + Fp, torque + Mp, Q

    # ------------------------------------------------------------------ integration
    def integrator(self, dt: float | None = None, method: str = "rk4"):
        """The cached fixed-step exponential integrator (``"rk4"``: ETDRK4, ``"etd2"``: ETD2RK)
        for step ``dt`` [s]; :func:`.integrators.integrator`."""
        return integrators.integrator(self, dt, method)

    def step(self, x, torque=None, dt: float | None = None, force=None,
             method: str = "rk4", wheel_torque=None, thrust_on_time=None) -> np.ndarray:
        """Advance ``(nx,)`` or ``(B, nx)`` states by one control step with the inputs held;
        ``wheel_torque`` [N m] ``(n_wheels,)`` or ``(B, n_wheels)``; ``thrust_on_time`` [s]
        ``(n_thrusters,)`` or ``(B, n_thrusters)``: each thruster fires from the start of the
        step for its on-time in [0, dt] (:func:`.integrators.pulse_step`); :func:`.integrators.step`."""
        if thrust_on_time is not None:
            return integrators.pulse_step(self, x, thrust_on_time, torque, dt, force, method,
                                          wheel_torque)
        return integrators.step(self, x, torque, dt, force, method, wheel_torque)

    def simulate(self, x0, t, torque=None, method: str = "rk4", dt: float | None = None, **kw):
        """Integrate and sample at times ``t``; see :func:`.integrators.simulate` (its options
        include ``wheel_torque``, constant or a callable ``(t, x) -> array`` like ``torque``)."""
        return integrators.simulate(self, x0, t, torque=torque, method=method, dt=dt, **kw)

    # ------------------------------------------------------------------ point forces (Eq. 21)
    def _station_modes(self, k: int, s: float) -> tuple[np.ndarray, np.ndarray]:
        """The undeformed point [m] of station ``s`` [m] of appendage ``k`` and its mode vectors
        (3, N): the displacement there is ``phi @ eta`` (both bending directions)."""
        a = self.spacecraft.appendages[k]
        shape = cantilever_shapes(a.n_modes, a.length, np.array([s]))[0][0]
        ph = np.zeros((3, self.n_elastic))
        o, n = self.inv.offsets[k], a.n_modes
        ph[:, o:o + n] = a.bending_axis[:, None] * shape[None]
        ph[:, o + n:o + 2 * n] = a.second_bending_axis[:, None] * shape[None]
        return a.root + s * a.axis, ph

    def _setup_force_stations(self) -> None:
        apps = self.spacecraft.appendages
        rs, phis = [], []
        for i, (k, s) in enumerate(self._force_stations):
            if not 0 <= k < len(apps):
                raise ValueError(f"HybridModel.force_stations[{i}]: expected an appendage index in "
                                 f"[0, {len(apps)}), found {k}")
            if not 0.0 <= s <= apps[k].length:
                raise ValueError(f"HybridModel.force_stations[{i}]: expected s in [0, {apps[k].length}] m, "
                                 f"found {s}")
            r, ph = self._station_modes(k, s)
            rs.append(r)
            phis.append(ph)
        self._fs_r = np.array(rs).reshape(-1, 3)
        self._fs_phi = np.array(phis).reshape(len(phis), 3, self.n_elastic)

    def _thruster_arrays(self) -> eq.ThrusterArrays:
        """The spacecraft's thrusters as :class:`~.equations.ThrusterArrays` (Eq. 21 inputs)."""
        ths = self.spacecraft.thrusters
        index = {a.name: k for k, a in enumerate(self.spacecraft.appendages)}
        r, phi = np.zeros((len(ths), 3)), np.zeros((len(ths), 3, self.n_elastic))
        for i, th in enumerate(ths):
            if th.appendage is None:
                r[i] = th.position
            else:
                r[i], phi[i] = self._station_modes(index[th.appendage], th.station)
        return eq.ThrusterArrays(np.array([th.thrust * th.direction for th in ths]).reshape(-1, 3),
                                 r, phi, np.array([th.mass_flow for th in ths]),
                                 np.array([th.min_on_time for th in ths]))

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
        x = np.asarray(self.check_state(x), dtype=float)
        if x.ndim != 1:
            raise ValueError(f"linearize: expected one state of shape ({self.nx},), found {x.shape}")
        tq = self.check_input("torque", torque, 1)[0].astype(float)
        if self.n_wheels:   # the wheel momenta held at their values in x
            hw = x[self.sl_wheels]
            return self._linearized(x, tq, lambda Z, T: self._dyn_rhs(Z, T, hw))
        return self._linearized(x, tq, self._dyn_rhs)

    def _linearized(self, x, tq, f):
        """:meth:`linearize` with ``f(Z, T)`` the dynamic rows' derivative for a batch of dynamic
        parts ``Z`` and torques ``T`` (with wheels: their momenta held, so their gyroscopic
        coupling -omega x (A h) is in A; no wheel torque)."""
        nd = 6 + 2 * self.n_elastic
        h = 1e-30
        # perturb each dynamic variable and each torque component along the imaginary axis
        Z = np.tile(x[self.sl_dyn].astype(complex), (nd + 3, 1))
        Z[np.arange(nd), np.arange(nd)] += 1j * h
        T = np.tile(tq.astype(complex), (nd + 3, 1))
        T[nd + np.arange(3), np.arange(3)] += 1j * h
        J = (f(Z, T).imag / h).T
        A = np.zeros((self.n_lin, self.n_lin))
        Bm = np.zeros((self.n_lin, 3))
        A[6:, 6:] = J[:, :nd]
        Bm[6:, :] = J[:, nd:]
        C = self.body_to_inertial(x)
        V, w = x[self.sl_V], x[self.sl_omega]
        A[0:3, 6:9] = C
        A[0:3, 3:6] = -C @ _skew(V)
        A[3:6, 9:12] = np.eye(3)
        A[3:6, 3:6] = -_skew(w)
        return A, Bm

    def _dyn_rhs(self, dyn, torque, wheel_momentum=None):
        """d/dt of [V, omega, eta, eta_dot] for a batch of dynamic parts, from the readable
        equations (complex-safe, for the complex-step derivative); ``wheel_momentum`` (n_wheels,)
        [N m s] held, with zero wheel torque command, or no wheels when ``None``."""
        N = self.n_elastic
        V, w, eta, ed = dyn[:, 0:3], dyn[:, 3:6], dyn[:, 6:6 + N], dyn[:, 6 + N:]
        if wheel_momentum is not None:
            hw = np.broadcast_to(wheel_momentum, w.shape[:-1] + (self.n_wheels,))
            _, hd = eq.wheel_rates(self.wheel_arrays, w, hw, np.zeros_like(hw))
            torque = torque + eq.gyrostat_torque(self.wheel_arrays, w, hw, hd)     # (15b')
        ar, edd = eq.generalized_accelerations(
            self.inv, eq.Motion(V, w, eta, ed), eq.Loads(np.zeros_like(V), torque, np.zeros_like(eta)),
            self.geometric_stiffening)
        return np.concatenate([ar, ed, edd], axis=1)

    def linear_part(self) -> np.ndarray:
        """The constant linear part L (nx x nx) at rest: Jacobian of the dynamic rows w.r.t. the
        dynamic variables at V = omega = eta = eta_dot = 0 (kinematic rows/columns zero).  It holds
        the free-free elastic modes with hub coupling and damping, and is what the exponential
        integrator propagates exactly.  The reaction wheels (if any) are not in it: their rows
        and columns are zero (like the kinematic ones), the wheel terms are all in N(x)."""
        if "L" not in self._linear_cache:
            if self.n_wheels:
                A, _ = self._linearized(self.state(), np.zeros(3), self._dyn_rhs)
            else:
                A, _ = self.linearize(self.state())
            L = np.zeros((self.nx, self.nx))
            o, e = self.sl_dyn.start, self.sl_dyn.stop
            L[o:e, o:e] = A[6:, 6:]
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
