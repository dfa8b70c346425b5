"""State layout of the hybrid model and the checks of states and inputs.

One state ``(nx,)`` or a batch ``(B, nx)`` (one code path: a single state is a batch of one)::

    attitude="quaternion"  (default)          attitude="angles" (2-1-3, Eq. 24)
    x[0:3]    R      inertial position of O [m]          same
    x[3:7]    q      unit quaternion, body->inertial     x[3:6] theta [rad]
    x[7:10]   V      velocity of O, body axes [m/s]      x[6:9]
    x[10:13]  omega  body angular velocity [rad/s]       x[9:12]
    then      eta    N elastic coordinates [m]           (see invariants.py for the ordering)
    then      eta_dot                [m/s]
    then      h      absolute axial momenta of the reaction wheels [N m s], only when the
                     spacecraft has wheels (h_i = I_i (a_i . omega + Omega_i))

A spacecraft without wheels has exactly the layout above without ``h`` (docs/physics.md § 3.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["State", "StateLayout"]


@dataclass
class State:
    """Named views into a state (or a batch of states). See the module docstring."""

    R: np.ndarray
    attitude: np.ndarray
    V: np.ndarray
    omega: np.ndarray
    eta: np.ndarray
    eta_dot: np.ndarray
    wheel_momentum: np.ndarray | None = None



class StateLayout:
    """Slices of the state vector for an attitude kind, ``n_elastic`` coordinates and
    ``n_wheels`` reaction wheels."""

    def __init__(self, attitude: str, n_elastic: int, n_wheels: int = 0) -> None:
        if attitude not in ("quaternion", "angles"):
            raise ValueError(
                f"HybridModel.attitude: expected 'quaternion' or 'angles', found {attitude!r}"
            )
        N = int(n_elastic)
        self.attitude = attitude
        self.n_elastic = N
        self.n_attitude = na = 4 if attitude == "quaternion" else 3
        o = 3 + na
        self.n_wheels = nw = int(n_wheels)
        self.nx = o + 6 + 2 * N + nw
        self.sl_R = slice(0, 3)
        self.sl_att = slice(3, o)
        self.sl_V = slice(o, o + 3)
        self.sl_omega = slice(o + 3, o + 6)
        self.sl_eta = slice(o + 6, o + 6 + N)
        self.sl_eta_dot = slice(o + 6 + N, o + 6 + 2 * N)
        self.sl_dyn = slice(o, o + 6 + 2 * N)   # the dynamic part [V, omega, eta, eta_dot]
        self.sl_wheels = slice(o + 6 + 2 * N, self.nx)   # wheel momenta h (empty without wheels)

    def pack(self, omega=(0.0, 0.0, 0.0), eta=None, eta_dot=None, V=(0.0, 0.0, 0.0),
             R=(0.0, 0.0, 0.0), attitude=None, wheel_momentum=None) -> np.ndarray:
        """A state vector; the quaternion is normalised, identity attitude when omitted;
        ``wheel_momentum`` [N m s] (absolute axial momenta, zero when omitted)."""
        N = self.n_elastic
        x = np.zeros(self.nx)
        x[self.sl_R] = _vec("R", R, 3)
        if attitude is None:
            att = np.array([1.0, 0.0, 0.0, 0.0]) if self.n_attitude == 4 else np.zeros(3)
        else:
            att = _vec("attitude", attitude, self.n_attitude)
            if self.n_attitude == 4:
                n = np.linalg.norm(att)
                if n < 1e-12:
                    raise ValueError(f"HybridModel.state attitude: expected a non-zero quaternion, "
                                     f"found {attitude!r}")
                att = att / n
        x[self.sl_att] = att
        x[self.sl_V] = _vec("V", V, 3)
        x[self.sl_omega] = _vec("omega", omega, 3)
        x[self.sl_eta] = np.zeros(N) if eta is None else _vec("eta", eta, N)
        x[self.sl_eta_dot] = np.zeros(N) if eta_dot is None else _vec("eta_dot", eta_dot, N)
        if wheel_momentum is not None:
            x[self.sl_wheels] = _vec("wheel_momentum", wheel_momentum, self.n_wheels)
        return x

    def unpack(self, x: np.ndarray) -> State:
        """Named views ``.R .attitude .V .omega .eta .eta_dot`` (and ``.wheel_momentum`` with
        wheels) of a state or a batch."""
        x = self.check_state(x)
        h = x[..., self.sl_wheels] if self.n_wheels else None
        return State(x[..., self.sl_R], x[..., self.sl_att], x[..., self.sl_V],
                     x[..., self.sl_omega], x[..., self.sl_eta], x[..., self.sl_eta_dot], h)

    def check_state(self, x, any_batch: bool = False) -> np.ndarray:
        """``x`` as an array of shape ``(nx,)`` or ``(B, nx)`` (any leading dimensions with
        ``any_batch``); ``ValueError`` naming the expected and the found shape otherwise."""
        x = np.asarray(x)
        if (x.ndim < 1 or (x.ndim > 2 and not any_batch)) or x.shape[-1] != self.nx:
            raise ValueError(
                f"HybridModel state: expected shape ({self.nx},) or (B, {self.nx}), found {x.shape}"
            )
        return x

    @staticmethod
    def check_input(name: str, u, batch: int, width: int = 3) -> np.ndarray:
        """An input (torque, force) as ``(batch, width)``: ``None`` is zero, ``(width,)`` is
        broadcast; ``ValueError`` naming the input and the shapes otherwise."""
        if u is None:
            return np.zeros((batch, width))
        u = np.asarray(u)
        if u.ndim == 1 and u.shape == (width,):
            u = np.broadcast_to(u, (batch, width))
        if u.shape != (batch, width):
            raise ValueError(
                f"HybridModel {name}: expected shape ({width},) or ({batch}, {width}), found {u.shape}"
            )
        return u


def _vec(name: str, v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float).reshape(-1) if np.ndim(v) else np.asarray([v], dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"HybridModel.state {name}: expected {n} finite numbers, found {v!r}")
    return a
