"""Time integration of the hybrid model: the env's fixed-step integrator and a reference one.

``"rk4"`` (the environments' integrator) is the exponential fourth-order Runge–Kutta method of
Cox & Matthews (ETDRK4, J. Comput. Phys. 176, 2002) on the split ``x_dot = L x + N(x)``:

* ``L`` is the constant linear part at rest (:meth:`HybridModel.linear_part`): the free-free
  elastic modes including the hub coupling and the modal damping.  It is propagated *exactly*
  through matrix exponentials and phi-functions, so the step size follows the rigid motion, not
  the stiffest mode (4 modes per direction put the top mode near 130 rad/s: classical RK4 is
  unstable above dt ≈ 0.02 s there, while one ETDRK4 step of 0.05 s is accurate).
* ``N(x) = f(x) - L x`` holds everything else (gyroscopic and centrifugal terms, the deformed
  inertia, stiffening, kinematics, the held control input), integrated with fourth order.
  Where ``L`` vanishes (the kinematic rows) the scheme reduces to classical RK4.
  A torque held constant over the step is integrated exactly by the linear part.

The phi-functions come from one matrix exponential of an augmented block matrix
(``expm([[hL, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]])`` has first block row
``[e^{hL}, phi1, phi2, phi3]``), computed once per step size and cached.

``"etd2"`` is the two-stage exponential Runge–Kutta method ETD2RK of the same paper: same
exact linear part, second order in the nonlinear remainder, half the right-hand-side
evaluations (the benchmark prints its error next to ETDRK4's).

``"classic-rk4"`` is plain RK4 (with ``substeps``), kept for comparison; ``"reference"`` is
scipy's DOP853 with tight tolerances, restarted at every control instant so that the
piecewise-constant torque never crosses a step (no discontinuity inside an integration step).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from . import kernels

__all__ = ["ExponentialRK4", "ExponentialRK2", "make_integrator", "integrator", "step", "pulse_step",
           "check_on_time",
           "FIXED_STEP_METHODS", "SimulationDivergedError", "simulate", "classic_rk4_step",
           "describe_component", "check_finite"]


class SimulationDivergedError(FloatingPointError, ValueError):
    """The state turned non-finite during integration (names the time and the component)."""


def describe_component(model, j: int) -> str:
    """Human-readable name of state component ``j`` (e.g. ``eta[3] (appendage 0 'array', mode 4
    along bending_axis)``)."""
    names = ["R_X", "R_Y", "R_Z"]
    names += ["q0", "q1", "q2", "q3"] if model.attitude == "quaternion" else ["theta1", "theta2", "theta3"]
    names += ["V_x", "V_y", "V_z", "omega_x", "omega_y", "omega_z"]
    if j < len(names):
        return names[j]
    if j >= model.sl_dyn.stop:
        i = j - model.sl_dyn.stop
        return f"h_wheel[{i}] (wheel '{model.spacecraft.wheels[i].name}')"
    e = j - model.sl_eta.start
    part = "eta"
    if e >= model.n_elastic:
        e -= model.n_elastic
        part = "eta_dot"
    k = int(model.inv.app_of_coord[e])
    a = model.spacecraft.appendages[k]
    loc = e - int(model.inv.offsets[k])
    d = "bending_axis" if loc < a.n_modes else "axis x bending_axis"
    return f"{part}[{e}] (appendage {k} '{a.name}', mode {loc % a.n_modes + 1} along {d})"


def check_finite(model, x: np.ndarray, t: float) -> None:
    """Raise :class:`SimulationDivergedError` if any component of ``x`` is not finite.

    The message names the time, the batch member and the non-finite components, dynamic ones
    (rates, elastic coordinates) first since that is where a divergence starts."""
    if np.all(np.isfinite(x)):
        return
    X = np.atleast_2d(x)
    b = int(np.argwhere(~np.all(np.isfinite(X), axis=1))[0, 0])
    bad = np.flatnonzero(~np.isfinite(X[b]))
    o = model.sl_dyn.start
    order = sorted(bad, key=lambda j: (j < o, j))    # dynamic part first, then R / attitude
    names = ", ".join(describe_component(model, int(j)) for j in order[:4])
    more = f" and {len(bad) - 4} more" if len(bad) > 4 else ""
    where = f" in batch member {b}" if np.ndim(x) == 2 else ""
    raise SimulationDivergedError(
        f"the state became non-finite at t = {t:.6g} s{where}: {names}{more} diverged "
        f"(check the step size, the inputs, or the stiffening setting)"
    )


def _phi_functions(A: np.ndarray) -> tuple[np.ndarray, ...]:
    n = A.shape[0]
    W = np.zeros((4 * n, 4 * n))
    I = np.eye(n)
    W[:n, :n] = A
    W[:n, n:2 * n] = I
    W[n:2 * n, 2 * n:3 * n] = I
    W[2 * n:3 * n, 3 * n:] = I
    E = expm(W)
    return E[:n, :n], E[:n, n:2 * n], E[:n, 2 * n:3 * n], E[:n, 3 * n:]


class _ExponentialIntegrator:
    """Shared machinery of the exponential integrators: the split ``f = L x + N(x)`` with the
    model's constant linear part ``L``; subclasses name the compiled kernel (``KIND``) and build
    its propagator matrices (``SLOTS`` of :mod:`.kernels`) in ``_matrices(h, L)``."""

    KIND: int
    SLOTS: tuple[str, ...]

    def __init__(self, model, h: float) -> None:
        self.model = model
        self.h = float(h)
        L = model.linear_part()
        self.matrices = self._matrices(self.h, L)
        self.matrices["L"] = L
        self.propagators = kernels.pack_propagators(model, self.matrices, self.SLOTS)

    def _matrices(self, h: float, L: np.ndarray) -> dict:
        raise NotImplementedError

    def step(self, x: np.ndarray, torque=None, force=None, wheel_torque=None, Q=None) -> np.ndarray:
        """One step of length h from ``x`` (``(nx,)`` or ``(B, nx)``), inputs held over it: one
        call of the compiled kernel (:mod:`.kernels`), parallel over the cores for large
        batches.  ``wheel_torque``: reaction-wheel torque commands [N m]; ``Q``: modal forces
        (B, N) [N] (Eq. 21c; ``None``: zero)."""
        model = self.model
        x = model.check_state(x)
        X = x[None] if x.ndim == 1 else x
        B = X.shape[0]
        if Q is not None:
            Q = model.check_input("Q", Q, B, model.n_elastic)
        out = model.compiled.run(self.KIND, X, model.check_input("torque", torque, B),
                                 model.check_input("force", force, B), Q, self.propagators,
                                 model.check_wheel_torque(wheel_torque, B))
        return out[0] if x.ndim == 1 else out


class ExponentialRK4(_ExponentialIntegrator):
    """ETDRK4 (Cox–Matthews) for one model and one step size ``h`` [s]; batched over states.

    The stages::

        a = e^{hL/2} u + P2 N(u),  b = e^{hL/2} u + P2 N(a),
        c = e^{hL/2} a + P2 (2 N(b) - N(u)),  P2 = h/2 phi1(hL/2),
        u+ = e^{hL} u + F1 N(u) + F2 (N(a) + N(b)) + F3 N(c),
        F1 = h (phi1 - 3 phi2 + 4 phi3),  F2 = 2h (phi2 - 2 phi3),  F3 = h (4 phi3 - phi2)
    """

    KIND = kernels.KIND_ETDRK4
    SLOTS = kernels.ETDRK4_SLOTS

    def _matrices(self, h: float, L: np.ndarray) -> dict:
        e, p1, p2, p3 = _phi_functions(h * L)
        e2, q1, _, _ = _phi_functions(0.5 * h * L)
        return {"E": e, "E2": e2, "P2": 0.5 * h * q1, "F1": h * (p1 - 3 * p2 + 4 * p3),
                "F2": 2 * h * (p2 - 2 * p3), "F3": h * (4 * p3 - p2)}


class ExponentialRK2(_ExponentialIntegrator):
    """ETD2RK (Cox–Matthews): ``a = e^{hL} u + h phi1 N(u)``, ``u+ = a + h phi2 (N(a) - N(u))``."""

    KIND = kernels.KIND_ETD2RK
    SLOTS = kernels.ETD2RK_SLOTS

    def _matrices(self, h: float, L: np.ndarray) -> dict:
        e, p1, p2, _ = _phi_functions(h * L)
        return {"E": e, "P1": h * p1, "P2": h * p2}


#: fixed-step integrators by name: the env's "rk4" (ETDRK4) and the cheaper "etd2"
FIXED_STEP_METHODS = {"rk4": ExponentialRK4, "etd2": ExponentialRK2}


def make_integrator(model, h: float, method: str = "rk4"):
    """The fixed-step exponential integrator ``method`` ("rk4" or "etd2") for step ``h`` [s]."""
    if method not in FIXED_STEP_METHODS:
        raise ValueError(f"integrator method: expected one of {sorted(FIXED_STEP_METHODS)}, found {method!r}")
    return FIXED_STEP_METHODS[method](model, h)


#: integrators built so far, per model and (method, step): the matrix exponentials are computed
#: once per model and step size
_INTEGRATORS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def integrator(model, dt: float | None = None, method: str = "rk4"):
    """The cached fixed-step exponential integrator (``"rk4"``: ETDRK4, ``"etd2"``: ETD2RK) of
    ``model`` for step ``dt`` [s] (default ``model.dt``)."""
    h = model.dt if dt is None else dt
    if not (isinstance(h, (int, float, np.floating)) and np.isfinite(h) and h > 0):
        raise ValueError(f"HybridModel.step dt: expected a positive time step [s], found {dt!r}")
    cache = _INTEGRATORS.setdefault(model, {})
    key = (method, float(h))
    if key not in cache:
        cache[key] = make_integrator(model, float(h), method)
    return cache[key]


def step(model, x, torque=None, dt: float | None = None, force=None, method: str = "rk4",
         wheel_torque=None):
    """Advance ``(nx,)`` or ``(B, nx)`` states by one control step ``dt`` (default
    ``model.dt``) with the inputs held: one ETDRK4 step (``method="rk4"``, the default) or one
    ETD2RK step (``"etd2"``).  ``wheel_torque``: reaction-wheel torque commands [N m].  No
    finiteness check here: callers on the hot path test ``np.isfinite`` themselves (see
    :func:`check_finite`)."""
    return integrator(model, dt, method).step(x, torque, force, wheel_torque)


#: sub-step integrators of thruster pulses, per model and (method, length): a bounded cache, since
#: on-times are arbitrary (the environments quantise them to their valve resolution)
_SUBSTEPS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_SUBSTEP_CACHE_SIZE = 256


def _substep_integrator(model, h: float, method: str):
    cache = _SUBSTEPS.setdefault(model, {})
    key = (method, round(float(h), 12))
    if key not in cache:
        if len(cache) >= _SUBSTEP_CACHE_SIZE:
            cache.pop(next(iter(cache)))      # the oldest
        cache[key] = make_integrator(model, key[1], method)
    return cache[key]


def check_on_time(model, on_time, batch: int, dt: float) -> np.ndarray:
    """Thruster on-times [s] as ``(batch, n_thrusters)``, each in [0, dt]; ``ValueError`` naming
    the expected shape or range otherwise."""
    if not model.n_thrusters:
        raise ValueError("HybridModel thrust_on_time: the spacecraft has no thrusters "
                         "(Spacecraft.thrusters is empty)")
    u = np.asarray(model.check_input("thrust_on_time", on_time, batch, model.n_thrusters), dtype=float)
    if not np.all(np.isfinite(u)) or np.any(u < 0.0) or np.any(u > dt * (1.0 + 1e-12)):
        raise ValueError(f"HybridModel thrust_on_time: expected on-times in [0, {dt}] s (the step), "
                         f"found values in [{np.min(u)}, {np.max(u)}]")
    return np.minimum(u, dt)


def _pulse_breaks(on_time: np.ndarray, dt: float) -> list[float]:
    """The instants in (0, dt] where some thruster of the batch switches off, and dt."""
    tol = 1e-12 * dt
    out: list[float] = []
    for v in np.unique(on_time):
        if tol < v < dt - tol and (not out or v - out[-1] > tol):
            out.append(float(v))
    return out + [float(dt)]


def pulse_step(model, x, on_time, torque=None, dt: float | None = None, force=None,
               method: str = "rk4", wheel_torque=None) -> np.ndarray:
    """One control step of ``dt`` [s] in which thruster ``j`` fires from the start of the step
    for ``on_time[..., j]`` [s] and is off for the rest (docs/physics.md § 2.6).

    The step is cut at every instant one of the state's thrusters switches off; each piece is
    one exponential step of its own length with the firing set constant over it, so the pulse
    is integrated as fired, never averaged over the step.  States of a batch with the same cuts
    step together, so a state's result does not depend on the rest of the batch.  The Eq. (21)
    resultants use the deformed lever arms at the start of each piece (the deflection's change
    over a piece moves the lever by a fraction of a millimetre; the reference integrator
    evaluates it continuously)."""
    h = integrator(model, dt, method).h
    x = model.check_state(x)
    X = x[None] if x.ndim == 1 else x
    B = X.shape[0]
    ton = check_on_time(model, on_time, B, h)
    inputs = (model.check_input("torque", torque, B), model.check_input("force", force, B),
              model.check_wheel_torque(wheel_torque, B))
    if not ton.any():        # nothing fires: the plain step
        out = integrator(model, h, method).step(X, *inputs)
        return out[0] if x.ndim == 1 else out
    groups: dict[tuple, list[int]] = {}
    for i in range(B):
        groups.setdefault(tuple(_pulse_breaks(ton[i], h)), []).append(i)
    if len(groups) == 1:
        out = _pulse_pieces(model, X, ton, inputs, next(iter(groups)), method)
    else:
        out = np.empty_like(X)
        for breaks, rows in groups.items():
            r = np.asarray(rows)
            sub = tuple(None if u is None else u[r] for u in inputs)
            out[r] = _pulse_pieces(model, X[r], ton[r], sub, breaks, method)
    return out[0] if x.ndim == 1 else out


def _pulse_pieces(model, X, ton, inputs, breaks, method: str) -> np.ndarray:
    """The pieces of :func:`pulse_step` between the switch-off instants ``breaks`` [s] (the last
    is the step length) for states ``X`` with on-times ``ton`` and ``inputs`` = (torque, force,
    wheel torque)."""
    tq, fo, wt = inputs
    h = breaks[-1]
    a = 0.0
    for b in breaks:
        firing = (ton > a + 1e-12 * h).astype(float)
        F, M, Q = (fo, tq, None) if not firing.any() else model.thrust_loads(X, firing, fo, tq)
        stepper = integrator(model, h, method) if b - a == h else _substep_integrator(model, b - a, method)
        X = stepper.step(X, M, F, wt, Q)
        a = b
    return X


def _renormalise(model, X: np.ndarray) -> None:
    if model.attitude == "quaternion":
        q = X[:, model.sl_att]
        X[:, model.sl_att] = q / np.sqrt(np.sum(q * q, axis=1, keepdims=True))


def classic_rk4_step(model, x, torque, dt: float, substeps: int = 1, force=None,
                     wheel_torque=None) -> np.ndarray:
    """Plain RK4 with ``substeps`` equal sub-steps (for comparison; needs small steps)."""
    X = np.array(np.atleast_2d(x), dtype=float)
    h = dt / substeps
    wt = wheel_torque
    for _ in range(substeps):
        k1 = model.rhs(X, torque, force, wheel_torque=wt)
        k2 = model.rhs(X + 0.5 * h * k1, torque, force, wheel_torque=wt)
        k3 = model.rhs(X + 0.5 * h * k2, torque, force, wheel_torque=wt)
        k4 = model.rhs(X + h * k3, torque, force, wheel_torque=wt)
        X = X + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        _renormalise(model, X)
    return X[0] if np.ndim(x) == 1 else X


TorqueLike = "None | array (3,) / (B, 3) | callable(t, x) -> array"


def _torque_at(torque, t, x, name="torque"):
    if torque is None:
        return None
    u = torque(t, x) if callable(torque) else torque
    u = np.asarray(u, dtype=float)
    if not np.all(np.isfinite(u)):
        raise SimulationDivergedError(f"simulate {name} at t = {t:.6g} s: expected finite values, "
                                      f"found {u.tolist()}")
    return u


@dataclass(frozen=True)
class SimulateOptions:
    """The less common keyword arguments of :func:`simulate` (see its docstring)."""

    substeps: int = 1
    rtol: float = 1e-11
    atol: float = 1e-12
    force: Any = None
    progress: Callable[[int, int], None] | None = None
    wheel_torque: Any = None
    thrust_on_time: Any = None


def simulate(model, x0, t, torque=None, method: str = "rk4", dt: float | None = None,
             **options) -> np.ndarray:
    """Integrate from ``x0`` and return the states at the output times ``t``.

    Args:
        x0: ``(nx,)`` or ``(B, nx)``.
        t: increasing output times [s]; ``t[0]`` is the time of ``x0``.
        torque: body-axis hub torque [N m]: ``None``, a constant ``(3,)``/``(B, 3)``, or a
            callable ``torque(t, x)`` evaluated at each control instant ``t0 + k dt`` and held
            over the control step (zero-order hold, as the env applies actions).
        method: ``"rk4"`` (ETDRK4, one step per control step unless ``substeps``), ``"etd2"``
            (ETD2RK), ``"classic-rk4"``, or ``"reference"`` (DOP853, ``rtol``/``atol``).
        dt: control step [s], default ``model.dt``.  For the fixed-step methods the output times
            must lie on the control grid.
        options: the keywords of :class:`SimulateOptions`: ``substeps`` (fixed-step methods:
            integrator steps per control step), ``rtol``/``atol`` (``"reference"``), ``force``
            (body-axis hub force [N], constant or callable like ``torque``), ``wheel_torque``
            (reaction-wheel torque commands [N m], ``(n_wheels,)``/``(B, n_wheels)`` or callable
            like ``torque``, held the same way), ``thrust_on_time`` (thruster on-times [s] per
            control step, ``(n_thrusters,)``/``(B, n_thrusters)`` or callable like ``torque``: each
            thruster fires from the start of the control step for its on-time; the fixed-step
            methods through :func:`pulse_step`, ``"reference"`` restarting at every switch-off),
            ``progress`` (``progress(done, total)`` after each control step).

    A model with an ``orbit`` gets the gravity-gradient torque (Eq. G1) added to ``torque``:
    at every derivative evaluation with ``"reference"``, at the control instants and held over
    the control step with the fixed-step methods.

    Returns:
        ``(len(t), nx)`` or ``(len(t), B, nx)``.

    Raises:
        SimulationDivergedError: the state turned non-finite (names the time and component).

    Inside, the drive (torque, force, progress) travels as one :class:`_Drive`.
    """
    opts = SimulateOptions(**options)
    dt, t = _check_simulate_args(model, method, dt, t)
    x = np.array(model.check_state(x0), dtype=float)
    single = x.ndim == 1
    X = np.atleast_2d(x).copy()
    check_finite(model, X, float(t[0]))
    out = np.empty((len(t),) + X.shape)
    drive = _Drive(torque, opts.force, opts.progress, single, opts.wheel_torque, opts.thrust_on_time)
    if opts.thrust_on_time is not None and method == "classic-rk4":
        raise ValueError("simulate thrust_on_time: expected method 'rk4', 'etd2' or 'reference', "
                         "found 'classic-rk4'")
    if method != "reference":
        _run_fixed_step(model, X, t, dt, method, opts.substeps, drive, out)
    else:
        _run_reference(model, X, t, dt, (opts.rtol, opts.atol), drive, out)
    return out[:, 0] if single else out


@dataclass(frozen=True)
class _Drive:
    """What drives a simulation: torque and force (``None``, constant or ``f(t, x)``), the
    progress callback, and whether the caller gave a single state (callables see ``(nx,)``)."""

    torque: Any
    force: Any
    progress: Callable[[int, int], None] | None
    single: bool
    wheel_torque: Any = None
    thrust_on_time: Any = None

    def at(self, t: float, X: np.ndarray):
        """(torque, force) at time ``t`` [s] for the states ``X`` (B, nx)."""
        x = X[0] if self.single else X
        return _torque_at(self.torque, t, x), _torque_at(self.force, t, x, "force")

    def wheels_at(self, t: float, X: np.ndarray):
        """The wheel torque commands at time ``t`` [s] for the states ``X`` (B, nx)."""
        return _torque_at(self.wheel_torque, t, X[0] if self.single else X, "wheel_torque")

    def on_times_at(self, t: float, X: np.ndarray):
        """The thruster on-times [s] of the control step starting at ``t`` [s]."""
        return _torque_at(self.thrust_on_time, t, X[0] if self.single else X, "thrust_on_time")

    def report(self, k: int, n: int) -> None:
        if self.progress is not None:
            self.progress(k, n)


def _check_simulate_args(model, method: str, dt, t):
    """The validated control step [s] and output times [s] of :func:`simulate`."""
    if method not in ("rk4", "etd2", "classic-rk4", "reference"):
        raise ValueError(f"simulate method: expected 'rk4', 'etd2', 'classic-rk4' or 'reference', "
                         f"found {method!r}")
    dt = model.dt if dt is None else float(dt)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"simulate dt: expected a positive time step [s], found {dt!r}")
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if t.ndim != 1 or len(t) < 1 or np.any(np.diff(t) < 0) or not np.all(np.isfinite(t)):
        raise ValueError(f"simulate t: expected increasing finite output times [s], found shape {t.shape}")
    return dt, t


def _n_steps(t: np.ndarray, dt: float) -> int:
    k_out = (t - t[0]) / dt
    return int(np.ceil(k_out[-1] - 1e-9)) if len(t) > 1 else 0


def _run_fixed_step(model, X, t, dt, method, substeps, drive: _Drive, out) -> None:
    """The fixed-step methods of :func:`simulate`, writing the states at ``t`` into ``out``."""
    t0 = t[0]
    k_out = (t - t0) / dt
    n_steps = _n_steps(t, dt)
    ki = np.rint(k_out).astype(int)
    if np.any(np.abs(k_out - ki) > 1e-6):
        raise ValueError(f"simulate t: with method {method!r} the output times must lie on the "
                         f"control grid t0 + k*dt (dt = {dt} s)")
    stepper = None if method == "classic-rk4" else integrator(model, dt / substeps, method)
    j = 0
    while j < len(t) and ki[j] == 0:
        out[j] = X
        j += 1
    for k in range(n_steps):
        tk = t0 + k * dt
        tq, fo = drive.at(tk, X)
        wt = drive.wheels_at(tk, X)
        if model.orbit is not None:     # held over the control step, like the torque (Eq. G1)
            tq = model.check_input("torque", tq, X.shape[0]) + model.gravity_gradient_torque(X, tk)
        ton = drive.on_times_at(tk, X)
        if ton is not None:
            ton = check_on_time(model, ton, X.shape[0], dt)
            hs = dt / substeps
            for s in range(substeps):    # the part of each pulse within the sub-step
                X = pulse_step(model, X, np.clip(ton - s * hs, 0.0, hs), tq, hs, fo, method, wt)
        elif stepper is not None:
            for _ in range(substeps):
                X = stepper.step(X, tq, fo, wt)
        else:
            X = classic_rk4_step(model, X, tq, dt, substeps, fo, wt)
        check_finite(model, X, tk + dt)
        while j < len(t) and ki[j] == k + 1:
            out[j] = X
            j += 1
        drive.report(k + 1, n_steps)


def _run_reference(model, X, t, dt, tols, drive: _Drive, out) -> None:
    """DOP853 (``tols`` = (rtol, atol)) over each control step of :func:`simulate` (restarted
    where a thruster switches off), writing the states at ``t`` into ``out``."""
    B = X.shape[0]
    t0 = t[0]
    n_steps = _n_steps(t, dt)
    j = 0
    while j < len(t) and t[j] <= t0:
        out[j] = X
        j += 1
    for k in range(max(n_steps, 0)):
        ta = t0 + k * dt
        tb = min(t0 + (k + 1) * dt, t[-1])
        tq, fo = drive.at(ta, X)
        inputs = (model.check_input("torque", tq, B), model.check_input("force", fo, B),
                  model.check_wheel_torque(drive.wheels_at(ta, X), B))
        ton = drive.on_times_at(ta, X)
        ton = None if ton is None else check_on_time(model, ton, B, dt)
        a = ta
        for b in ([tb] if ton is None else [min(ta + v, tb) for v in _pulse_breaks(ton, dt)]):
            if b <= a:
                continue
            firing = None if ton is None else (ton > a - ta + 1e-12 * dt).astype(float)
            X, j = _reference_piece(model, X, (a, b), inputs + (firing,), tols, (t, j, out))
            a = b
        drive.report(k + 1, n_steps)


def _reference_piece(model, X, span, inputs, tols, outputs):
    """DOP853 over ``span`` = (a, b) [s] with ``inputs`` = (torque, force, wheel torque, thruster
    firing levels or None) held; writes the output times ``t`` in (a, b] of ``outputs`` =
    (t, j, out) from index ``j``; returns the renormalised end state and the next ``j``."""
    B, nx = X.shape
    tq, fo, wt, firing = inputs
    (ta, tb), (t, j, out) = span, outputs

    def fun(_t, y):
        Y = y.reshape(B, nx)
        g = tq if model.orbit is None else tq + model.gravity_gradient_torque(Y, _t)   # (G1)
        d = model.rhs(Y, g, fo, wheel_torque=wt, thrust=firing)
        if not np.all(np.isfinite(d)):   # fail now: DOP853 would shrink its step forever
            check_finite(model, Y, _t)
            check_finite(model, d, _t)
        return d.ravel()

    sel = [i for i in range(j, len(t)) if t[i] <= tb + 1e-12]
    sol = solve_ivp(fun, (ta, tb), X.ravel(), method="DOP853", rtol=tols[0], atol=tols[1],
                    dense_output=bool(sel))
    if sol.status < 0:
        check_finite(model, sol.y[:, -1].reshape(B, nx), float(sol.t[-1]))
        raise SimulationDivergedError(f"reference integration failed at t = {sol.t[-1]:.6g} s: {sol.message}")
    Xn = sol.y[:, -1].reshape(B, nx).copy()
    check_finite(model, Xn, tb)
    for i in sel:
        out[i] = sol.sol(t[i]).reshape(B, nx) if t[i] < tb else Xn
    _renormalise(model, Xn)
    return Xn, j + len(sel)
