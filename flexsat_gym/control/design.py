"""Linear design models for the classical baselines, from :meth:`HybridModel.linearize`.

The controllers act on the attitude/elastic subsystem ``z = [e (3), omega (3), eta (N),
eta_dot (N)]`` of the linearised state ``[R, e, V, omega, eta, eta_dot]`` at rest: at rest the
translation (R, V) is driven by the torque but never feeds back into z (no gyroscopic or
gravity coupling), so dropping it is exact (a test checks the zero block).  The env holds the
torque over each control step, so the design model is the exact zero-order-hold discretisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from flexsat_gym.dynamics import HybridModel

__all__ = ["DesignModel", "WeightOptions", "reward_weights",
           "design_model", "dlqr", "kalman_gain", "first_flexible_mode",
           "reachable_response", "thruster_input_map"]


@dataclass(frozen=True)
class DesignModel:
    """ZOH-discretised attitude/elastic subsystem ``z+ = Ad z + Bd tau`` (tau in N m)."""

    A: np.ndarray          # continuous (nz, nz)
    B: np.ndarray          # continuous (nz, 3)
    Ad: np.ndarray
    Bd: np.ndarray
    dt: float
    n_elastic: int
    idx: np.ndarray        # rows of z in the linearize layout

    @property
    def nz(self) -> int:
        return self.A.shape[0]


def design_model(model: HybridModel, dt: float | None = None) -> DesignModel:
    """Linearise ``model`` at rest and discretise with a zero-order hold of ``dt`` [s]."""
    dt = model.dt if dt is None else float(dt)
    A, B = model.linearize(model.state())
    N = model.n_elastic
    idx = np.r_[3:6, 9:12, 12:12 + 2 * N]
    trans = np.r_[0:3, 6:9]
    coupling = np.abs(A[np.ix_(idx, trans)]).max() if N or True else 0.0
    if coupling > 1e-9 * max(1.0, np.abs(A).max()):
        raise ValueError("design_model: translation feeds back into the attitude/elastic subsystem "
                         f"(max |coupling| {coupling:.3g}); expected a linearisation at rest")
    Ar, Br = A[np.ix_(idx, idx)], B[idx]
    n = Ar.shape[0]
    Mx = np.zeros((n + 3, n + 3))
    Mx[:n, :n], Mx[:n, n:] = Ar * dt, Br * dt
    E = expm(Mx)
    return DesignModel(Ar, Br, E[:n, :n], E[:n, n:], dt, N, idx)


def thruster_input_map(model: HybridModel, dm: DesignModel) -> np.ndarray:
    """The ZOH-discretised map (nz, n_thrusters) from the thrusters' firing levels, held over a
    step, to the design state ``z = [e, omega, eta, eta_dot]`` of ``dm``, at rest: the levels
    enter the derivative linearly (Eq. 21: hub torque and modal forces; their net force moves
    only the translation, which the design state leaves out), so each column is the derivative
    with that thruster firing less the derivative without."""
    x0 = model.state()
    f0 = model.rhs(x0)
    N, n = model.n_elastic, model.n_thrusters
    Bc = np.zeros((dm.nz, n))
    for j in range(n):
        level = np.zeros(n)
        level[j] = 1.0
        f = model.rhs(x0, thrust=level) - f0
        Bc[3:6, j] = f[model.sl_omega]
        Bc[6 + N:, j] = f[model.sl_eta_dot]
    nz, dt = dm.nz, dm.dt
    Mx = np.zeros((nz + n, nz + n))
    Mx[:nz, :nz], Mx[:nz, nz:] = dm.A * dt, Bc * dt
    return expm(Mx)[:nz, nz:]


def reachable_response(dm: DesignModel, C: np.ndarray, max_torque, steps: int) -> np.ndarray:
    """The largest ``|y_i|`` (``y = C z``, C of shape (n_y, nz)) that any torque history within
    the bounds ``|tau_j| <= max_torque[j]`` [N m] reaches from rest within ``steps`` control
    steps, on the linearised ZOH model: the L1 norm of the impulse response,
    ``sum_k |C Ad^k Bd| max_torque`` (bang-bang on the sign of the time-reversed impulse
    response attains it).  Returns (n_y,).  E.g. C = the strain map on the eta rows: whether
    any admissible action can reach a structural limit at all."""
    tm = np.broadcast_to(np.asarray(max_torque, dtype=float), (3,))
    CA = np.array(C, dtype=float)     # C Ad^k, k = 0, 1, ...
    total = np.zeros(C.shape[0])
    for _ in range(int(steps)):
        total += np.abs(CA @ dm.Bd) @ tm
        CA = CA @ dm.Ad
    return total


def dlqr(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Discrete LQR gain K (u = -K z) minimising sum z^T Q z + u^T R u."""
    P = solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


