"""The actuator (batched; body torque or reaction-wheel commands): action validation, delay,
first-order lag, rate limit, saturation.  See :class:`ActuatorConfig` for the order of the stages."""

from __future__ import annotations

import numpy as np

from . import step_kernels
from .config import ActuatorConfig

__all__ = ["Actuator", "ThrusterValves", "validate_action", "validate_binary_action",
           "body_torque_capacity", "thruster_torque_capacity"]


def body_torque_capacity(axes: np.ndarray, max_torque: np.ndarray) -> np.ndarray:
    """The largest body torque [N m] about each body axis (3,) that reaction wheels with spin
    ``axes`` (n_wheels, 3) and torque limits ``max_torque`` (n_wheels,) [N m] can exert (their
    torque on the hub is ``-A^T h_dot``, Eq. 15b'): ``sum_i |a_i,c| max_torque_i``."""
    return np.abs(np.asarray(axes, float)).T @ np.asarray(max_torque, float)


def thruster_torque_capacity(torques: np.ndarray) -> np.ndarray:
    """The body torque [N m] about each body axis (3,) that thrusters with full-thrust torques
    ``torques`` (n, 3) about O can give in both senses: per axis, the smaller of the sums of
    the positive and of the negative components (all thrusters of a sense firing)."""
    t = np.asarray(torques, float)
    return np.minimum(np.clip(t, 0.0, None).sum(0), np.clip(-t, 0.0, None).sum(0))


def validate_binary_action(action, shape: tuple[int, ...]) -> np.ndarray:
    """Float64 copy of an on/off ``action`` (``MultiBinary``: integers, booleans or floats, each
    exactly 0 or 1); ``ValueError`` naming the expected space otherwise."""
    space = f"MultiBinary({shape[-1]})" + (f" per env, shape {shape}" if len(shape) > 1 else "")
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError):
        raise ValueError(f"action: expected {space} (each entry 0 or 1), found {action!r}") from None
    if raw.dtype.kind not in "biuf":
        raise ValueError(f"action: expected {space} (0 or 1 as integers, booleans or floats), found "
                         f"{_kind(raw)}: {action!r}")
    if raw.shape != shape:
        raise ValueError(f"action: expected {space}, found shape {raw.shape}")
    a = raw.astype(np.float64, order="C")
    bad = np.flatnonzero((a != 0.0) & (a != 1.0))
    if bad.size:
        where = [int(i) for i in np.unravel_index(bad[0], shape)]
        raise ValueError(f"action: expected {space} (each entry 0 or 1), found {float(a[tuple(where)])!r} "
                         f"at index {where}")
    return a


def validate_action(action, shape: tuple[int, ...]) -> np.ndarray:
    """Float64 copy of ``action`` clipped to [-1, 1]; ``ValueError`` for a wrong shape or a
    NaN/inf entry (documented: out-of-range values are clipped, non-finite ones are errors) and
    for anything but real numbers (strings, bools, complex numbers, objects)."""
    try:
        raw = np.asarray(action)
    except (TypeError, ValueError):   # ragged nesting
        raise ValueError(f"action: expected an array of shape {shape} in [-1, 1], found "
                         f"{action!r}") from None
    if raw.dtype.kind not in "iuf":   # numpy would turn "0.5" into 0.5 and True into 1.0
        raise ValueError(f"action: expected real numbers (an int or float array of shape {shape}), "
                         f"found {_kind(raw)}: {action!r}")
    if raw.shape != shape:
        raise ValueError(f"action: expected shape {shape} in [-1, 1], found shape {raw.shape}")
    a = raw.astype(np.float64, order="C")
    first = step_kernels.clip_action(a)      # clips in place unless an entry is NaN/inf
    if first >= 0:
        bad = [int(i) for i in np.unravel_index(first, shape)]
        raise ValueError(f"action: expected finite values in [-1, 1], found {a[tuple(bad)]!r} "
                         f"at index {bad}")
    return a


def _kind(a: np.ndarray) -> str:
    names = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "O": "Python objects",
             "M": "dates", "m": "time deltas", "V": "structured values"}
    return f"{names.get(a.dtype.kind, 'values')} (dtype {a.dtype})"


