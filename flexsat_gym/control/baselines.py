"""Classical baseline controllers, evaluated side by side with RL policies.

Every controller has the stable-baselines3 policy signature::

    action, state = controller.predict(obs, state=None, episode_start=None, deterministic=True)

for one observation ``(n_obs,)`` or a batch ``(B, n_obs)`` (a vector env), returning actions in
the env's ``[-1, 1]`` units.  ``state`` carries per-env memory (estimator, clock) exactly like
an SB3 recurrent policy; ``episode_start`` (B,) resets it.  Build one with
:func:`make_baseline` (``"zero"``, ``"pd"``, ``"lqr"``, ``"lqg"``, ``"shaped"``).

Designs (all from ``model.linearize`` and the env's config; see :mod:`.design`):

* ``zero`` — no torque (the open-loop yardstick).
* ``pd`` — rigid-body PD on the sensed attitude error and rate, ``tau = -J0 (wc² e + 2 zeta wc
  omega)`` with J0 the undeformed inertia, bandwidth ``wc`` a fifth of the first flexible
  frequency (the classic rule: keep the loop well below the modes).
* ``lqr`` — discrete LQR with weights from the quadratic approximation of the env's own reward
  (:func:`.design.reward_weights`: modal energy and torque effort exact, the linear pointing term
  by its tangent quadratic at ``pointing_ref``), actuator-aware: the design state is augmented
  with the actuator's lag state and delay buffer (:func:`.design.actuated_model`); the
  controller keeps an exact copy of the actuator (it is deterministic given the commands, and
  the ``previous_action`` channel tells it the command the env really got), and clips each
  command so that the rate limit is never hit where it reaches the lag, plus a small soft
  penalty on the torque rate (``rate_weight``, 0.01 relative to the rate limit: chosen by a
  sweep on training seeds 0..9 of FlexSat-VibrationActuator-v0, never on the evaluation seeds).
  It needs the true attitude/elastic state: taken from the observation's ``true_state`` channel
  when the env includes it, else read from the env (a privileged yardstick, as full-state LQR
  is).  It designs on the nominal model (it does not know a randomised episode's structure).
* ``lqg`` — the same LQR gain on the estimate of a Kalman filter built on the env's own sensors
  only: gyro (with the bias as an estimated random-walk state), star tracker, strain gauges
  (the env's own strain map), their noise levels, and the task's disturbance torque as process
  noise; on a task with a constant disturbance torque (Disturbance) the torque bias is an
  estimated state too and is cancelled by feed-forward (without it the constant torque
  leaves a standing pointing error, since the design's pointing weight is about 1000x below
  the reward's).  Each episode starts from a zero estimate and uses the time-varying gains of
  that start (computed once: all envs share them) until they reach the steady-state gain.  The
  start covariance is the task's own (the second moment of its initial states, sampled once
  from a fixed seed; ``prior="broad"``: a broad diagonal guess).
* ``shaped`` — rest-to-rest slew: a bang–bang rigid feed-forward about the eigen-axis of the
  initial error, convolved with a ZV or ZVD shaper on the first flexible mode that the axis
  excites, plus PD tracking of the shaped reference.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass

import numpy as np

from flexsat_gym.envs.sensors import strain_map

from .allocation import WheelAllocatedController
from .controller import Controller, base_env, design_state, physical
from .design import (
    WeightOptions,
    actuated_model,
    design_model,
    dlqr_cross,
    first_flexible_mode,
    kalman_gain,
    reward_weights,
)
from .oracle import make_oracle

__all__ = ["Controller", "ZeroController", "PDController", "LQRController", "LQGController",
           "ShapedSlewController", "make_baseline", "BASELINES"]

class ZeroController(Controller):
    name = "zero"

    def torque(self, obs, state, episode_start):
        return np.zeros((obs.shape[0], 3)), None


class PDController(Controller):
    """Rigid-body PD on sensed attitude error and rate (see the module docstring)."""

    name = "pd"

    def __init__(self, env, bandwidth: float | None = None, damping: float = 0.8) -> None:
        super().__init__(env)
        self._need("gyro", "attitude")
        J0 = self.model.inv.J0
        if bandwidth is None:
            f = self.model.natural_frequencies()
            bandwidth = 0.2 * float(f.min()) if f.size else 1.0
        self.bandwidth = float(bandwidth)
        self.Kp = J0 * self.bandwidth**2
        self.Kd = J0 * (2.0 * damping * self.bandwidth)

    def torque(self, obs, state, episode_start):
        e = physical(obs, self.layout["attitude"])
        w = physical(obs, self.layout["gyro"])
        return -(e @ self.Kp.T + w @ self.Kd.T), None


@dataclass
class _ActuatorState:
    """The controller's copy of the env's actuator state (deterministic given the commands)."""

    torque: np.ndarray                 # (B, 3) applied torque T [N m]
    buffer: np.ndarray                 # (B, d, 3) delayed commands [N m], oldest first


@dataclass
class _LQRState:
    before: _ActuatorState             # the actuator copy before the last command
    cmd: np.ndarray                    # (B, 3) the last command [N m]


class LQRController(Controller):
    """Reward-matched, actuator-aware discrete LQR (see the module docstring).

    ``pointing_ref`` [rad]: where the linear pointing term is approximated by its tangent
    quadratic (:func:`.design.reward_weights`; default: 1e-3 rad for Vibration and
    Disturbance, a tenth of the smallest slew angle for Slew).  ``rate_weight``: soft penalty
    of the torque rate relative to the rate limit (only with a rate limit)."""

    name = "lqr"

    def __init__(self, env, pointing_ref: float | None = None, rate_weight: float = 0.01) -> None:
        super().__init__(env)
        base = base_env(env)
        cfg = base.config
        self.actuator_cfg = ac = cfg.actuator
        self.dm = design_model(self.model, self.dt)
        self.am = actuated_model(self.dm, ac, self.dt)
        if pointing_ref is None:
            pointing_ref = (0.1 * np.radians(max(cfg.task.angle_range_deg[0], 1.0))
                            if cfg.task.kind == "slew" else 1e-3)
        self.pointing_ref = float(pointing_ref)
        strain = None
        if cfg.reward.vibration == "strain":
            strain, _ = strain_map(self.model, cfg.sensors.strain_stations)
        options = WeightOptions(self.pointing_ref,
                                rate_weight if ac.rate_limit is not None else 0.0, ac.rate_limit)
        self.Q, self.R, self.N = reward_weights(cfg.reward, self.model, self.dm, self.am,
                                                self.max_torque, strain, options)
        self.K = dlqr_cross(self.am.A, self.am.B, self.Q, self.R, self.N)
        self.sat = self.max_torque if ac.saturation is None else np.asarray(ac.saturation, float)
        self.max_delta = None if ac.rate_limit is None else float(ac.rate_limit) * self.dt

    # -------------------------------------------------------------- actuator copy
    def _actuator_state(self, state, B, start):
        d = self.am.delay
        if state is None or state.torque.shape[0] != B:
            return _ActuatorState(np.zeros((B, 3)), np.zeros((B, d, 3)))
        st = _ActuatorState(state.torque.copy(), state.buffer.copy())
        st.torque[start] = 0.0
        st.buffer[start] = 0.0
        return st

    def _lag(self, T, out):
        """One step of the lag + rate limit + saturation (as Actuator.apply) for output ``out``."""
        a = self.am.alpha
        Tn = out if a == 1.0 else T + a * (out - T)
        if self.max_delta is not None:
            Tn = T + np.clip(Tn - T, -self.max_delta, self.max_delta)
        return np.clip(Tn, -self.sat, self.sat)

    def command(self, z: np.ndarray, act: _ActuatorState, feedforward=None) -> np.ndarray:
        """Command [N m] (B, 3) for the design state ``z`` (B, nz) and the actuator state
        ``act``, kept inside the torque bound and inside the rate limit at the step it reaches
        the lag (so the linear design model stays exact)."""
        s = np.concatenate([z, act.torque, act.buffer.reshape(len(z), -1)], axis=1)
        u = -s @ self.K.T
        if feedforward is not None:
            u = u + feedforward
        u = np.clip(u, -self.max_torque, self.max_torque)
        if self.max_delta is not None:
            T = act.torque
            for j in range(self.am.delay):          # the lag state when u leaves the buffer
                T = self._lag(T, act.buffer[:, j])
            r = self.max_delta / self.am.alpha
            u = np.clip(u, T - r, T + r)
        return u

    def advance(self, act: _ActuatorState, u: np.ndarray) -> _ActuatorState:
        """The actuator state after command ``u`` [N m] (as Actuator.apply)."""
        if self.am.delay:
            out = act.buffer[:, 0]
            buf = np.concatenate([act.buffer[:, 1:], u[:, None]], axis=1)
        else:
            out, buf = u, act.buffer
        return _ActuatorState(self._lag(act.torque, out), buf)

    def actuator_after_last(self, obs, state, start) -> _ActuatorState:
        """The actuator state now: the state before the last command advanced by the command
        the env really received (the observation's ``previous_action`` channel, when present:
        a residual policy or a wrapper may have changed it), else by the command given."""
        B = obs.shape[0]
        if state is None or state.before.torque.shape[0] != B:
            return self._actuator_state(None, B, None)
        cmd = state.cmd
        if "previous_action" in self.layout:
            cmd = obs[:, self.layout["previous_action"].slice].astype(float) * self.max_torque
        act = self.advance(state.before, cmd)
        act.torque[start] = 0.0
        act.buffer[start] = 0.0
        return act

    def full_state(self, obs: np.ndarray) -> np.ndarray:
        """z = [e, omega, eta, eta_dot] (B, nz), from the true_state channel or the env."""
        if "true_state" in self.layout:
            return obs[:, self.layout["true_state"].slice].astype(float)[:, self.dm.idx]
        base = base_env(self.env)
        return design_state(self.model, np.atleast_2d(base.state),
                            np.atleast_2d(base.target_attitude))

    def torque(self, obs, state, episode_start):
        act = self.actuator_after_last(obs, state, episode_start)
        u = self.command(self.full_state(obs), act)
        return u, _LQRState(act, u)


@dataclass
class _LQGState:
    z: np.ndarray                      # (B, na) estimate [e, omega, eta, eta_dot, gyro bias, (w)]
    before: _ActuatorState             # the actuator copy before the last command
    cmd: np.ndarray                    # (B, 3) the last command [N m]
    steps: np.ndarray                  # (B,) measurements since the episode started


class LQGController(LQRController):
    """The LQR gain on a Kalman estimate from the env's own sensors (see the module docstring)."""

    name = "lqg"

    def __init__(self, env, pointing_ref: float | None = None, rate_weight: float = 0.01,
                 torque_noise: float | None = None, modal_noise: float = 1e-4,
                 estimate_disturbance: bool | None = None, max_startup_steps: int = 2000,
                 prior: str | None = None) -> None:
        super().__init__(env, pointing_ref, rate_weight)
        self._need("gyro", "attitude")
        base = base_env(env)
        cfg = base.config
        dm = self.dm
        nz = dm.nz
        task = cfg.task
        if estimate_disturbance is None:
            estimate_disturbance = getattr(task, "bias_torque_std", 0.0) > 0
        self.nw = nw = 3 if estimate_disturbance else 0
        na = nz + 3 + nw                               # + gyro bias (+ disturbance torque)
        A = np.eye(na)
        A[:nz, :nz] = dm.Ad
        if nw:
            A[:nz, nz + 3:] = dm.Bd                    # the torque bias acts like the torque
        Bu = np.zeros((na, 3))
        Bu[:nz] = dm.Bd
        self.C, self.Vn, self._slices = self._measurement_model(cfg, na)
        Wn_full = self._process_noise(cfg, na, torque_noise, modal_noise)
        self.Af, self.Bf = A, Bu
        self.L = kalman_gain(A, self.C, Wn_full, self.Vn)
        P = self._start_covariance(base, na, prior)
        self.gains = self._startup_gains(P, Wn_full, max_startup_steps)   # (K, na, ny)

    def _measurement_model(self, cfg, na: int):
        """(C (ny, na), V (ny, ny), channels): the measured channels of the estimate
        [e, omega, eta, eta_dot, gyro bias, (w)] and their noise covariance."""
        nz, N = self.dm.nz, self.dm.n_elastic
        rows, noise, slices = [], [], []
        for name, ch in self.layout.items():
            if name == "gyro":
                Cg = np.zeros((3, na))
                Cg[:, 3:6] = np.eye(3)
                Cg[:, nz:nz + 3] = np.eye(3)
                rows.append(Cg)
            elif name == "attitude":
                Ca = np.zeros((3, na))
                Ca[:, 0:3] = np.eye(3)
                rows.append(Ca)
            elif name == "strain":
                S, _ = strain_map(self.model, cfg.sensors.strain_stations)
                Cs = np.zeros((S.shape[1], na))
                Cs[:, 6:6 + N] = S.T
                rows.append(Cs)
            else:
                continue
            noise.append(np.maximum(ch.noise_std, 1e-3 * ch.scale))   # floor: keeps V > 0
            slices.append(ch)
        return np.vstack(rows), np.diag(np.concatenate(noise) ** 2), slices

    def _process_noise(self, cfg, na: int, torque_noise, modal_noise: float) -> np.ndarray:
        """Process noise covariance (na, na): the task's torque disturbance [N m] (or
        ``torque_noise``), ``modal_noise`` on the elastic states, the gyro bias random walk and
        (estimated) the torque bias's slow walk."""
        dm, task, nz = self.dm, cfg.task, self.dm.nz
        if torque_noise is None:
            torque_noise = float(np.hypot(getattr(task, "noise_torque_std", 0.0),
                                          getattr(task, "bias_torque_std", 0.0))) or 1e-3
        Wn = dm.Bd @ dm.Bd.T * torque_noise**2
        Wn[6:nz, 6:nz] += np.eye(nz - 6) * modal_noise**2
        Wn[3:6, 3:6] += np.eye(3) * 1e-12
        walk = cfg.sensors.gyro_bias_walk if cfg.sensors.noise else 0.0
        Wn_full = np.zeros((na, na))
        Wn_full[:nz, :nz] = Wn
        Wn_full[nz:nz + 3, nz:nz + 3] = np.eye(3) * max(walk**2 * self.dt, 1e-16)
        if self.nw:   # slowly varying torque bias: a random walk of (1 % of its size per step)
            Wn_full[nz + 3:, nz + 3:] = np.eye(3) * (0.01 * max(task.bias_torque_std, 1e-3)) ** 2
        return Wn_full

    def _start_covariance(self, base, na: int, prior: str | None) -> np.ndarray:
        """P0 (na, na), the uncertainty of the zero estimate an episode starts from.

        P0 of z: "task" (default): the second moment of the task's own initial states
        (PRIOR_SAMPLES draws of the nominal model from PRIOR_SEED, never an evaluation seed):
        the start state is correlated across modes and velocities, which a diagonal guess
        ignores, and the lqg return on training seeds is higher with it than with the broad
        guess (also with the randomised structure).  "broad": attitude (0.2 rad)², rate
        (0.02 rad/s)², modal amplitudes (5 cm)², velocities (0.3 m/s)².  Then the gyro bias and
        the torque bias as configured."""
        cfg, nz, N = base.config, self.dm.nz, self.dm.n_elastic
        if prior is None:
            prior = "task"
        if prior not in ("task", "broad"):
            raise ValueError(f"prior: expected 'task' or 'broad', found {prior!r}")
        self.prior = prior
        bias0 = cfg.sensors.gyro_bias_std if cfg.sensors.noise else 1e-9
        if prior == "task":
            Pz = self._task_prior(base)
        else:
            Pz = np.diag(np.concatenate([np.full(3, 0.2**2), np.full(3, 0.02**2),
                                         np.full(N, 0.05**2), np.full(N, 0.3**2)]))
        p0 = [np.full(3, max(bias0, 1e-9) ** 2)]
        if self.nw:
            p0.append(np.full(3, max(cfg.task.bias_torque_std, 1e-3) ** 2))
        P = np.zeros((na, na))
        P[:nz, :nz] = Pz
        self.start_cov_z = Pz                               # P0 of z (nz, nz): the start prior
        P[nz:, nz:] = np.diag(np.concatenate(p0))
        return P

    def _startup_gains(self, P: np.ndarray, Wn_full: np.ndarray, max_steps: int) -> np.ndarray:
        """Time-varying gains for the start of an episode (K, na, ny), the last the steady one:
        every env shares the model and the measurement schedule, so the Riccati recursion from
        the initial uncertainty ``P`` is the same for all of them; it is run once here and
        indexed by each env's step count."""
        A = self.Af
        gains = []
        for _ in range(max_steps):
            Lk = P @ self.C.T @ np.linalg.inv(self.C @ P @ self.C.T + self.Vn)
            gains.append(Lk)
            if np.abs(Lk - self.L).max() <= 1e-3 * np.abs(self.L).max():
                break
            Pp = P - Lk @ self.C @ P                        # a-posteriori
            P = A @ Pp @ A.T + Wn_full                      # next a-priori
        gains.append(self.L)
        return np.stack(gains)

    #: draws of the task's initial state for the "task" prior, and their seed
    PRIOR_SAMPLES, PRIOR_SEED = 512, 12345

    def _task_prior(self, base) -> np.ndarray:
        """Second moment (nz, nz) of z = [e, omega, eta, eta_dot] at the task's start."""
        m, rng = self.model, np.random.default_rng(self.PRIOR_SEED)
        Z = np.empty((self.PRIOR_SAMPLES, self.dm.nz))
        for i in range(self.PRIOR_SAMPLES):
            x0, qt, _ = base.core.task.initial(rng, m)
            Z[i] = design_state(m, x0, qt)
        P = Z.T @ Z / len(Z)
        return P + np.eye(len(P)) * 1e-12 * max(np.trace(P) / len(P), 1e-30)   # keep it > 0

    def _measure(self, obs):
        return np.concatenate([physical(obs, ch) for ch in self._slices], axis=1)

    # ------------------------------------------------- what a residual policy may observe
    #: groups of :meth:`estimate_features`, in order (each scaled by one number)
    FEATURE_GROUPS = ("attitude_error", "rate", "modal_amplitude", "modal_velocity", "lag_torque",
                      "delay_buffer", "clip_deficit", "attitude_sign", "clip_sign")

    def feature_sizes(self) -> dict[str, int]:
        """Entries per group of :meth:`estimate_features`."""
        N, d = self.dm.n_elastic, self.am.delay
        return dict(zip(self.FEATURE_GROUPS, (3, 3, N, N, 3, 3 * d, 3, 3, 3)))

    def feature_scales(self) -> np.ndarray:
        """One scale per feature (F,): each group's largest RMS over an episode of the linear
        closed loop s+ = (A - B K) s from the task's start prior (the LQG's own P0 of z; the
        actuator at rest), so a feature of size one is a typical excursion; the smooth signs
        are already of size one.  Deterministic: no episode is simulated.  A group that stays
        at zero gets the largest scale of the others, never a tiny one (a tiny scale turns a
        small policy weight into a large gain); a task that starts at rest gets scale 1."""
        if getattr(self, "_scales", None) is not None:
            return self._scales
        am, nz = self.am, self.dm.nz
        P = np.zeros_like(am.A)
        P[:nz, :nz] = self.start_cov_z
        Acl = am.A - am.B @ self.K
        steps = int(getattr(base_env(self.env), "max_episode_steps", None) or 600)
        S, U = np.zeros(len(P)), np.zeros(3)
        for _ in range(steps):
            S += np.diag(P)
            U += np.diag(self.K @ P @ self.K.T)
            P = Acl @ P @ Acl.T
        rms_s, rms_u = np.sqrt(S / steps), np.sqrt(U / steps)
        sizes = self.feature_sizes()
        ends = np.cumsum([sizes[g] for g in self.FEATURE_GROUPS[:6]])   # the groups of s, in order
        rms = {g: rms_s[e - sizes[g]:e].max(initial=0.0) for g, e in zip(self.FEATURE_GROUPS, ends)}
        rms["clip_deficit"] = rms_u.max()
        top = max(rms.values())
        if top < 1e-12:        # the task starts at rest (Disturbance): no excursion to scale by
            rms, top = dict.fromkeys(rms, 1.0), 1.0
        scale = {g: (v if v > 1e-9 * top else top) for g, v in rms.items()}
        scale["attitude_sign"] = scale["clip_sign"] = 1.0
        self._scales = np.concatenate([np.full(sizes[g], scale[g]) for g in self.FEATURE_GROUPS])
        self._e_ref = 0.1 * scale["attitude_error"]
        self._d_ref = (self.max_delta / am.alpha if self.max_delta is not None
                       else 0.05 * float(np.max(self.max_torque)))
        return self._scales

    def estimate_features(self, state: _LQGState) -> np.ndarray:
        """(B, F) of what this controller knows after its last command, scaled by
        :meth:`feature_scales` (agents.wrappers ``observe_estimate``): the Kalman estimate
        z = [e, omega, eta, eta_dot], its copy of the actuator (lag state T, delay buffer), the
        clip deficit d = u_linear - u [N m] (how far the torque bound and the rate limit moved
        the linear command: where the linear law is least right), and the smooth signs
        tanh(e / e_ref), tanh(d / d_ref) (e_ref a tenth of the closed loop's attitude RMS, d_ref
        the command range the rate limit allows in one step).  Only the env's sensors enter."""
        scales = self.feature_scales()
        B, nz = state.z.shape[0], self.dm.nz
        s = np.concatenate([state.z[:, :nz], state.before.torque, state.before.buffer.reshape(B, -1)], axis=1)
        lin = -s @ self.K.T
        if self.nw:
            lin = lin - state.z[:, nz + 3:]
        d = lin - state.cmd
        f = np.concatenate([s, d, np.tanh(state.z[:, :3] / self._e_ref), np.tanh(d / self._d_ref)], axis=1)
        return f / scales

    def torque(self, obs, state, episode_start):
        B = obs.shape[0]
        y = self._measure(obs)
        if state is None or state.z.shape[0] != B:
            state = _LQGState(np.zeros((B, self.Af.shape[0])), self._actuator_state(None, B, None),
                              np.zeros((B, 3)), np.zeros(B, dtype=int))
        act = self.actuator_after_last(obs, state, episode_start)
        # prior: the model driven by the torque the actuator applied over the last step
        z_prior = state.z @ self.Af.T + act.torque @ self.Bf.T
        steps = state.steps.copy()
        z_prior[episode_start] = 0.0                     # new episode: prior mean 0, covariance P0
        steps[episode_start] = 0
        k = np.minimum(steps, len(self.gains) - 1)
        innov = y - z_prior @ self.C.T
        if np.all(k == k[0]):
            z = z_prior + innov @ self.gains[k[0]].T
        else:
            z = z_prior + np.einsum("bij,bj->bi", self.gains[k], innov)
        ff = -z[:, self.dm.nz + 3:] if self.nw else None   # cancel the estimated torque bias
        u = self.command(z[:, :self.dm.nz], act, ff)
        return u, _LQGState(z, act, u, steps + 1)