def kalman_gain(Ad: np.ndarray, C: np.ndarray, W: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Steady-state gain L of the predictor–corrector Kalman filter
    ``z- = Ad z + Bd u``, ``z = z- + L (y - C z-)`` for process noise W and measurement noise V."""
    P = solve_discrete_are(Ad.T, C.T, W, V)          # a-priori covariance
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + V)


def first_flexible_mode(model: HybridModel, axis: np.ndarray, rel_threshold: float = 0.05):
    """Lowest free-free mode that a torque about ``axis`` excites and that shows in the rate
    about ``axis``: returns ``(omega_n [rad/s], zeta [-])``.

    Each elastic eigenpair of the rest linearisation gets a residue ``|c_w v| |w_l B axis|``
    (rate observability x torque controllability); the lowest-frequency pair whose residue is at
    least ``rel_threshold`` of the largest is the one an input shaper must cancel."""
    A, B = model.linearize(model.state())
    ev, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    sel = ev.imag > 1e-6
    res = np.abs(axis @ V[9:12][:, sel]) * np.abs(W[sel] @ (B @ axis))
    if res.size == 0:
        raise ValueError("first_flexible_mode: the model has no elastic modes")
    lam = ev[sel]
    ok = res >= rel_threshold * res.max()
    j = np.argmin(np.where(ok, np.abs(lam), np.inf))
    wn = float(np.abs(lam[j]))
    return wn, float(-lam[j].real / wn)


# --------------------------------------------------------------------------- reward-matched design
@dataclass(frozen=True)
class ActuatedModel:
    """The design model with the env's actuator in the loop (rate limit inactive).

    State ``s = [z (nz), T (nu), b (nu d)]``: ``z`` the attitude/elastic state, ``T`` the
    applied commands [N m] (the lag state), ``b`` the delay buffer of commands [N m], oldest
    first (``d = delay_steps``).  Input: the command ``u = action * max_torque`` [N m] of the
    ``nu`` actuator channels: the 3 body axes, or one motor torque per reaction wheel, whose
    torque on the hub is ``G T`` (``G`` (3, nu): the identity for body torque; ``-A^T`` for
    wheels with spin axes ``A``, Eq. 15b').  One control step, exactly as
    :class:`flexsat_gym.envs.actuator.Actuator` does it while the rate limit and the saturation
    are inactive::

        out = b[0] (d > 0) or u (d = 0)          delayed command
        T+  = (1 - alpha) T + alpha out          first-order lag, alpha = 1 - exp(-dt / t_lag)
        z+  = Ad z + Bd G T+                     the torque is held over the step
        b+  = [b[1:], u]

    The rate limit ``|T+ - T| <= rate_limit dt`` is a linear inequality on ``(s, u)`` (the
    oracle imposes it; the LQR controllers clip their command to it)."""

    A: np.ndarray          # (ns, ns)
    B: np.ndarray          # (ns, nu)
    nz: int
    delay: int
    alpha: float
    sl_T: slice
    sl_b: slice

    @property
    def ns(self) -> int:
        return self.A.shape[0]

    @property
    def nu(self) -> int:
        """The number of actuator channels (3 body axes, or one per reaction wheel)."""
        return self.B.shape[1]


def actuated_model(dm: DesignModel, actuator_cfg, dt: float, G: np.ndarray | None = None,
                   input_map: np.ndarray | None = None) -> ActuatedModel:
    """:class:`ActuatedModel` of ``dm`` with the actuator of ``actuator_cfg`` (ActuatorConfig) on
    the channels whose hub torque is ``G`` (3, nu) times the applied commands (None: body
    torque, ``nu = 3``), or whose discrete map into ``z`` is ``input_map`` (nz, nu) (thrusters:
    :func:`thruster_input_map`)."""
    nz, d = dm.nz, int(actuator_cfg.delay_steps)
    if input_map is not None:
        Bg = np.asarray(input_map, dtype=float)
    else:
        Bg = dm.Bd if G is None else dm.Bd @ np.asarray(G, dtype=float)
    nu = Bg.shape[1]
    tc = float(actuator_cfg.lag_time_constant)
    alpha = 1.0 - np.exp(-dt / tc) if tc > 0 else 1.0
    ns = nz + nu + nu * d
    sl_T, sl_b = slice(nz, nz + nu), slice(nz + nu, ns)
    # "out" as a linear map of (s, u)
    Os, Ou = np.zeros((nu, ns)), np.zeros((nu, nu))
    if d:
        Os[:, nz + nu:nz + 2 * nu] = np.eye(nu)
    else:
        Ou[:] = np.eye(nu)
    Ts = np.zeros((nu, ns))
    Ts[:, sl_T] = (1.0 - alpha) * np.eye(nu)
    Ts += alpha * Os                     # T+ = Ts s + Tu u
    Tu = alpha * Ou
    A, B = np.zeros((ns, ns)), np.zeros((ns, nu))
    A[:nz, :nz] = dm.Ad
    A[:nz] += Bg @ Ts
    B[:nz] = Bg @ Tu
    A[sl_T], B[sl_T] = Ts, Tu
    for j in range(d - 1):               # shift the buffer
        r, c = nz + nu + nu * j, nz + 2 * nu + nu * j
        A[r:r + nu, c:c + nu] = np.eye(nu)
    if d:
        B[ns - nu:] = np.eye(nu)
    return ActuatedModel(A, B, nz, d, float(alpha), sl_T, sl_b)


@dataclass(frozen=True)
class WeightOptions:
    """The design choices of :func:`reward_weights` (the reward itself fixes the rest).

    ``pointing_ref`` [rad]: where the linear pointing term is matched by its tangent quadratic;
    ``rate_weight`` [-]: soft penalty of the torque rate relative to ``rate_limit`` [N m/s]
    (off when either is 0 / None); ``command_weight`` [-]: the tiny regularising ``R``."""

    pointing_ref: float = 1e-3
    rate_weight: float = 0.0
    rate_limit: float | None = None
    command_weight: float = 1e-9


def reward_weights(reward_cfg, model: HybridModel, dm: DesignModel, am: ActuatedModel,
                   max_torque, strain_map: np.ndarray | None = None,
                   options: WeightOptions = WeightOptions()):
    """LQR weights ``(Q, R)`` on ``(s, u)`` of ``am`` from the second-order (quadratic)
    approximation of the env's own reward (:class:`flexsat_gym.envs.RewardConfig`), so that
    ``-(s^T Q s + u^T R u)`` approximates one step's reward near the target:

    * vibration, ``modal_energy``: ``-w_v E_el / E_s`` with ``E_el = 1/2 eta^T K eta +
      1/2 eta_dot^T Mee eta_dot`` is already quadratic: ``Q_eta = w_v K / (2 E_s)``,
      ``Q_eta_dot = w_v Mee / (2 E_s)`` (exact).  ``strain``: ``-w_v |S^T eta|² / (n s²)``:
      ``Q_eta = w_v S S^T / (n s²)`` (exact).
    * effort ``-w_e |T / T_max|² / nu`` on the applied commands (the lag state; ``nu`` = 3
      body axes, or the number of wheels): ``Q_T = w_e / (nu T_max²)`` per channel (exact).
    * pointing ``-w_p |e| / e_s`` is linear in ``|e|``, not quadratic: it is replaced by its
      tangent quadratic at ``|e| = pointing_ref`` (same value and slope there,
      ``|e| ~ (|e|² / e_ref + e_ref) / 2``): ``Q_e = w_p / (2 e_s e_ref)``.  ``pointing_ref``
      [rad] (in ``options``) is the one design choice (the size of the errors the controller should weigh as the
      reward does).
    * action rate ``-w_r |a - a_prev|² / nu``: ``R`` on the command change is not representable
      without the previous command as a state, so it enters as ``R = w_r / (nu T_max²)`` on
      the command (an upper bound of its cost for a zero-mean command).
    * the rate limit (a hard constraint, no reward term): optional soft penalty
      ``rate_weight * |(T+ - T) / (rate_limit dt)|²`` keeps the linear design inside it.
    * ``command_weight``: a tiny ``R`` that keeps the Riccati equation regular where the reward
      has no cost on the command itself (it pays for the applied torque instead).
    """
    rc = reward_cfg
    pointing_ref, rate_weight, rate_limit = options.pointing_ref, options.rate_weight, options.rate_limit
    command_weight = options.command_weight
    N, nz, ns, nu = dm.n_elastic, dm.nz, am.ns, am.nu
    tmax = np.asarray(max_torque, dtype=float)
    Q = np.zeros((ns, ns))
    Q[0:3, 0:3] = np.eye(3) * rc.pointing_weight / (2.0 * rc.pointing_scale * pointing_ref)
    if rc.vibration == "modal_energy":
        Q[6:6 + N, 6:6 + N] = rc.vibration_weight * model.inv.K / (2.0 * rc.energy_scale)
        Q[6 + N:nz, 6 + N:nz] = rc.vibration_weight * model.inv.Mee / (2.0 * rc.energy_scale)
    else:
        S = np.asarray(strain_map)
        Q[6:6 + N, 6:6 + N] = rc.vibration_weight * (S @ S.T) / (S.shape[1] * rc.strain_scale**2)
    Q[am.sl_T, am.sl_T] = np.diag(rc.effort_weight / (nu * tmax**2))
    R = np.diag(rc.action_rate_weight / (nu * tmax**2) + command_weight * rc.effort_weight / tmax**2
                + 1e-12)
    if rate_weight > 0 and rate_limit is not None:
        # T+ - T = (A_T - I_T) s + B_T u
        D = am.A[am.sl_T].copy()
        D[:, am.sl_T] -= np.eye(nu)
        Du = am.B[am.sl_T]
        w = rate_weight / (rate_limit * dm.dt) ** 2
        Q += w * D.T @ D
        R = R + w * Du.T @ Du
        N_ = w * D.T @ Du
        return Q, R, N_
    return Q, R, np.zeros((ns, nu))


def dlqr_cross(Ad, Bd, Q, R, N) -> np.ndarray:
    """Discrete LQR gain with a cross term: minimise sum s^T Q s + u^T R u + 2 s^T N u."""
    P = solve_discrete_are(Ad, Bd, Q, R, s=N)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad + N.T)
