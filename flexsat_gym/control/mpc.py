"""``mpc``: receding-horizon model-predictive control from the LQG's Kalman estimate.

**Not privileged.**  It reads only what the ``lqg`` baseline reads: the env's sensors (through
the LQG's Kalman filter: :class:`.baselines.LQGController`, whose estimate and actuator copy it
plans from), the nominal design model and the env's config (reward weights, actuator, structural
limit).  It never reads the true state, the episode's own (randomised) model or the disturbance
stream.

**Problem.**  The privileged oracle's convex problem (:class:`.oracle.ConvexProblem`: the same
builder, so the same cost and constraints) on the *nominal* model, from the estimate
``s0 = [z_hat, T_hat, buffer]`` (the Kalman estimate after this step's measurement and the
LQG's copy of the actuator): over ``H = mpc_horizon`` steps, maximise the env's reward
(vibration and effort exact quadratics) subject to the linear actuated model, the action bound,
the rate limit, the saturation and the strain limit.  The LQG's own LQR cost-to-go (its
weights, with its soft torque-rate penalty) closes the horizon, counted after the stage cost of
``s_H`` (so that, without a rate limit and where no constraint is active, the plan's first
command is the LQG's: a test checks it).  No disturbance forecast: on a task with a constant torque bias
(Disturbance) the LQG's estimate of the bias is held constant over the horizon.

**Receding horizon.**  Every ``mpc_replan_every`` steps the plan is recomputed from the current
estimate; in between, the plan's next commands are applied (open loop), while the Kalman filter
keeps running on every measurement.

**Settings.**

* real time (the default, ``mpc_horizon=10`` (5 with thrusters: :data:`THRUSTER_REALTIME_HORIZON`),
  ``mpc_replan_every=1``): the pointing term
  ``|e|`` is replaced by its tangent quadratic at the LQG's ``pointing_ref`` (as the LQR design
  does), so the problem is a QP, and the dynamics are eliminated (condensed: the 3 H commands
  are the only variables); Clarabel solves it from a fresh solver each time (a plan depends on
  its data only).  A solve at ``H = 10`` takes about 10 ms of CPU time on one core (at most
  about 20 ms), inside one control period (``dt`` = 50 ms).  The same formulation serves any
  ``mpc_horizon <= 20`` (:data:`CONDENSED_UP_TO`); its solve time grows with ``H``, and at
  ``H = 20`` the slowest solves exceed the period.  :attr:`MPCController.solve_ms` has the
  wall and CPU times (mean and max), and the evaluation writes them (``mpc_solve_ms``).
* best effort (``mpc_horizon > 20``, e.g. ``mpc_horizon=300``, ``mpc_replan_every=200``): the
  oracle's own formulation (the exact norm pointing term, a second-order cone; sparse dynamics
  constraints; Clarabel from a fresh solver, with the oracle's retries :data:`.oracle.ORACLE_SOLVERS`),
  seconds per solve: what planning on the nominal model from the estimate can reach, not a
  real-time controller.

**Reaction wheels** (``actuator.kind: reaction_wheels``): the plan is the wheels' motor torques,
with their torque limits and the speed limits of Eq. W1–W2 as constraints (the oracle's
:meth:`.oracle.ConvexProblem._wheel_constraints`), from the wheel momenta the tachometer and the
gyro sense (:meth:`.allocation.WheelAllocatedController.sensed_momentum`) and the controller's copy
of the wheel actuator (:class:`flexsat_gym.envs.actuator.Actuator`, fed the commands it gave).
The LQG runs on the env's body-torque view (its estimator is fed the commands' hub torque
``-A^T u``), and its fallback command is allocated to the wheels as the other baselines' are.

**Thrusters** (``actuator.kind: thrusters``): the plan is the thrusters' duty cycles in [0, the
largest duty] (the oracle's relaxation, :class:`.oracle.ProblemOptions` ``thrusters``: hub
torques and the tip thrusters' modal forces, the propellant exact), from the controller's copy of
the delay line of the duties it planned; the LQG runs on the env's body-torque view (its
estimator is fed the duties' mean hub torque), its fallback command is allocated to duties
(:class:`.modulation.ThrusterModulatedController`), and that wrapper modulates the plan into
on/off commands.

**Fallback.**  A solve that fails (infeasible from an estimate outside the strain limit, a
numerical failure) warns once, naming the env index and the step, and that step's command is
the LQG's; the next step re-plans.  Every fallback is counted (:attr:`MPCController.fallbacks`,
the events in :attr:`MPCController.fallback_events`), and the evaluation writes them to
``metrics.json`` (``mpc_fallbacks``).

It needs the ``oracle`` extra (cvxpy, clarabel).  Build it with ``make_baseline("mpc", env,
mpc_horizon=..., mpc_replan_every=...)``; it has the SB3 ``predict`` signature.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass

import numpy as np

from flexsat_gym.envs.actuator import Actuator

from .allocation import WheelAllocatedController
from .baselines import LQGController
from .controller import Controller, base_env
from .design import WeightOptions
from .modulation import ThrusterModulatedController
from .oracle import ORACLE_SOLVERS, THRUSTER_SOLVERS, ConvexProblem, OracleError, ProblemOptions

__all__ = ["MPCController", "MPCOptions", "REALTIME_HORIZON", "THRUSTER_REALTIME_HORIZON", "CONDENSED_UP_TO"]

#: the real-time default horizon [steps]
REALTIME_HORIZON = 10
#: the real-time default horizon with thrusters [steps]: their 16 channels make a 10-step plan's
#: QP take 90 ms of CPU (max 109 ms), two control periods; 5 steps take 12 ms (max 18 ms) and
#: return within 3 % of it on FlexSat-ThrusterVibration-v0 seeds 1000, 1001
THRUSTER_REALTIME_HORIZON = 5
#: horizons up to this use the real-time QP (condensed, tangent pointing); longer the oracle's problem
CONDENSED_UP_TO = 20


@dataclass(frozen=True)
class MPCOptions:
    """``horizon`` [steps] (``mpc_horizon``), ``replan_every`` [steps] (``mpc_replan_every``)."""

    horizon: int = REALTIME_HORIZON
    replan_every: int = 1

    def __post_init__(self) -> None:
        for name in ("horizon", "replan_every"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
                raise ValueError(f"mpc_{name}: expected an integer >= 1, found {v!r}")
        if self.replan_every > self.horizon:
            raise ValueError(f"mpc_replan_every: expected at most mpc_horizon ({self.horizon}): the "
                             f"plan has no commands past it; found {self.replan_every}")

    @property
    def realtime(self) -> bool:
        """The real-time formulation (condensed QP) rather than the oracle's SOCP."""
        return self.horizon <= CONDENSED_UP_TO

    def problem_options(self, weights: WeightOptions, estimate_bias: bool,
                        wheels: bool = False) -> ProblemOptions:
        """The :class:`ProblemOptions` of this setting; ``weights``: the LQG design's (its
        cost-to-go closes the horizon, its ``pointing_ref`` places the tangent quadratic);
        ``wheels``: plan the reaction wheels' motor torques."""
        if self.realtime:
            return ProblemOptions(self.horizon, terminal_stage=False, terminal_weights=weights,
                                  pointing="quadratic", pointing_ref=weights.pointing_ref,
                                  disturbance=estimate_bias, solvers=(("CLARABEL", {}),),
                                  condensed=True, wheels=wheels)
        return ProblemOptions(self.horizon, terminal_stage=False, terminal_weights=weights,
                              pointing="norm", pointing_ref=weights.pointing_ref,
                              disturbance=estimate_bias, solvers=ORACLE_SOLVERS, wheels=wheels)


