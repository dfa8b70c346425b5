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
* ``lqr`` — discrete LQR on the full attitude/elastic state ``[e, omega, eta, eta_dot]``
  (cost: pointing, rate, modal energy, torque).  It needs the true state: taken from the
  observation's ``true_state`` channel when the env includes it, else read from the env
  (a privileged yardstick, as full-state LQR is).
* ``lqg`` — the same LQR gain on the estimate of a Kalman filter built on the env's actual sensor
  model: gyro (with the bias as an estimated random-walk state), star tracker, strain gauges
  (the env's own strain map), their noise levels, and the task's disturbance torque as process
  noise.  Each episode starts from a zero estimate with a broad covariance and uses the
  time-varying gains of that start (computed once: all envs share them) until they reach the
  steady-state gain.
* ``shaped`` — rest-to-rest slew: a bang–bang rigid feed-forward about the eigen-axis of the
  initial error, convolved with a ZV or ZVD shaper on the first flexible mode that the axis
  excites, plus PD tracking of the shaped reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat_gym.dynamics.rotations import quat_multiply, quat_to_rotvec

from .design import DesignModel, design_model, dlqr, first_flexible_mode, kalman_gain

__all__ = ["Controller", "ZeroController", "PDController", "LQRController", "LQGController",
           "ShapedSlewController", "make_baseline", "BASELINES"]

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def _base(env):
    """The FlexSat env under any wrappers (single or vector)."""
    return getattr(env, "unwrapped", env)


def _channels(env) -> dict:
    return _base(env).observation_layout()


def _physical(obs: np.ndarray, ch) -> np.ndarray:
    return obs[:, ch.slice].astype(float) * ch.scale


class Controller:
    """Base class: batching, clipping to the action box and the SB3 ``predict`` signature."""

    name = "controller"

    def __init__(self, env) -> None:
        base = _base(env)
        self.env = env
        self.layout = _channels(env)
        self.max_torque = np.asarray(base.max_torque, dtype=float)
        self.model = base.nominal_model if hasattr(base, "nominal_model") else base.model
        self.dt = float(base.config.dt)

    def torque(self, obs: np.ndarray, state, episode_start: np.ndarray):
        """Body torque [N m] (B, 3) and the new state, for a batch of observations."""
        raise NotImplementedError

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(obs)
        single = obs.ndim == 1
        O = obs[None] if single else obs
        B = O.shape[0]
        if episode_start is None:
            start = np.full(B, state is None)
        else:
            start = np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (B,)).copy()
        if state is None:
            start[:] = True
        tau, state = self.torque(O, state, start)
        act = np.clip(tau / self.max_torque, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), state

    def _need(self, *names):
        for n in names:
            if n not in self.layout:
                raise ValueError(f"{self.name} baseline: the observation has no {n!r} channel "
                                 f"(has {sorted(self.layout)}); enable it in sensors.sensors")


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
        e = _physical(obs, self.layout["attitude"])
        w = _physical(obs, self.layout["gyro"])
        return -(e @ self.Kp.T + w @ self.Kd.T), None


def default_weights(model, dm: DesignModel, max_torque: np.ndarray, e_ref: float = 0.0175,
                    w_ref: float = 0.005, energy_ref: float = 0.001):
    """LQR weights: pointing (1/e_ref²), rate (1/w_ref²), modal energy
    (E_el / energy_ref with E_el = ½ eta^T K eta + ½ eta_dot^T Mee eta_dot), torque (1/tau_max²)."""
    N = dm.n_elastic
    Q = np.zeros((dm.nz, dm.nz))
    Q[0:3, 0:3] = np.eye(3) / e_ref**2
    Q[3:6, 3:6] = np.eye(3) / w_ref**2
    Q[6:6 + N, 6:6 + N] = 0.5 * model.inv.K / energy_ref
    Q[6 + N:, 6 + N:] = 0.5 * model.inv.Mee / energy_ref
    R = np.diag(1.0 / np.asarray(max_torque, dtype=float) ** 2)
    return Q, R


class LQRController(Controller):
    """Discrete LQR on the full attitude/elastic state."""

    name = "lqr"

    def __init__(self, env, Q=None, R=None, rho: float = 1.0) -> None:
        super().__init__(env)
        self.dm = design_model(self.model, self.dt)
        Qd, Rd = default_weights(self.model, self.dm, self.max_torque)
        self.Q = Qd if Q is None else np.asarray(Q, dtype=float)
        self.R = (Rd if R is None else np.asarray(R, dtype=float)) * rho
        self.K = dlqr(self.dm.Ad, self.dm.Bd, self.Q, self.R)

    def full_state(self, obs: np.ndarray) -> np.ndarray:
        """z = [e, omega, eta, eta_dot] (B, nz), from the true_state channel or the env."""
        if "true_state" in self.layout:
            return obs[:, self.layout["true_state"].slice].astype(float)[:, self.dm.idx]
        base = _base(self.env)
        m = self.model
        X = np.atleast_2d(base.state)
        qt = np.atleast_2d(base.target_attitude)
        q = X[:, m.sl_att]
        e = quat_to_rotvec(quat_multiply(qt * _CONJ, q))
        return np.concatenate([e, X[:, m.sl_omega], X[:, m.sl_eta], X[:, m.sl_eta_dot]], axis=1)

    def torque(self, obs, state, episode_start):
        return -self.full_state(obs) @ self.K.T, None


@dataclass
class _LQGState:
    z: np.ndarray                      # (B, nz + 3) estimate [e, omega, eta, eta_dot, gyro bias]
    u: np.ndarray                      # (B, 3) last applied torque [N m]
    steps: np.ndarray                  # (B,) measurements since the episode started


