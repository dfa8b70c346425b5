"""Reaction-wheel torque allocation: a commanded body torque distributed over the wheels by the
pseudo-inverse, with null-space momentum management, and the wrapper that lets the body-torque
baselines drive an env with ``actuator.kind: reaction_wheels``.

With spin axes ``a_i`` (rows of ``A``, body axes) the wheels' motor torques ``tau_w`` give the hub
the torque ``-A^T h_dot`` (Eq. 15b', less the gyroscopic ``omega x (A h)``), and ``h_dot = tau_w - f``
with the friction ``f`` (Eq. W3, W4).  So, with ``G = -A^T`` (3 x n_wheels)::

    tau_w = G^+ tau_cmd  -  k_null P_N h  +  f(Omega)        P_N = I - G^+ G

``G^+ tau_cmd`` is the least-squares (smallest-norm) distribution of the commanded torque; the
null-space term drives the part of the wheel momenta ``h`` [N m s] that exerts no body momentum
(``P_N h``) toward zero at the rate ``k_null`` [1/s] and changes no body torque (``G P_N = 0``);
``f(Omega)`` cancels the modelled friction at the sensed wheel speeds.  Commands beyond a wheel's
torque limit are handled in priority order: the null-space term up to a reserved share of the
limits (none by default), the body-torque part, then the rest of the null-space term, each in
the headroom left and scaled down uniformly (so each keeps its direction).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat_gym.dynamics.equations import wheel_friction

from .controller import base_env, batch_request, physical

__all__ = ["WheelAllocation", "WheelAllocatedController", "BodyTorqueView"]


@dataclass(frozen=True)
class WheelAllocation:
    """Pseudo-inverse allocation with null-space momentum management (module docstring).

    Attributes:
        axes: spin axes (n_wheels, 3), body axes [-].
        max_torque: wheel torque limits (n_wheels,) [N m].
        null_gain: ``k_null`` [1/s], >= 0: rate at which the null-space momentum is removed.
        null_share: the share [-] of each wheel's torque limit reserved for the null-space term
            ahead of the body torque (in [0, 1]); the rest of the term uses the headroom the
            body torque leaves.  0 (default): the body torque goes first (a reserve slows a
            slew that the pointing reward pays for by the step).
    """

    axes: np.ndarray
    max_torque: np.ndarray
    null_gain: float = 0.02
    null_share: float = 0.0

    def __post_init__(self) -> None:
        A = np.asarray(self.axes, dtype=float)
        if A.ndim != 2 or A.shape[1] != 3 or np.linalg.matrix_rank(A) < 3:
            raise ValueError(f"WheelAllocation.axes: expected (n_wheels, 3) spin axes spanning "
                             f"3 dimensions, found {self.axes!r}")
        lim = np.asarray(self.max_torque, dtype=float)
        if lim.shape != (A.shape[0],) or not np.all(lim > 0):
            raise ValueError(f"WheelAllocation.max_torque: expected {A.shape[0]} positive torques "
                             f"[N m], found {self.max_torque!r}")
        if not (np.isfinite(self.null_gain) and self.null_gain >= 0):
            raise ValueError(f"WheelAllocation.null_gain: expected a finite number >= 0 [1/s], "
                             f"found {self.null_gain!r}")
        if not (0.0 <= self.null_share <= 1.0):
            raise ValueError(f"WheelAllocation.null_share: expected a number in [0, 1] [-], found "
                             f"{self.null_share!r}")
        object.__setattr__(self, "axes", A)
        object.__setattr__(self, "max_torque", lim)

    @property
    def effectiveness(self) -> np.ndarray:
        """``G = -A^T`` (3, n_wheels): body torque [N m] per unit wheel momentum rate."""
        return -self.axes.T

    @property
    def pinv(self) -> np.ndarray:
        """``G^+`` (n_wheels, 3)."""
        return np.linalg.pinv(self.effectiveness)

    @property
    def null_projector(self) -> np.ndarray:
        """``P_N = I - G^+ G`` (n_wheels, n_wheels): the wheel-momentum directions that exert no
        body torque."""
        return np.eye(self.axes.shape[0]) - self.pinv @ self.effectiveness

    def distribute(self, torque: np.ndarray) -> np.ndarray:
        """``G^+ tau`` (B, n_wheels) [N m] for body torques ``torque`` (B, 3) [N m]."""
        return np.asarray(torque, float) @ self.pinv.T

    def null_torque(self, momentum: np.ndarray) -> np.ndarray:
        """``-k_null P_N h`` (B, n_wheels) [N m] for wheel momenta ``h`` (B, n_wheels) [N m s]."""
        return -self.null_gain * (np.asarray(momentum, float) @ self.null_projector.T)

    def allocate(self, torque: np.ndarray, momentum: np.ndarray,
                 friction: np.ndarray | None = None) -> np.ndarray:
        """Wheel torque commands (B, n_wheels) [N m] within the limits, in priority order: the
        null-space term up to ``null_share`` of each wheel's limit; the distributed body torque
        in the headroom left; the rest of the null-space term in what is left then (each part
        scaled down uniformly, so it keeps its direction and the null-space parts exert no body
        torque); plus ``friction`` (B, n_wheels) [N m] if given (clipped last)."""
        lim = self.max_torque
        tn = self.null_torque(momentum)
        first = tn / np.maximum(np.max(np.abs(tn) / (self.null_share * lim), axis=1,
                                       keepdims=True), 1.0) if self.null_share > 0 else 0.0 * tn
        out = first + _fit(self.distribute(torque), first, lim)
        out = out + _fit(tn - first, out, lim)
        if friction is not None:
            out = out + friction
        return np.clip(out, -lim, lim)


def _fit(add: np.ndarray, base: np.ndarray, lim: np.ndarray) -> np.ndarray:
    """``s add`` with the largest s in [0, 1] (per row) such that ``|base + s add| <= lim``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        room = np.where(add > 0, (lim - base) / add, np.where(add < 0, (-lim - base) / add, np.inf))
    return np.clip(np.min(room, axis=1, keepdims=True), 0.0, 1.0) * add