@dataclass
class _MPCState:
    lqg: object                # the LQG's state (estimate, actuator copy, last command)
    plan: np.ndarray           # (B, H, nu) planned commands [N m]
    planned_at: np.ndarray     # (B,) step of the plan's first command (-1: no valid plan)
    steps: np.ndarray          # (B,) steps since the episode started
    # reaction wheels or thrusters: the controller's own actuator copy before the last command
    # (applied (B, nu), buffer (B, d, nu)) and that command (B, nu) (wheel torques [N m] or duties
    # [-]); None with body torque
    own_before: tuple | None = None
    own_cmd: np.ndarray | None = None


class MPCController(Controller):
    """See the module docstring.  ``mpc_horizon`` [steps], ``mpc_replan_every`` [steps]; the
    other arguments go to the LQG (its estimator and its fallback command)."""

    name = "mpc"

    def __init__(self, env, mpc_horizon: int | None = None, mpc_replan_every: int = 1,
                 **lqg_kwargs) -> None:
        super().__init__(env)
        if mpc_horizon is None:    # the real-time default
            kind = base_env(env).config.actuator.kind
            mpc_horizon = THRUSTER_REALTIME_HORIZON if kind == "thrusters" else REALTIME_HORIZON
        self.options = opt = MPCOptions(mpc_horizon, mpc_replan_every)
        try:
            import cvxpy  # noqa: F401  (the optional 'oracle' extra)
        except ImportError as exc:
            raise OracleError(f"mpc: needs the 'oracle' extra (pip install "
                              f"'flexsat-gym[oracle]': cvxpy, clarabel): {exc}") from None
        base = base_env(env)
        self.cfg = base.config
        #: with reaction wheels: the allocation that senses the wheel momenta and maps the LQG's
        #: fallback command to the wheels (its LQG runs on the body-torque view); else None
        self.alloc = None
        #: with thrusters: the allocation of the LQG's fallback torque to duties; else None
        self.thrusters = None
        kind = self.cfg.actuator.kind
        if kind == "reaction_wheels":
            self.alloc = WheelAllocatedController(env, lambda view: LQGController(view, **lqg_kwargs))
            self.lqg = self.alloc.inner
        elif kind == "thrusters":
            self.thrusters = ThrusterModulatedController(env, lambda view: LQGController(view, **lqg_kwargs))
            self.lqg = self.thrusters.inner
            self.max_torque = np.full(self.model.n_thrusters, self.thrusters.max_duty)
        else:
            self.lqg = LQGController(env, **lqg_kwargs)
        self.problem_options = opt.problem_options(self.lqg.weight_options, bool(self.lqg.nw),
                                                   self.alloc is not None)
        if self.thrusters is not None:
            self.problem_options = dataclasses.replace(
                self.problem_options, thrusters=True, max_duty=self.thrusters.max_duty,
                **({} if opt.realtime else {"solvers": THRUSTER_SOLVERS}))
        self.problem = ConvexProblem(self.model, self.cfg, self.dt, self.problem_options)
        self.nu = self.problem.am.nu
        # one solve now, so that the first control step does not pay cvxpy's first compilation
        self.problem.solve(np.zeros(self.problem.am.ns), np.zeros((opt.horizon, 3)), np.zeros(self.nu),
                           *(() if self.alloc is None else (np.zeros(self.nu),)))
        self._wheel_act: Actuator | None = None
        self.H = opt.horizon
        #: solves, their wall and CPU time [s] in all, the largest, and the fallbacks
        self.solves = 0
        self.solve_time_s = 0.0
        self.solve_cpu_s = 0.0
        self.max_solve_s = 0.0
        self.max_solve_cpu_s = 0.0
        self.fallbacks = 0
        self.fallback_events: list[tuple[int, int, str]] = []   # (env index, step, status)
        self.episodes = 0

    @property
    def solve_ms(self) -> dict:
        """Per solve: ``{"mean", "max"}`` wall time and ``{"cpu_mean", "cpu_max"}`` CPU time [ms]."""
        n = max(self.solves, 1)
        return {"mean": 1e3 * self.solve_time_s / n, "max": 1e3 * self.max_solve_s,
                "cpu_mean": 1e3 * self.solve_cpu_s / n, "cpu_max": 1e3 * self.max_solve_cpu_s}

    def _solve(self, s0: np.ndarray, bias: np.ndarray | None, u_prev: np.ndarray, h0=None):
        pb = self.problem
        W = np.zeros((pb.H, 3)) if bias is None else np.tile(bias, (pb.H, 1))
        U, status, dt = pb.solve(s0, W, u_prev, *(() if h0 is None else (h0,)))
        self.solves += 1
        self.solve_time_s += dt
        self.solve_cpu_s += pb.last_cpu_s
        self.max_solve_s = max(self.max_solve_s, dt)
        self.max_solve_cpu_s = max(self.max_solve_cpu_s, pb.last_cpu_s)
        return U, status

    def _fallback(self, i: int, step: int, status: str) -> None:
        if not self.fallbacks:
            warnings.warn(f"mpc: the solve failed ({status}) for env {i} at step {step}; that "
                          f"step's command is the LQG's (every fallback is counted: "
                          f"mpc_fallbacks in metrics.json)", RuntimeWarning, stacklevel=4)
        self.fallbacks += 1
        self.fallback_events.append((i, step, status))

    def _wheel_actuator(self, before: tuple, cmd: np.ndarray, start: np.ndarray) -> tuple:
        """The wheel actuator copy now: ``before`` (torque, buffer) advanced by the last command
        ``cmd`` [N m] as the env's :class:`Actuator` does it; zero where an episode starts."""
        B = cmd.shape[0]
        wa = self.model.wheel_arrays
        if self._wheel_act is None or self._wheel_act.torque.shape[0] != B:
            self._wheel_act = Actuator(self.cfg.actuator, self.dt, B, wa.max_torque, wa.axes)
        act = self._wheel_act
        act.torque, act.buffer = before[0].copy(), before[1].copy()
        act.apply(np.ascontiguousarray(np.clip(cmd / wa.max_torque, -1.0, 1.0)))
        act.torque[start], act.buffer[start] = 0.0, 0.0
        return act.torque.copy(), act.buffer.copy()

    def _duty_line(self, before: tuple | None, cmd: np.ndarray | None, start: np.ndarray, B: int) -> tuple:
        """The thrusters' delay line now (applied duties (B, nu), buffer (B, d, nu)): ``before``
        advanced by the last planned duties ``cmd``; zero where an episode starts."""
        d = int(self.cfg.actuator.delay_steps)
        if before is None:
            return np.zeros((B, self.nu)), np.zeros((B, d, self.nu))
        line = np.concatenate([before[1], cmd[:, None]], axis=1)
        applied, buf = line[:, 0].copy(), line[:, 1:].copy()
        applied[start], buf[start] = 0.0, 0.0
        return applied, buf

    def _inputs(self, obs, state, episode_start):
        """The LQG's fallback command (B, nu) [N m] and new state, the actuator copy now
        (torque (B, nu), buffer (B, d, nu)) and, with wheels, the sensed wheel momenta."""
        B = obs.shape[0]
        if self.thrusters is not None:
            tau, lqg = self.lqg.torque(obs, state.lqg, episode_start)
            act = self._duty_line(state.own_before, state.own_cmd, episode_start, B)
            return self.thrusters.allocation.allocate(tau), lqg, act, None
        if self.alloc is None:
            u_lqg, lqg = self.lqg.torque(obs, state.lqg, episode_start)
            return u_lqg, lqg, (lqg.before.torque, lqg.before.buffer), None
        u_lqg, lqg = self.alloc.wheel_torque(obs, state.lqg, episode_start)
        d = int(self.cfg.actuator.delay_steps)
        if state.own_before is None:
            act = (np.zeros((B, self.nu)), np.zeros((B, d, self.nu)))
        else:
            act = self._wheel_actuator(state.own_before, state.own_cmd, episode_start)
        return u_lqg, lqg, act, self.alloc.sensed_momentum(obs)[0]

    def torque(self, obs, state, episode_start):
        B, nz = obs.shape[0], self.lqg.dm.nz
        if state is None or state.plan.shape[0] != B:
            state = _MPCState(None, np.zeros((B, self.H, self.nu)), np.full(B, -1), np.zeros(B, dtype=int))
        u_lqg, lqg, act, h = self._inputs(obs, state, episode_start)
        plan, planned_at = state.plan.copy(), state.planned_at.copy()
        steps = np.where(episode_start, 0, state.steps)
        self.episodes += int(np.count_nonzero(episode_start))
        u = np.empty((B, self.nu))
        for i in range(B):
            k = int(steps[i])
            if episode_start[i] or planned_at[i] < 0 or k - planned_at[i] >= self.options.replan_every:
                s0 = np.concatenate([lqg.z[i, :nz], act[0][i], act[1][i].reshape(-1)])
                bias = lqg.z[i, nz + 3:] if self.lqg.nw else None
                u_prev = np.zeros(self.nu) if episode_start[i] else (
                    state.lqg.cmd[i] if self.alloc is None and self.thrusters is None else state.own_cmd[i])
                U, status = self._solve(s0, bias, u_prev, None if h is None else h[i])
                if U is None:
                    self._fallback(i, k, status)
                    planned_at[i] = -1
                    u[i] = u_lqg[i]
                    continue
                plan[i], planned_at[i] = U, k
            u[i] = plan[i, k - planned_at[i]]
        u = np.clip(u, -self.max_torque, self.max_torque)
        if self.thrusters is not None:    # duties; the estimator is fed their mean hub torque
            u = np.clip(u, 0.0, self.max_torque)
            body = u @ base_env(self.env).core.thruster_torques
            return u, _MPCState(dataclasses.replace(lqg, cmd=body), plan, planned_at, steps + 1, act, u)
        if self.alloc is None:
            return u, _MPCState(dataclasses.replace(lqg, cmd=u), plan, planned_at, steps + 1)
        # the LQG's estimator is fed the commands' hub torque -A^T u (Eq. 15b')
        body = -(u @ self.model.wheel_arrays.axes)
        return u, _MPCState(dataclasses.replace(lqg, cmd=body), plan, planned_at, steps + 1, act, u)
