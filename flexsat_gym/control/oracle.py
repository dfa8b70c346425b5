"""The privileged oracle: finite-horizon optimal control of the env's own reward.

**Privileged — not a controller.**  It reads what no deployable controller has: each episode's
true initial state and actuator state, the episode's own (randomised) model, and, on the
Disturbance task, the realised disturbance torque of every future step (replayed from a copy of
the env's random stream).  It is the 100 of the normalised score (zero torque is the 0) and is
never ranked among the controllers.

**Problem** (one per env and planning instant, horizon ``H = min(plan_horizon, episode length)``
steps; when ``H`` is shorter than the episode, the reward-matched LQR's cost-to-go
``s_H^T P s_H`` (:func:`.design.reward_weights`, unconstrained) closes it)::

    maximise   sum_{k=1..H}  -w_p |e_k| / e_s  -  w_v E_el(z_k) / E_s  -  w_e |T_k / T_max|² / 3
                             -  w_r |(u_{k-1} - u_{k-2}) / T_max|² / 3
    subject to s_{k+1} = A s_k + B u_k + B_w w_k      (ZOH-discretised ``linearize`` model of the
                                                       episode's model with the actuator in the
                                                       loop: :class:`.design.ActuatedModel`)
               |u_k| <= T_max                          (action bound)
               |T_{k+1} - T_k| <= rate_limit dt        (rate limit, when the env has one)
               |T_k| <= saturation
               |S^T eta_k| <= max_strain               (the structural limit: never terminate)

with ``s = [e, omega, eta, eta_dot, T, delay buffer]`` and ``w_k`` the known disturbance torque.
The pointing term is the exact norm (a second-order cone), the vibration and effort terms are
exact quadratics, so the reward is modelled exactly up to the linearisation.  The settle bonus
(an indicator: not convex) cannot be modelled: an env with ``settle_bonus > 0`` is refused.

**Reaction wheels** (``actuator.kind: reaction_wheels``): the commands are the wheels' motor
torques (``u`` one per wheel, their hub torque ``-A^T (T - f)``, :class:`.design.ActuatedModel`
with ``G = -A^T``), bounded by the wheels' torque limits, and the wheel momenta join the problem
with their speed limits (Eq. W1–W2, :meth:`ConvexProblem._wheel_constraints`; friction at the
planning instant's speeds).  The gyroscopic term ``omega x (A h)`` is left to the linearisation
(zero at rest and with a null-space bias).  The LQR cost-to-go that closes a horizon knows no
torque limit: on a torque-limited slew (FlexSat-WheelSlew-v0) a horizon shorter than the
braking phase plans to arrive too fast, so there the oracle is an upper bound only with a
horizon that covers it (``plan_horizon=1000``; docs/benchmark.md).

**Closed loop.**  The plan is recomputed from the true state every ``replan_every`` steps
(receding horizon of fixed length ``H``, so one compiled problem per model: ``cvxpy``
Parameters hold the initial state and the disturbance; past the episode end the horizon holds no
disturbance), which removes what the linearisation misses (geometric stiffening, large slews).
``replan_every >= H`` is open-loop replay of the first plan.  Every solve starts a fresh
solver, so a plan depends on its problem's data only, not on the episodes solved before it in
the same batch (:meth:`ConvexProblem.solve`).

**Solvers.**  Clarabel (interior point) at tight tolerances; a solve it fails is retried at
its defaults, then with more equilibration passes (the problem rescaled further: where the first
factorisation fails numerically, as on one Slew episode's re-plan), then with SCS (first order,
slower); :data:`ORACLE_SOLVERS`.  The count of such retries is ``solve_retries``.

It needs the ``oracle`` extra (cvxpy with the Clarabel solver).  Build it with
``make_oracle(env)`` or ``make_baseline("oracle", env)``; it has the SB3 ``predict`` signature.
A solve that every attempt fails raises :class:`OracleError` naming the env index and the step
(the evaluation scripts name the episode's seed); it never returns NaN.

The same problem, on the nominal model and from an estimate, is what the non-privileged
:mod:`.mpc` baseline solves (:class:`ConvexProblem`, :class:`ProblemOptions`).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_discrete_are

from flexsat_gym.dynamics.equations import wheel_friction, wheel_speeds
from flexsat_gym.envs import ENV_IDS
from flexsat_gym.envs.core import FlexSatCore
from flexsat_gym.envs.sensors import strain_map

from .controller import Controller, base_env, design_state
from .design import WeightOptions, actuated_model, design_model, reward_weights, thruster_input_map

__all__ = ["OracleController", "OracleError", "make_oracle", "PRIVILEGED", "ConvexProblem", "seed_sweep",
           "ProblemOptions", "ORACLE_SOLVERS"]

#: names of the privileged policies (never ranked as controllers)
PRIVILEGED = ("oracle",)

class OracleError(ValueError):
    """The oracle cannot model the env, or a solve failed (``env_index``: which env)."""

    def __init__(self, message: str, env_index: int | None = None) -> None:
        super().__init__(message)
        self.env_index = env_index


@dataclass
class _OracleState:
    plan: np.ndarray          # (B, H, nu) planned commands [N m] (body axes, or one per wheel)
    planned_at: np.ndarray    # (B,) step index of the plan's first command
    solve_time: np.ndarray    # (B,) solver wall time of the current episode so far [s]


#: the oracle's solver attempts, in order (the first that solves is used; see ConvexProblem.solve):
#: Clarabel at tight tolerances, at its own defaults, with more equilibration passes (a better
#: rescaled problem where the first factorisation fails numerically), then SCS (first order)
ORACLE_SOLVERS = (
    ("CLARABEL", {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-6}),
    ("CLARABEL", {}),
    ("CLARABEL", {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-6,
                  "equilibrate_max_iter": 50}),
    ("SCS", {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 200_000}),
)
#: the attempts for a thruster plan (ProblemOptions.thrusters): first Clarabel with ten times
#: its default static regularisation and more iterations (the duty problem's near-flat optimum
#: fails the default's factorisation on settled states: measured on FlexSat-ThrusterVibration-v0
#: seed 1000 at step 400, every ORACLE_SOLVERS Clarabel attempt fails, this one solves in 12 s),
#: then ORACLE_SOLVERS
THRUSTER_SOLVERS = (
    ("CLARABEL", {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-6, "max_iter": 400,
                  "static_regularization_constant": 1e-7}),
) + ORACLE_SOLVERS


@dataclass(frozen=True)
class ProblemOptions:
    """How :class:`ConvexProblem` models and solves the oracle's problem.

    ``horizon`` [steps] ``H``; ``terminal``: close the horizon with the reward-matched LQR's
    cost-to-go ``s_H^T P s_H`` (``terminal_stage``: P counts the stage cost of ``s_H`` again, as
    the oracle's long horizons do; else ``P - Q``, the cost-to-go after it, so that a problem
    whose constraints are inactive is solved by the LQR gain exactly; ``terminal_weights``: the
    :class:`.design.WeightOptions` of that LQR, default ``WeightOptions(pointing_ref)``); ``pointing``:
    ``"norm"`` (the reward's exact ``|e|``: a second-order cone) or ``"quadratic"`` (its
    tangent quadratic at ``pointing_ref`` [rad], as the LQR design does: the problem is then a
    QP); ``disturbance``: a Parameter for the disturbance torque of every step (else none);
    ``solvers``: ``(cvxpy solver name, options)`` attempts in order; ``warm_start``: reuse the
    previous solve's solver object (fast, but a plan then depends on what was solved before);
    ``condensed``: the dynamics eliminated (the commands the only variables: small, dense; for
    short horizons) rather than equality constraints (sparse; for long horizons); ``wheels``:
    plan the reaction wheels' motor torques (one channel per wheel, their torque limits and
    Eq. W1–W2 speed limits as constraints: :meth:`ConvexProblem._wheel_constraints`) instead of
    body torque; ``thrusters``: plan the thrusters' duty cycles in [0, ``max_duty``] (one channel
    per thruster, their hub torques and modal forces through
    :func:`.design.thruster_input_map`, the propellant term of the reward exact: linear in the
    duties) — the convex relaxation of on/off firing."""

    horizon: int
    terminal: bool = True
    terminal_stage: bool = True
    terminal_weights: WeightOptions | None = None
    pointing: str = "norm"
    pointing_ref: float = 1e-3
    disturbance: bool = True
    solvers: tuple = ORACLE_SOLVERS
    warm_start: bool = False
    condensed: bool = False
    wheels: bool = False
    thrusters: bool = False
    max_duty: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.horizon, (int, np.integer)) or self.horizon < 1:
            raise ValueError(f"ProblemOptions.horizon: expected an integer >= 1, found {self.horizon!r}")
        if self.pointing not in ("norm", "quadratic"):
            raise ValueError(f"ProblemOptions.pointing: expected 'norm' or 'quadratic', found "
                             f"{self.pointing!r}")
        if not (np.isfinite(self.pointing_ref) and self.pointing_ref > 0):
            raise ValueError(f"ProblemOptions.pointing_ref: expected a number > 0 [rad], found "
                             f"{self.pointing_ref!r}")
        if not self.solvers or not all(isinstance(s, str) and isinstance(o, dict)
                                       for s, o in self.solvers):
            raise ValueError(f"ProblemOptions.solvers: expected (solver name, options) pairs, "
                             f"found {self.solvers!r}")


#: the duty [-] at which the LQR cost-to-go of a thruster problem replaces the linear propellant
#: cost c d by its tangent quadratic c (d² / d_ref + d_ref) / 2 (the horizon's own sum keeps it exact)
PROPELLANT_REF_DUTY = 0.5
#: the weight [-] of sum(d²) over a thruster plan's duties: thrusters of a hub couple act alike in
#: the design state, so without it the optimum is a face, not a point, and the interior-point
#: solver fails numerically on settled states; it is 1e-3 of the cheapest thruster's propellant
#: term per unit duty on FlexSat-ThrusterVibration-v0
DUTY_REGULARISATION = 1e-4


class ConvexProblem:
    """The convex problem of the module docstring for one model, compiled once (cvxpy
    Parameters: the initial state ``s0``, the disturbance ``W``, the previous command
    ``u_prev``); the oracle and :mod:`.mpc` both solve it."""

    def __init__(self, model, cfg, dt: float, options: ProblemOptions) -> None:
        import cvxpy as cp  # the optional 'oracle' extra

        self.dm = dm = design_model(model, dt)
        #: the reaction wheels' arrays when the problem plans wheel torques (options.wheels)
        self.wheels = wa = model.wheel_arrays if options.wheels else None
        #: the thrusters' arrays when the problem plans duty cycles (options.thrusters)
        self.thrusters = ta = model.thruster_arrays if options.thrusters else None
        self.am = am = actuated_model(dm, cfg.actuator, dt, None if wa is None else -wa.axes.T,
                                      None if ta is None else thruster_input_map(model, dm))
        self.options, H = options, int(options.horizon)
        self.H = H
        self.retries = 0     # solves that needed a later attempt (see solve)
        self.last_cpu_s = 0.0    # CPU time of the last solve [s]
        ac = cfg.actuator
        tmax = np.asarray(ac.max_torque if wa is None else wa.max_torque, dtype=float)
        if ta is not None:     # a duty is its own scale (the env's effort term divides by 1)
            tmax = np.ones(len(ta.mass_flow))
        self.s0 = cp.Parameter(am.ns)
        self.u_prev = cp.Parameter(am.nu)
        # the wheels' friction torque on the hub enters as a disturbance (solve)
        self.W = cp.Parameter((H, 3)) if options.disturbance or wa is not None else None
        U = cp.Variable((H, am.nu))
        S = self._condensed_states(U) if options.condensed else cp.Variable((H + 1, am.ns))
        Smap, _ = strain_map(model, cfg.sensors.strain_stations)
        cons = self._constraints(cfg, S, U, tmax, Smap, dt)
        if wa is not None:
            self.h0, self.f0 = cp.Parameter(len(wa.inertia)), cp.Parameter(len(wa.inertia))
            cons += self._wheel_constraints(S, dt)
        cost = self._cost(cfg.reward, model, S, U, tmax, Smap)
        self.U = U
        self.prob = cp.Problem(cp.Minimize(cost), cons)

    def _condensed_states(self, U):
        """The states ``s_0..s_H`` (H+1, ns) as affine expressions of the commands ``U`` (and
        ``s0``, ``W``): the dynamics eliminated, ``s_k = A^k s_0 + sum_j A^(k-1-j) (B u_j +
        Bw w_j)``."""
        import cvxpy as cp  # the optional 'oracle' extra

        am, H, ns, nu = self.am, self.H, self.am.ns, self.am.nu
        Ak = [np.eye(ns)]
        for _ in range(H):
            Ak.append(am.A @ Ak[-1])
        F = np.vstack(Ak[1:])                                   # (H ns, ns)
        G = np.zeros((H * ns, nu * H))
        for k in range(1, H + 1):
            for j in range(k):
                G[(k - 1) * ns:k * ns, nu * j:nu * j + nu] = Ak[k - 1 - j] @ am.B
        flat = F @ self.s0 + G @ cp.vec(U, order="C")
        if self.W is not None:
            Bw = np.zeros((ns, 3))
            Bw[:self.dm.nz] = self.dm.Bd
            Gw = np.zeros((H * ns, 3 * H))
            for k in range(1, H + 1):
                for j in range(k):
                    Gw[(k - 1) * ns:k * ns, 3 * j:3 * j + 3] = Ak[k - 1 - j] @ Bw
            flat = flat + Gw @ cp.vec(self.W, order="C")
        return cp.vstack([cp.reshape(self.s0, (1, ns), order="C"),
                          cp.reshape(flat, (H, ns), order="C")])

    def _constraints(self, cfg, S, U, tmax, Smap, dt: float) -> list:
        """Dynamics, the action bound, the rate limit, the saturation and the strain limit."""
        import cvxpy as cp  # the optional 'oracle' extra

        dm, am, H = self.dm, self.am, self.H
        ac, N = cfg.actuator, dm.n_elastic
        sat = tmax if ac.saturation is None else np.asarray(ac.saturation, dtype=float)
        if self.thrusters is not None:     # duty cycles: the relaxation of on/off firing
            cons = [U >= 0.0, U <= self.options.max_duty]
        else:
            cons = [cp.abs(U) <= np.tile(tmax, (H, 1))]
        if not self.options.condensed:
            drive = S[:-1] @ am.A.T + U @ am.B.T
            if self.W is not None:
                Bw = np.zeros((am.ns, 3))
                Bw[:dm.nz] = dm.Bd
                drive = drive + self.W @ Bw.T
            cons = [S[0] == self.s0, S[1:] == drive, *cons]
        T = S[:, am.sl_T]
        cons.append(cp.abs(T[1:]) <= np.tile(sat, (H, 1)))
        if ac.rate_limit is not None:
            cons.append(cp.abs(T[1:] - T[:-1]) <= ac.rate_limit * dt)
        cons.append(cp.abs(S[1:, 6:6 + N] @ Smap) <= cfg.reward.max_strain)
        return cons

    def _wheel_constraints(self, S, dt: float) -> list:
        """The speed limits ``|Omega_k| <= max_speed`` (Eq. W2) of the wheel momenta
        ``h_k = h_{k-1} + dt (T_k - f_0)`` (Eq. W4: the applied motor torque ``T_k`` held over
        step k, the friction ``f_0`` at the planning instant's speeds held over the horizon),
        ``Omega_k = h_k / I - A omega_k`` (Eq. W1), k = 1..H.  The momenta are explicit
        variables (sparse constraints) in units of ``I max_speed``, so that every row is of
        order one."""
        import cvxpy as cp  # the optional 'oracle' extra

        wa, H = self.wheels, self.H
        nw = len(wa.inertia)
        unit = wa.inertia * wa.max_speed                       # [N m s] per unit of hn
        hn = cp.Variable((H + 1, nw))
        f0 = np.ones((H, 1)) @ cp.reshape(self.f0, (1, nw), order="C")
        speed = hn[1:] - S[1:, 3:6] @ (wa.axes.T / wa.max_speed)             # Omega / max_speed
        return [hn[0] == cp.multiply(self.h0, 1.0 / unit),
                hn[1:] == hn[:-1] + dt * (S[1:, self.am.sl_T] - f0) @ np.diag(1.0 / unit),
                cp.abs(speed) <= 1.0]

    def wheel_friction(self, h0: np.ndarray, omega: np.ndarray) -> np.ndarray:
        """The wheels' friction torques ``f`` [N m] (Eq. W3) at momenta ``h0`` [N m s] and hub
        rate ``omega`` [rad/s]."""
        return wheel_friction(self.wheels, wheel_speeds(self.wheels, omega, h0))

    def _cost(self, rc, model, S, U, tmax, Smap):
        """The negated reward summed over the horizon (+ the LQR cost-to-go)."""
        import cvxpy as cp  # the optional 'oracle' extra

        dm, am, opt = self.dm, self.am, self.options
        N, nz, ns = dm.n_elastic, dm.nz, am.ns
        eta, T = S[1:, 6:6 + N], S[:, am.sl_T]
        if opt.pointing == "norm":
            cost = rc.pointing_weight / rc.pointing_scale * cp.sum(cp.norm(S[1:, 0:3], 2, axis=1))
        else:   # tangent quadratic at pointing_ref: |e| ~ (|e|² / e_ref + e_ref) / 2
            cost = rc.pointing_weight / (2.0 * rc.pointing_scale * opt.pointing_ref) * \
                cp.sum_squares(S[1:, 0:3])
        if rc.vibration == "modal_energy":
            Lk = np.linalg.cholesky(model.inv.K + 1e-12 * np.eye(N))
            Lm = np.linalg.cholesky(model.inv.Mee + 1e-12 * np.eye(N))
            cost += rc.vibration_weight / (2.0 * rc.energy_scale) * (
                cp.sum_squares(eta @ Lk) + cp.sum_squares(S[1:, 6 + N:nz] @ Lm))
        else:
            cost += rc.vibration_weight / (Smap.shape[1] * rc.strain_scale**2) * cp.sum_squares(eta @ Smap)
        nu = am.nu     # the reward divides the effort and action-rate terms by the action width
        cost += rc.effort_weight / nu * cp.sum_squares(T[1:] @ np.diag(1.0 / tmax))
        if self.thrusters is not None:    # linear in the applied duties, + a strictly convex tie-break
            cost += cp.sum(T[1:] @ self._propellant_per_duty(rc)) + DUTY_REGULARISATION * cp.sum_squares(U)
        if opt.terminal:   # cost-to-go beyond the horizon: the reward-matched LQR's (unconstrained)
            weights = opt.terminal_weights or WeightOptions(pointing_ref=opt.pointing_ref)
            Q, R, Nx = reward_weights(rc, model, dm, am, tmax, Smap, weights)
            if self.thrusters is not None:   # the linear propellant cost as its tangent quadratic
                R = R + np.diag(self._propellant_per_duty(rc) / (2.0 * PROPELLANT_REF_DUTY))
            P = solve_discrete_are(am.A, am.B, Q, R, s=Nx)
            if not opt.terminal_stage:   # the stage cost of s_H is in the horizon's sum already
                P = P - reward_weights(rc, model, dm, am, tmax, Smap,
                                       WeightOptions(pointing_ref=opt.pointing_ref))[0]
            Lp = np.linalg.cholesky(0.5 * (P + P.T) + 1e-12 * np.eye(ns))
            cost += cp.sum_squares(Lp.T @ S[self.H])
        if rc.action_rate_weight > 0:
            dU = cp.vstack([cp.reshape(U[0] - self.u_prev, (1, nu), order="C"), U[1:] - U[:-1]])
            cost += rc.action_rate_weight / nu * cp.sum_squares(dU @ np.diag(1.0 / tmax))
        return cost

    def _propellant_per_duty(self, rc) -> np.ndarray:
        """The reward's propellant term per step and unit duty of each thruster (n,) [-]."""
        return rc.propellant_weight / rc.propellant_scale * self.thrusters.mass_flow * self.dm.dt

    def solve(self, s0, W, u_prev, h0=None):
        """``(commands (H, nu) [N m] or None, status, wall time [s])`` from the state ``s0``, the
        disturbance ``W`` (H, 3) [N m] (ignored without the Parameter; None: none), the previous
        command ``u_prev`` [N m] and, when the problem plans wheel torques, the wheel momenta
        ``h0`` [N m s] (their friction's reaction ``A^T f_0`` on the hub joins the
        disturbance): the attempts of ``options.solvers`` in order, the first that solves."""
        import cvxpy as cp  # the optional 'oracle' extra

        self.s0.value, self.u_prev.value = s0, u_prev
        if self.W is not None:
            W = np.zeros((self.H, 3)) if W is None else W
            if self.wheels is not None:
                f0 = self.wheel_friction(np.asarray(h0, dtype=float), np.asarray(s0)[3:6])
                self.h0.value, self.f0.value = h0, f0
                W = W + self.wheels.axes.T @ f0                 # hub torque -A^T (T - f0)
            self.W.value = W
        t0, c0 = time.perf_counter(), time.process_time()
        # Without warm_start every solve starts a fresh solver, so a plan is a function of this
        # problem's data alone, whatever was solved before it.  cvxpy's default (warm_start=True)
        # keeps the Clarabel solver object of the previous solve and overwrites its data
        # (Clarabel starts from its own initial point either way), and such a reused solver can
        # fail numerically on a problem a fresh one solves; it would also keep the tight
        # settings on the retries.  The fresh setup (a symbolic factorisation) costs ~0.2 s
        # per 300-step Slew solve of ~1 s, at the same iterations.
        # A failed attempt is followed by the next (the status and the count of such retries
        # say so); a problem that none solves returns None.
        ok, status = False, "not solved"
        for n, (solver, options) in enumerate(self.options.solvers):
            try:
                with warnings.catch_warnings():   # "may be inaccurate": the status says so
                    warnings.simplefilter("ignore", UserWarning)
                    self.prob.solve(solver=solver, warm_start=self.options.warm_start, **options)
                status = self.prob.status
            except cp.error.SolverError as exc:
                status = f"solver error: {exc}"
            ok = status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.U.value is not None \
                and np.all(np.isfinite(self.U.value))
            if ok:
                self.retries += n
                break
        dt = time.perf_counter() - t0
        self.last_cpu_s = time.process_time() - c0     # CPU time of this process [s]
        return (self.U.value.copy() if ok else None), status, dt


class OracleController(Controller):
    """See the module docstring.  ``replan_every`` [steps]: closed-loop re-planning period;
    ``solver``: a cvxpy solver name (default Clarabel)."""

    name = "oracle"
    privileged = True
    label = "oracle (privileged)"

    def __init__(self, env, replan_every: int = 200, plan_horizon: int = 300,
                 horizon: int | None = None, solver: str = "CLARABEL",
                 solver_options: dict | None = None) -> None:
        base = base_env(env)
        core = getattr(base, "core", None)
        if not isinstance(core, FlexSatCore):
            raise OracleError(f"oracle: needs a FlexSat env (FlexSatEnv or FlexSatVectorEnv, under "
                              f"any wrappers) to read its true state, model and random streams; "
                              f"{type(base).__name__} has no FlexSat core")
        super().__init__(env)
        try:
            import cvxpy as cp  # noqa: F401  (the optional 'oracle' extra)
        except ImportError as exc:
            raise OracleError(f"oracle: needs the 'oracle' extra (pip install "
                              f"'flexsat-gym[oracle]': cvxpy, clarabel): {exc}") from None
        if solver not in cp.installed_solvers():
            raise OracleError(f"oracle: solver {solver!r} is not installed (installed: "
                              f"{', '.join(cp.installed_solvers())})")
        cfg = base.config
        if cfg.reward.settle_bonus > 0:
            raise OracleError("oracle: cannot model the reward's settle bonus (an indicator, not "
                              f"convex); found reward.settle_bonus = {cfg.reward.settle_bonus}")
        if core.task.n_normal + core.task.n_uniform and cfg.task.kind != "disturbance":
            raise OracleError(f"oracle: cannot replay the disturbances of task {cfg.task.kind!r}")
        self.core, self.cfg = core, cfg
        #: with reaction wheels the plan is the wheels' motor torques (ProblemOptions.wheels)
        self.wheels = cfg.actuator.kind == "reaction_wheels"
        #: with thrusters the plan is their duty cycles, the convex relaxation of on/off firing
        self.thrusters = cfg.actuator.kind == "thrusters"
        if self.thrusters and cfg.actuator.command == "on_off":
            raise OracleError("oracle: on/off thrusters are not convex; the oracle is their "
                              "relaxation, run on the same env with duty-cycle commands "
                              f"({RELAXED_THRUSTERS!r}; flexsat_gym.control.oracle.relaxed_env_kwargs)")
        self.nu = len(self.max_torque)
        if horizon is None:
            horizon = getattr(base, "max_episode_steps", None)
            spec = getattr(env, "spec", None)
            if horizon is None and spec is not None:
                horizon = spec.max_episode_steps
            if horizon is None:
                horizon = {t: s for t, s, _ in ENV_IDS.values()}[cfg.task.kind]
        self.H = int(horizon)
        self.plan_horizon = min(int(plan_horizon), self.H)
        if solver == "CLARABEL" and solver_options is None:
            attempts = THRUSTER_SOLVERS if cfg.actuator.kind == "thrusters" else ORACLE_SOLVERS
        else:
            options = dict(solver_options or {})
            attempts = ((solver, options),) + (((solver, {}),) if options else ())
        installed = set(cp.installed_solvers())
        self.solvers = tuple((s, dict(o)) for s, o in attempts if s in installed)
        self.replan_every = max(1, int(replan_every))
        self.solver = solver
        self._problems: dict[int, ConvexProblem] = {}
        #: solves done, episodes started, and the solver wall time summed over them [s]
        self.solves = 0
        self.inaccurate_solves = 0      # accepted with cvxpy status "optimal_inaccurate"
        self.episodes = 0
        self.solve_time_s = 0.0

    # ------------------------------------------------------------------ privileged reads
    def _rng(self, i: int) -> np.random.Generator:
        base = base_env(self.env)
        if hasattr(base, "sub_env_rngs"):
            return base.sub_env_rngs[i]
        return base.np_random

    def _disturbance(self, i: int, n: int) -> np.ndarray:
        """The disturbance torque (n, 3) [N m] of env ``i``'s next ``n`` steps (what
        :meth:`FlexSatCore.step` will draw)."""
        return self.core.upcoming_disturbances(i, n, self._rng(i))

    @property
    def solve_retries(self) -> int:
        """Solves that failed at the first solver attempt and succeeded at a later one (see
        :data:`ORACLE_SOLVERS` and :meth:`ConvexProblem.solve`)."""
        return sum(pb.retries for pb in self._problems.values())

    def _problem(self, i: int) -> ConvexProblem:
        model = self.core.model_of(i)
        key = id(model)
        if key not in self._problems:
            opt = ProblemOptions(self.plan_horizon, terminal=self.plan_horizon < self.H,
                                 solvers=self.solvers, wheels=self.wheels, thrusters=self.thrusters,
                                 max_duty=self.core.actuator.max_duty if self.thrusters else 1.0)
            self._problems[key] = ConvexProblem(model, self.cfg, self.dt, opt)
        return self._problems[key]

    def _initial(self, i: int, pb: ConvexProblem) -> np.ndarray:
        core, m = self.core, self.core.model_of(i)
        x = core.x[i]
        z = design_state(m, x, core.q_target[i])
        act = core.actuator
        return np.concatenate([z, act.torque[i], act.buffer[i].reshape(-1)])

    def plan(self, i: int) -> tuple[np.ndarray, float]:
        """Solve for env ``i`` from its current true state: (commands (H, 3) [N m], time [s])."""
        pb = self._problem(i)
        W = self._disturbance(i, pb.H)
        k = int(self.core.steps[i])
        if k + pb.H > self.H:     # past the episode end: no disturbance
            W[max(self.H - k, 0):] = 0.0
        u_prev = self.core.prev_action[i] * self.max_torque
        args = (self._initial(i, pb), W, u_prev)
        if self.wheels:     # the true wheel momenta [N m s]
            args += (self.core.x[i, self.core.model_of(i).sl_wheels],)
        U, status, dt = pb.solve(*args)
        self.solves += 1
        self.inaccurate_solves += status == "optimal_inaccurate"
        if U is None:
            names = "/".join(dict.fromkeys(n for n, _ in self.solvers))
            raise OracleError(f"oracle: the {names} solve failed ({status}) for env {i} at "
                              f"step {k}", env_index=i)
        return U, dt

    # ------------------------------------------------------------------ policy
    def torque(self, obs, state, episode_start):
        B = obs.shape[0]
        if state is None or state.plan.shape[0] != B:
            state = _OracleState(np.zeros((B, self.H, self.nu)), np.zeros(B, dtype=int), np.zeros(B))
        st = _OracleState(state.plan.copy(), state.planned_at.copy(), state.solve_time.copy())
        steps = self.core.steps[:B] if B == self.core.B else self.core.steps
        tau = np.empty((B, self.nu))
        for i in range(B):
            k = int(steps[i])
            if episode_start[i]:
                st.solve_time[i] = 0.0
                self.episodes += 1
            if episode_start[i] or k - st.planned_at[i] >= self.replan_every:
                U, dt = self.plan(i)
                st.plan[i, :len(U)] = U
                st.plan[i, len(U):] = U[-1]
                st.planned_at[i] = k
                st.solve_time[i] += dt
                self.solve_time_s += dt
            j = min(k - st.planned_at[i], self.plan_horizon - 1)
            tau[i] = st.plan[i, j]
        return tau, st

    @property
    def solve_time_per_episode_s(self) -> float:
        """Mean solver wall time per episode so far [s]."""
        return self.solve_time_s / max(self.episodes, 1)


#: the env keywords that turn an env with on/off thrusters into its relaxation: the same thrusters
#: commanded by duty cycles with on-times in [0, ``pulse_time``], the convex hull of the on/off
#: commands (0 or ``pulse_time``; a longer on-time would give the relaxation an authority no
#: on/off command has); the oracle of such an env runs there
RELAXED_THRUSTERS = {"actuator": {"command": "duty_cycle"}}


def relaxed_env_kwargs(config, env_kwargs: dict | None = None) -> dict | None:
    """The env keywords on which the oracle of an env with ``config`` (EnvConfig) runs: ``None``
    where it runs on the env itself, else ``env_kwargs`` with :data:`RELAXED_THRUSTERS` merged
    in (on/off thrusters)."""
    ac = config.actuator
    if ac.kind != "thrusters" or ac.command != "on_off":
        return None
    out = dict(env_kwargs or {})
    out["actuator"] = {**dict(out.get("actuator") or {}), **RELAXED_THRUSTERS["actuator"]}
    return out


def make_oracle(env, **kwargs) -> OracleController:
    """The privileged oracle for ``env`` (single or vector FlexSat env); see the module docstring."""
    return OracleController(env, **kwargs)


def seed_sweep(env_id: str, seeds, env_kwargs: dict | None = None, max_steps: int | None = None,
               log=None) -> dict:
    """Run the oracle on the episodes ``seeds`` of ``env_id`` (each on its own env, so a
    failure ends only its episode) and report what failed: ``{"env_id", "episodes",
    "failures": [{"seed", "step", "message"}], "solves", "solve_retries",
    "inaccurate_solves", "solve_time_s"}``.  ``env_kwargs`` go to the env (e.g.
    ``max_episode_steps``, which changes the problem's horizon); ``max_steps``: stop each
    episode after that many steps (the same problems, fewer of them: ``1`` solves the first
    plan only); ``log(line)``: one line per episode."""
    import gymnasium as gym

    report = {"env_id": env_id, "episodes": 0, "failures": [], "solves": 0, "solve_retries": 0,
              "inaccurate_solves": 0, "solve_time_s": 0.0}
    for seed in seeds:
        venv = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point",
                            **(env_kwargs or {}))
        try:
            orc = make_oracle(venv)
            obs, _ = venv.reset(seed=int(seed))
            state, first, k, error = None, np.ones(1, dtype=bool), 0, None
            while True:
                try:
                    act, state = orc.predict(obs, state, episode_start=first)
                except OracleError as exc:
                    error = str(exc)
                    break
                first[:] = False
                obs, _, te, tr, _ = venv.step(act)
                k += 1
                if te[0] or tr[0] or (max_steps is not None and k >= max_steps):
                    break
        finally:
            venv.close()
        report["episodes"] += 1
        for key in ("solves", "solve_retries", "inaccurate_solves"):
            report[key] += int(getattr(orc, key))
        report["solve_time_s"] += orc.solve_time_s
        if error is not None:
            report["failures"].append({"seed": int(seed), "step": k, "message": error})
        if log:
            outcome = f"FAILED at step {k}: {error}" if error else "ok"
            log(f"{env_id} seed {seed}: {outcome} ({orc.solves} solves, {orc.solve_retries} retried)")
    return report
