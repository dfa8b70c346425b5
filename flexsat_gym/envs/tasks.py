"""The three FlexSat tasks: initial conditions, targets and disturbance torques.

A task draws its episode start per env (``initial``, at reset, from that env's ``np_random``)
and, batched over envs, the disturbance torque of each step from pre-drawn standard normal and
uniform numbers (``disturbance``; the core hands it its slice of each env's noise row, see
:mod:`flexsat_gym.envs.core`).
"""

from __future__ import annotations

import numpy as np

from flexsat_gym.dynamics import HybridModel
from flexsat_gym.dynamics.rotations import quat_from_rotvec

from .config import DisturbanceTaskConfig, SlewTaskConfig, VibrationTaskConfig
from .rewards import elastic_energy

__all__ = ["Task", "VibrationTask", "SlewTask", "DisturbanceTask", "make_task"]

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


class Task:
    """Base class.  ``n_normal`` / ``n_uniform``: random numbers per env and step it consumes."""

    n_normal = 0
    n_uniform = 0

    def __init__(self, cfg) -> None:
        self.cfg = cfg

    def initial(self, rng: np.random.Generator, model: HybridModel):
        """``(x0 (nx,), target quaternion (4,), disturbance bias torque (3,) [N m])``."""
        raise NotImplementedError

    def disturbance(self, normal: np.ndarray, uniform: np.ndarray, bias: np.ndarray,
                    dt: float) -> np.ndarray | None:
        """Body-axis disturbance torque (B, 3) [N m] for one step, or None (no disturbance)."""
        return None


class VibrationTask(Task):
    """Excited appendages, hub at the target (identity) attitude.

    The elastic state is a random combination (standard normal weights) of the elastic states
    that constant unit torques about each body axis, held for 1..``BURST_STEPS`` steps, leave
    in the spacecraft from rest (computed once per model with the batched ``model.step``), as
    after a thruster firing.  So every mode the hub torque can excite is excited, with random
    amplitude and phase, while modes it can neither excite nor damp (e.g. the symmetric
    bending of two opposite wings) start at rest: the vibration is controllable.  It is scaled
    to an elastic energy uniform in ``initial_elastic_energy``."""

    cfg: VibrationTaskConfig
    BURST_STEPS = 40

    def __init__(self, cfg) -> None:
        super().__init__(cfg)
        self._basis: dict[int, np.ndarray] = {}

    def basis(self, model: HybridModel) -> np.ndarray:
        """(3 BURST_STEPS, 2N) elastic states [eta, eta_dot] after unit torque bursts."""
        key = id(model)
        if key not in self._basis:
            X = np.tile(model.state(), (3, 1))
            tq = np.eye(3)                                  # 1 N m about x, y, z
            out = []
            for _ in range(self.BURST_STEPS):
                X = model.step(X, tq)
                out.append(np.concatenate([X[:, model.sl_eta], X[:, model.sl_eta_dot]], axis=1))
            self._basis[key] = np.concatenate(out, axis=0)
        return self._basis[key]

    def initial(self, rng, model):
        N = model.n_elastic
        basis = self.basis(model)
        z = rng.standard_normal(basis.shape[0]) @ basis
        eta, ed = z[:N], z[N:]
        e_target = rng.uniform(*self.cfg.initial_elastic_energy)
        e_now = float(elastic_energy(model, eta[None], ed[None])[0])
        k = np.sqrt(e_target / e_now) if e_now > 0 else 0.0
        x = model.state(eta=k * eta, eta_dot=k * ed)
        x[model.sl_V.start:model.sl_omega.stop] = zero_momentum_velocities(model, x)
        if self.cfg.initial_rate_std > 0:
            x[model.sl_omega] += rng.normal(0.0, self.cfg.initial_rate_std, 3)
        return x, IDENTITY.copy(), np.zeros(3)


def zero_momentum_velocities(model: HybridModel, x: np.ndarray) -> np.ndarray:
    """Hub velocity and rate [V, omega] (6,) that make the total momentum of state ``x`` zero.

    The body momenta ``(p, H)`` of ``model.momenta`` are affine in ``(V, omega)`` at fixed
    ``eta``, ``eta_dot``; evaluated at zero and at the 6 unit velocities they give the map."""
    X = np.tile(x, (7, 1))
    sl = slice(model.sl_V.start, model.sl_omega.stop)
    X[:, sl] = np.vstack([np.zeros(6), np.eye(6)])
    p, H, _ = model.momenta(X)
    ph = np.concatenate([p, H], axis=1)
    return np.linalg.solve((ph[1:] - ph[0]).T, -ph[0])


class SlewTask(Task):
    """Rest at the identity; target = rotation by a random angle about the configured axis."""

    cfg: SlewTaskConfig

    def initial(self, rng, model):
        lo, hi = self.cfg.angle_range_deg
        angle = np.radians(rng.uniform(lo, hi)) * (1.0 if rng.random() < 0.5 else -1.0)
        ax = self.cfg.axis
        if ax == "random":
            v = rng.standard_normal(3)
            axis = v / np.linalg.norm(v)
        elif isinstance(ax, str):
            axis = np.eye(3)["xyz".index(ax)]
        else:
            axis = np.asarray(ax, dtype=float)
        ws = self.cfg.initial_wheel_speed
        if ws and len(ws) != model.n_wheels:
            raise ValueError(f"task.initial_wheel_speed: expected {model.n_wheels} wheel speeds "
                             f"[rad/s], found {list(ws)!r}")
        x0 = model.state(wheel_speed=ws) if ws else model.state()
        return x0, quat_from_rotvec(angle * axis), np.zeros(3)


class DisturbanceTask(Task):
    """Hold the identity attitude against bias + white + impulsive disturbance torques."""

    cfg: DisturbanceTaskConfig
    n_normal = 6     # white torque (3), impulse direction (3)
    n_uniform = 2    # impulse occurrence, impulse magnitude

    def initial(self, rng, model):
        bias = rng.normal(0.0, 1.0, 3) * self.cfg.bias_torque_std
        return model.state(), IDENTITY.copy(), bias

    def disturbance(self, normal, uniform, bias, dt):
        c = self.cfg
        tau = bias + c.noise_torque_std * normal[:, 0:3]
        lo, hi = c.impulse_range
        hit = uniform[:, 0] < c.impulse_rate * dt
        mag = np.where(hit, (lo + (hi - lo) * uniform[:, 1]) / dt, 0.0)       # [N m] over dt
        d = normal[:, 3:6]
        d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        return tau + mag[:, None] * d


def make_task(cfg) -> Task:
    return {"vibration": VibrationTask, "slew": SlewTask, "disturbance": DisturbanceTask}[
        cfg.kind](cfg)