@dataclass
class _ShapeState:
    t: np.ndarray                      # (B,) time since the slew started [s]
    axis: np.ndarray                   # (B, 3) eigen-axis of the slew
    angle: np.ndarray                  # (B,) total slew angle [rad]
    T: np.ndarray                      # (B,) duration of the unshaped bang-bang profile [s]


def shaper_impulses(kind: str, wn: float, zeta: float = 0.0):
    """ZV or ZVD impulse amplitudes and times for a mode (wn [rad/s], zeta)."""
    wd = wn * np.sqrt(1.0 - zeta**2)
    K = np.exp(-zeta * np.pi / np.sqrt(1.0 - zeta**2))
    half = np.pi / wd
    if kind == "zv":
        a = np.array([1.0, K]) / (1.0 + K)
        t = np.array([0.0, half])
    elif kind == "zvd":
        a = np.array([1.0, 2 * K, K**2]) / (1.0 + K) ** 2
        t = np.array([0.0, half, 2 * half])
    else:
        raise ValueError(f"shaper: expected 'zv' or 'zvd', found {kind!r}")
    return a, t


class ShapedSlewController(Controller):
    """Input-shaped rest-to-rest slew (feed-forward + PD tracking of the shaped reference)."""

    name = "shaped"

    def __init__(self, env, shaper: str = "zvd", torque_fraction: float = 0.7,
                 bandwidth: float | None = None, damping: float = 0.8) -> None:
        super().__init__(env)
        self._need("gyro", "attitude")
        self.J0 = self.model.inv.J0
        self.pd = PDController(env, bandwidth, damping)
        self.kind = shaper
        self.torque_fraction = float(torque_fraction)
        self._modes: dict[tuple, tuple] = {}

    def _mode(self, axis):
        key = tuple(np.round(axis, 3))
        if key not in self._modes:
            self._modes[key] = first_flexible_mode(self.model, axis)
        return self._modes[key]

    def _reference(self, st: _ShapeState, i: int):
        """Shaped reference (remaining angle, rate, acceleration) about the axis at st.t[i]."""
        wn, zeta = self._mode(st.axis[i])
        amp, times = shaper_impulses(self.kind, wn, zeta)
        T, th = st.T[i], st.angle[i]
        alpha = 4.0 * th / T**2                           # bang-bang: +alpha for T/2, -alpha
        ang = rate = acc = 0.0
        for a, t0 in zip(amp, times, strict=True):
            tau = st.t[i] - t0
            if tau <= 0:
                continue
            if tau < T / 2:
                ang += a * 0.5 * alpha * tau**2
                rate += a * alpha * tau
                acc += a * alpha
            elif tau < T:
                r = T - tau
                ang += a * (th - 0.5 * alpha * r**2)
                rate += a * alpha * r
                acc -= a * alpha
            else:
                ang += a * th
        return th - ang, rate, acc

    def torque(self, obs, state, episode_start):
        B = obs.shape[0]
        e = physical(obs, self.layout["attitude"])
        w = physical(obs, self.layout["gyro"])
        if state is None or state.t.shape[0] != B:
            state = _ShapeState(np.zeros(B), np.tile([0.0, 0.0, 1.0], (B, 1)), np.zeros(B), np.ones(B))
        st = _ShapeState(state.t.copy(), state.axis.copy(), state.angle.copy(), state.T.copy())
        for i in np.flatnonzero(episode_start):
            ang = float(np.linalg.norm(e[i]))
            st.t[i] = 0.0
            st.angle[i] = ang
            st.axis[i] = -e[i] / ang if ang > 1e-9 else np.array([0.0, 0.0, 1.0])
            Ja = float(st.axis[i] @ self.J0 @ st.axis[i])
            ta = self.torque_fraction * float(np.min(self.max_torque / np.maximum(np.abs(st.axis[i]), 1e-9)))
            st.T[i] = 2.0 * np.sqrt(max(ang, 1e-9) * Ja / ta)
        tau = np.empty((B, 3))
        for i in range(B):   # per-env trajectory generation (a few scalars; not physics)
            rem, rate, acc = self._reference(st, i)
            e_ref = -st.axis[i] * rem
            w_ref = st.axis[i] * rate
            tau[i] = (self.J0 @ (st.axis[i] * acc) - self.pd.Kp @ (e[i] - e_ref)
                      - self.pd.Kd @ (w[i] - w_ref))
        st.t += self.dt
        return tau, st


