"""The actuator (batched; body torque or reaction-wheel commands): action validation, delay,
first-order lag, rate limit, saturation.  See :class:`ActuatorConfig` for the order of the stages."""

from __future__ import annotations

import numpy as np

from . import step_kernels
from .config import ActuatorConfig

__all__ = ["Actuator", "validate_action", "body_torque_capacity"]


def body_torque_capacity(axes: np.ndarray, max_torque: np.ndarray) -> np.ndarray:
    """The largest body torque [N m] about each body axis (3,) that reaction wheels with spin
    ``axes`` (n_wheels, 3) and torque limits ``max_torque`` (n_wheels,) [N m] can exert (their
    torque on the hub is ``-A^T h_dot``, Eq. 15b'): ``sum_i |a_i,c| max_torque_i``."""
    return np.abs(np.asarray(axes, float)).T @ np.asarray(max_torque, float)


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

    def apply(self, action: np.ndarray) -> np.ndarray:
        """The applied commands (B, n) [N m] for validated actions (B, n) (float64, C order); the
        stages are compiled (:func:`flexsat_gym.envs.step_kernels.actuate`)."""
        out = np.empty_like(self.torque)
        step_kernels.actuate(action, self.max_torque, self.buffer, self.torque, float(self.alpha),
                         -1.0 if self.max_delta is None else float(self.max_delta), self.sat, out)
        self.torque = out
        return out