class Actuator:
    """Maps actions (B, n) in [-1, 1] to the applied commands (B, n), with state: body torques
    [N m] (n = 3), or with ``wheel_limit`` (the reaction wheels' torque limits (n_wheels,)
    [N m]; ``wheel_axes`` (n_wheels, 3) their spin axes) the wheels' motor torque commands,
    scaled and saturated by those limits."""

    def __init__(self, cfg: ActuatorConfig, dt: float, num_envs: int,
                 wheel_limit: np.ndarray | None = None,
                 wheel_axes: np.ndarray | None = None) -> None:
        self.cfg = cfg
        if wheel_limit is None:
            self.max_torque = np.asarray(cfg.max_torque, dtype=np.float64)
            self.sat = self.max_torque if cfg.saturation is None else \
                np.asarray(cfg.saturation, float)
        else:
            self.max_torque = np.array(wheel_limit, dtype=np.float64)
            self.sat = self.max_torque
        n = self.max_torque.shape[0]
        self.n = n
        #: the largest body torque about each body axis [N m] (3,)
        self.body_max_torque = self.max_torque if wheel_axes is None else \
            body_torque_capacity(wheel_axes, self.max_torque)
        tc = cfg.lag_time_constant
        self.alpha = 1.0 - np.exp(-dt / tc) if tc > 0 else 1.0
        self.max_delta = None if cfg.rate_limit is None else cfg.rate_limit * dt
        self.torque = np.zeros((num_envs, n))               # applied command (held) [N m]
        self.buffer = np.zeros((num_envs, cfg.delay_steps, n))

    def reset(self, idx) -> None:
        self.torque[idx] = 0.0
        self.buffer[idx] = 0.0

    @staticmethod
    def validate(action, shape: tuple[int, ...]) -> np.ndarray:
        """The checked action (:func:`validate_action`)."""
        return validate_action(action, shape)

    def apply(self, action: np.ndarray) -> np.ndarray:
        """The applied commands (B, n) [N m] for validated actions (B, n) (float64, C order); the
        stages are compiled (:func:`flexsat_gym.envs.step_kernels.actuate`)."""
        out = np.empty_like(self.torque)
        step_kernels.actuate(action, self.max_torque, self.buffer, self.torque, float(self.alpha),
                         -1.0 if self.max_delta is None else float(self.max_delta), self.sat, out)
        self.torque = out
        return out


class ThrusterValves:
    """Maps thruster actions (B, n) to on-times [s] (B, n): the configured ``delay_steps``, then
    ``command`` ``"on_off"`` (1 fires for ``pulse_time``) or ``"duty_cycle"`` (the fraction of the
    step, rounded to ``pulse_resolution`` and at most ``pulse_time``; an on-time under the
    thruster's ``min_on_time`` [s] is not fired and counted in :attr:`dropped`)."""

    def __init__(self, cfg: ActuatorConfig, dt: float, num_envs: int, min_on_time: np.ndarray) -> None:
        self.cfg = cfg
        self.dt = float(dt)
        self.min_on_time = np.asarray(min_on_time, dtype=np.float64)
        self.n = n = self.min_on_time.shape[0]
        self.on_off = cfg.command == "on_off"
        #: the on-time of an "on" command, or the longest duty-cycle on-time [s]
        self.pulse_time = self.dt if cfg.pulse_time is None else float(cfg.pulse_time)
        #: the largest duty [-]: the on-time over the step of a full command
        self.max_duty = self.pulse_time / self.dt
        if np.any(self.pulse_time < self.min_on_time):
            raise ValueError(f"actuator.pulse_time: expected at least the thrusters' minimum on-time "
                             f"{float(self.min_on_time.max())} s, found {self.pulse_time} s")
        #: the effort term's normalisation: an on-time is measured against the step
        self.max_torque = np.ones(n)
        self.torque = np.zeros((num_envs, n))        # applied on-times over dt (the duty) [-]
        self.on_time = np.zeros((num_envs, n))       # applied on-times [s]
        self.dropped = np.zeros(num_envs, dtype=np.int64)
        self.buffer = np.zeros((num_envs, cfg.delay_steps, n))

    def validate(self, action, shape: tuple[int, ...]) -> np.ndarray:
        """The checked action: ``MultiBinary`` entries, or duty cycles clipped to [0, 1]."""
        if self.on_off:
            return validate_binary_action(action, shape)
        return np.clip(validate_action(action, shape), 0.0, 1.0)

    def reset(self, idx) -> None:
        for a in (self.torque, self.on_time, self.dropped, self.buffer):
            a[idx] = 0

    def apply(self, action: np.ndarray) -> np.ndarray:
        """The on-times [s] (B, n) of validated actions (B, n), after the delay."""
        if self.buffer.shape[1]:
            self.buffer = np.concatenate([self.buffer, action[:, None]], axis=1)
            action, self.buffer = self.buffer[:, 0], self.buffer[:, 1:]
        if self.on_off:
            ton = action * self.pulse_time
            self.dropped = np.zeros(len(action), dtype=np.int64)
        else:
            res = self.cfg.pulse_resolution
            ton = np.minimum(np.rint(action * self.dt / res) * res, self.pulse_time)
            short = (ton > 0.0) & (ton < self.min_on_time - 1e-12)
            self.dropped = short.sum(axis=1)
            ton = np.where(short, 0.0, ton)
        self.on_time = ton
        self.torque = ton / self.dt
        return ton