BASELINES = {"zero": ZeroController, "pd": PDController, "lqr": LQRController,
             "lqg": LQGController, "shaped": ShapedSlewController}


def make_baseline(name: str, env, **kwargs) -> Controller:
    """A baseline controller for ``env`` (single or vector FlexSat env) by name.  On an env with
    ``actuator.kind: reaction_wheels`` the baseline's body torque is allocated to the wheels
    (:class:`flexsat_gym.control.allocation.WheelAllocatedController`; keywords ``null_gain``,
    ``null_share`` go to its allocation)."""
    if name == "oracle":   # privileged (flexsat_gym.control.oracle); never ranked as a controller
        return make_oracle(env, **kwargs)
    if name not in BASELINES:
        hint = difflib.get_close_matches(name, [*BASELINES, "oracle"], n=1)
        extra = f"; did you mean {hint[0]!r}?" if hint else ""
        raise ValueError(f"baseline: expected one of {sorted(BASELINES)}, found {name!r}{extra}")
    if getattr(base_env(env).config.actuator, "kind", "torque") == "reaction_wheels":
        # the baseline computes body torque; the allocation maps it to wheel commands
        opts = {k: kwargs.pop(k) for k in ("null_gain", "null_share") if k in kwargs}
        return WheelAllocatedController(env, lambda view: BASELINES[name](view, **kwargs), **opts)
    return BASELINES[name](env, **kwargs)