class BodyTorqueView:
    """The env as the body-torque baselines see it: everything of the env, but ``max_torque``
    is the wheels' body-torque capacity per axis (the env's ``body_max_torque``) and the
    observation layout has no ``previous_action`` channel (that holds wheel commands)."""

    def __init__(self, env, capacity: np.ndarray) -> None:
        self._env = env
        self.max_torque = capacity

    @property
    def unwrapped(self):
        return self

    def observation_layout(self) -> dict:
        """The env's channels less ``previous_action`` (wheel commands, not body torque)."""
        return {k: v for k, v in self._env.observation_layout().items() if k != "previous_action"}

    def __getattr__(self, name):
        return getattr(self._env, name)


class WheelAllocatedController:
    """A body-torque baseline on an env with reaction wheels: the baseline's torque is
    allocated to the wheels (:class:`WheelAllocation`) with the sensed wheel momenta
    ``h = I_w (Omega + a . omega)`` (tachometer and gyro) and friction compensation at the
    sensed speeds; ``predict`` returns the wheel action ``tau_w / max_torque``.

    ``make`` builds the baseline on the env's body-torque view (its ``max_torque`` is the
    wheels' body-torque capacity per axis)."""

    def __init__(self, env, make, null_gain: float = 0.02, null_share: float = 0.0) -> None:
        base = base_env(env)
        model = base.nominal_model
        wa = model.wheel_arrays
        self.wheels = wa
        self.allocation = WheelAllocation(wa.axes, wa.max_torque, null_gain, null_share)
        self.inner = make(BodyTorqueView(base, base.body_max_torque))
        self.name = self.inner.name
        self.layout = base.observation_layout()
        if "gyro" not in self.layout:
            raise ValueError(f"{self.name} baseline with wheel allocation: the observation has "
                             f"no 'gyro' channel (has {sorted(self.layout)})")

    def sensed_momentum(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(h, Omega)``: the wheel momenta [N m s] ``h = I_w (Omega + a . omega)`` (Eq. W1) and
        speeds [rad/s] (B, n_wheels) as the tachometer and the gyro sense them."""
        wa = self.wheels
        om = physical(obs, self.layout["wheel_speed"])
        return wa.inertia * (om + physical(obs, self.layout["gyro"]) @ wa.axes.T), om

    def wheel_torque(self, obs: np.ndarray, state, episode_start: np.ndarray):
        """Wheel torque commands (B, n_wheels) [N m] and the baseline's new state."""
        tau, state = self.inner.torque(obs, state, episode_start)
        h, om = self.sensed_momentum(obs)
        return self.allocation.allocate(tau, h, wheel_friction(self.wheels, om)), state   # (W3)

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """As :meth:`flexsat_gym.control.Controller.predict`, with wheel actions."""
        O, single, start = batch_request(obs, state, episode_start)
        tw, state = self.wheel_torque(O, state, start)
        act = np.clip(tw / self.wheels.max_torque, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), state