class LQGController(LQRController):
    """LQR on a steady-state Kalman estimate from the env's own sensor model."""

    name = "lqg"

    def __init__(self, env, Q=None, R=None, rho: float = 1.0, torque_noise: float | None = None,
                 modal_noise: float = 1e-6, max_startup_steps: int = 2000) -> None:
        super().__init__(env, Q, R, rho)
        self._need("gyro", "attitude")
        base = _base(env)
        cfg = base.config
        dm, m = self.dm, self.model
        N, nz = dm.n_elastic, dm.nz
        na = nz + 3                                    # + gyro bias
        A = np.eye(na)
        A[:nz, :nz] = dm.Ad
        Bu = np.zeros((na, 3))
        Bu[:nz] = dm.Bd
        rows, noise, slices = [], [], []
        for name, ch in self.layout.items():
            if name == "gyro":
                Cg = np.zeros((3, na))
                Cg[:, 3:6] = np.eye(3)
                Cg[:, nz:] = np.eye(3)
                rows.append(Cg)
            elif name == "attitude":
                Ca = np.zeros((3, na))
                Ca[:, 0:3] = np.eye(3)
                rows.append(Ca)
            elif name == "strain":
                from flexsat_gym.envs.sensors import strain_map

                S, _ = strain_map(m, cfg.sensors.strain_stations)
                Cs = np.zeros((S.shape[1], na))
                Cs[:, 6:6 + N] = S.T
                rows.append(Cs)
            else:
                continue
            noise.append(np.maximum(ch.noise_std, 1e-3 * ch.scale))   # floor: keeps V > 0
            slices.append(ch)
        self.C = np.vstack(rows)
        self.Vn = np.diag(np.concatenate(noise) ** 2)
        if torque_noise is None:
            task = cfg.task
            torque_noise = float(np.hypot(getattr(task, "noise_torque_std", 0.0),
                                          getattr(task, "bias_torque_std", 0.0))) or 1e-3
        Wn = dm.Bd @ dm.Bd.T * torque_noise**2
        Wn[6:nz, 6:nz] += np.eye(nz - 6) * modal_noise**2
        Wn[3:6, 3:6] += np.eye(3) * 1e-12
        walk = cfg.sensors.gyro_bias_walk if cfg.sensors.noise else 0.0
        Wn_full = np.zeros((na, na))
        Wn_full[:nz, :nz] = Wn
        Wn_full[nz:, nz:] = np.eye(3) * max(walk**2 * self.dt, 1e-16)
        self.Af, self.Bf = A, Bu
        self.L = kalman_gain(A, self.C, Wn_full, self.Vn)
        # Time-varying gains for the start of an episode: every env shares the model and the
        # measurement schedule, so the Riccati recursion from the initial uncertainty P0 is the
        # same for all of them; it is run once here and indexed by each env's step count.
        # P0: attitude (0.2 rad)², rate (0.02 rad/s)², modal amplitudes (5 cm)², velocities
        # (0.3 m/s)², gyro bias as configured.
        bias0 = cfg.sensors.gyro_bias_std if cfg.sensors.noise else 1e-9
        P = np.diag(np.concatenate([np.full(3, 0.2**2), np.full(3, 0.02**2), np.full(N, 0.05**2),
                                    np.full(N, 0.3**2), np.full(3, max(bias0, 1e-9) ** 2)]))
        gains = []
        for _ in range(max_startup_steps):
            Lk = P @ self.C.T @ np.linalg.inv(self.C @ P @ self.C.T + self.Vn)
            gains.append(Lk)
            if np.abs(Lk - self.L).max() <= 1e-3 * np.abs(self.L).max():
                break
            Pp = P - Lk @ self.C @ P                        # a-posteriori
            P = A @ Pp @ A.T + Wn_full                      # next a-priori
        gains.append(self.L)
        self.gains = np.stack(gains)                        # (K, na, ny); the last is steady
        self._slices = slices

    def _measure(self, obs):
        return np.concatenate([_physical(obs, ch) for ch in self._slices], axis=1)

    def torque(self, obs, state, episode_start):
        B = obs.shape[0]
        y = self._measure(obs)
        if state is None or state.z.shape[0] != B:
            state = _LQGState(np.zeros((B, self.Af.shape[0])), np.zeros((B, 3)), np.zeros(B, dtype=int))
        z_prior = state.z @ self.Af.T + state.u @ self.Bf.T
        steps = state.steps.copy()
        z_prior[episode_start] = 0.0                     # new episode: prior mean 0, covariance P0
        steps[episode_start] = 0
        k = np.minimum(steps, len(self.gains) - 1)
        innov = y - z_prior @ self.C.T
        if np.all(k == k[0]):
            z = z_prior + innov @ self.gains[k[0]].T
        else:
            z = z_prior + np.einsum("bij,bj->bi", self.gains[k], innov)
        tau = -z[:, :self.dm.nz] @ self.K.T
        applied = np.clip(tau, -self.max_torque, self.max_torque)
        return tau, _LQGState(z, applied, steps + 1)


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
        e = _physical(obs, self.layout["attitude"])
        w = _physical(obs, self.layout["gyro"])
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
    """A baseline controller for ``env`` (single or vector FlexSat env) by name."""
    if name not in BASELINES:
        import difflib

        hint = difflib.get_close_matches(name, BASELINES, n=1)
        extra = f"; did you mean {hint[0]!r}?" if hint else ""
        raise ValueError(f"baseline: expected one of {sorted(BASELINES)}, found {name!r}{extra}")
    return BASELINES[name](env, **kwargs)
