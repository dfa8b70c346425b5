"""On/off thrusters under a body-torque controller: torque allocation to thruster duty cycles, the
pulse-width pulse-frequency (PWPF) modulator, and the wrapper that lets the body-torque
baselines (and ``mpc``) fly an env with ``actuator.kind: thrusters``.

The classical scheme (Wie, *Space Vehicle Dynamics and Control*, § 7.3; Krovel 2005):

1. **Allocation.** A thruster ``j`` firing for the fraction ``d_j`` of a step gives the hub the
   mean torque ``d_j t_j`` (``t_j = r_j x f_j`` about O, undeformed lever).  The commanded torque
   ``tau`` [N m] is met by the duties of least weighted propellant among those closest to it::

       d = argmin_{0 <= d <= d_max} |T d - tau|^2 + rho |W d|^2,     T = [t_1 ... t_n] (3 x n)

   solved as a bounded least-squares problem (:func:`scipy.optimize.lsq_linear`, a maintained
   solver).  ``W`` weighs each thruster's propellant flow, and thrusters on an appendage by
   ``appendage_weight`` more (their force bends the structure); ``d_max`` is the largest duty
   the valve command reaches (``pulse_time / dt`` with on/off commands).
2. **Modulation** (on/off commands only).  Per thruster, a first-order filter of the duty error
   drives a Schmitt trigger::

       f_{k+1} = a f_k + K_m (1 - a) (d_k / d_max - u_k),   a = exp(-dt / tau_m)
       u_{k+1} = 1 if f_{k+1} >= U_on,  0 if f_{k+1} <= U_off,  else u_k

   so a steady duty request becomes pulses whose mean follows it (dead zone ``U_on / K_m`` of
   ``d_max``).  With duty-cycle commands the duties go to the env directly (it rounds them to the
   valve resolution and drops on-times under the minimum impulse bit).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.optimize import lsq_linear

from flexsat_gym.envs.actuator import thruster_torque_capacity

from .allocation import BodyTorqueView
from .controller import base_env, batch_request

__all__ = ["ThrusterAllocation", "PWPFModulator", "ThrusterModulatedController"]


@dataclass(frozen=True)
class ThrusterAllocation:
    """Torque to duty cycles by bounded weighted least squares (module docstring, step 1).

    Attributes:
        torques: full-thrust torques about O (n, 3) [N m].
        weights: per-thruster propellant weights (n,) [-], > 0.
        max_duty: the largest duty [-] in (0, 1].
        rho: the weight [(N m)²] of the propellant term against the torque error.
    """

    torques: np.ndarray
    weights: np.ndarray
    max_duty: float = 1.0
    rho: float = 1e-4

    def allocate(self, torque: np.ndarray) -> np.ndarray:
        """Duties (B, n) in [0, max_duty] for commanded torques (B, 3) [N m]."""
        T = np.asarray(self.torques, float).T
        A = np.vstack([T, np.sqrt(self.rho) * np.diag(self.weights)])
        n = T.shape[1]
        out = np.zeros((len(torque), n))
        for b, tau in enumerate(np.asarray(torque, float)):
            if not np.any(tau):
                continue
            rhs = np.concatenate([tau, np.zeros(n)])
            out[b] = lsq_linear(A, rhs, bounds=(0.0, self.max_duty), method="bvls").x
        return np.clip(out, 0.0, self.max_duty)


@dataclass
class PWPFModulator:
    """Pulse-width pulse-frequency modulation of duty requests (module docstring, step 2).

    Attributes:
        dt: control step [s].
        gain: ``K_m`` [-];  time_constant: ``tau_m`` [s];
        on: ``U_on`` and off: ``U_off`` [-] the Schmitt trigger's thresholds (0 < off < on).
    """

    dt: float
    gain: float = 4.5
    time_constant: float = 0.4
    on: float = 0.45
    off: float = 0.15

    def __post_init__(self) -> None:
        if not (self.gain > 0 and self.time_constant > 0 and 0 < self.off < self.on):
            raise ValueError(f"PWPFModulator: expected gain > 0, time_constant > 0 [s] and "
                             f"0 < off < on, found gain={self.gain}, time_constant="
                             f"{self.time_constant}, on={self.on}, off={self.off}")
        self.decay = float(np.exp(-self.dt / self.time_constant))

    def step(self, request: np.ndarray, state: tuple[np.ndarray, np.ndarray]):
        """On/off commands (B, n) for requests (B, n) in [0, 1] (fractions of the largest duty)
        and the new state ``(f, u)``."""
        f, u = state
        f = self.decay * f + self.gain * (1.0 - self.decay) * (request - u)
        u = np.where(f >= self.on, 1.0, np.where(f <= self.off, 0.0, u))
        return u, (f, u)


class ThrusterModulatedController:
    """A body-torque baseline on an env with thrusters: its torque is allocated to duty cycles
    (:class:`ThrusterAllocation`) and, with on/off commands, modulated (:class:`PWPFModulator`).

    ``make`` builds the baseline on the env's body-torque view, whose ``max_torque`` is the hub
    thrusters' torque capacity per axis at the largest duty (the appendages' thrusters are the
    allocation's reserve);
    ``appendage_weight`` [-] multiplies the allocation weight of thrusters on an appendage;
    ``modulator`` holds :class:`PWPFModulator`'s options.

    The baseline sees the reward with the propellant term as a quadratic effort term: the
    propellant of a hub couple grows with ``|tau|`` (c [1/(N m)] per unit torque and step), and
    ``c |tau|`` is replaced by its tangent quadratic at ``|tau| = propellant_ref`` times the
    capacity (same value and slope there), as :func:`flexsat_gym.control.design.reward_weights`
    does with the pointing term: ``effort_weight = 3 T_max² c / (2 tau_ref)``."""

    def __init__(self, env, make, appendage_weight: float = 30.0, modulator: dict | None = None,
                 propellant_ref: float = 1.0) -> None:
        base = base_env(env)
        valves = base.core.actuator
        self.on_off = valves.on_off
        self.max_duty = valves.max_duty
        ths = base.nominal_model.spacecraft.thrusters
        ta = base.nominal_model.thruster_arrays
        w = ta.mass_flow / ta.mass_flow.max()
        w = w * np.array([appendage_weight if th.appendage is not None else 1.0 for th in ths])
        self.allocation = ThrusterAllocation(base.core.thruster_torques, w, self.max_duty)
        self.modulator = PWPFModulator(valves.dt, **(modulator or {}))
        hub = np.array([th.appendage is None for th in ths])
        capacity = thruster_torque_capacity(base.core.thruster_torques[hub]) * self.max_duty
        view = BodyTorqueView(base, capacity)
        view.config = self._design_config(base, ta, hub, capacity, propellant_ref)
        self.inner = make(view)
        self.name = self.inner.name
        self.n = len(ths)

    @staticmethod
    def _design_config(base, ta, hub: np.ndarray, capacity: np.ndarray, propellant_ref: float):
        """The env's config with the propellant term as the tangent quadratic effort term (class
        docstring); unchanged without a propellant term."""
        cfg = base.config
        rc = cfg.reward
        if not rc.propellant_weight:
            return cfg
        T = base.core.thruster_torques[hub]
        # propellant [kg] per (N m) of torque per step: the cheapest thrusters per unit torque
        per_torque = np.min(ta.mass_flow[hub] / np.maximum(np.abs(T).max(axis=1), 1e-12)) * cfg.dt
        c = rc.propellant_weight * per_torque / rc.propellant_scale
        tmax = float(np.min(capacity))
        effort = rc.effort_weight + 3.0 * tmax**2 * c / (2.0 * propellant_ref * tmax)
        return dataclasses.replace(cfg, reward=dataclasses.replace(rc, effort_weight=effort))

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        """As :meth:`flexsat_gym.control.Controller.predict`, with thruster actions: 0/1
        (``int8``) for on/off commands, duties in [0, 1] (``float32``) otherwise.  ``state``:
        ``(inner state, modulator state)``."""
        O, single, start = batch_request(obs, state, episode_start)
        B = O.shape[0]
        inner, (f, u) = state if state is not None else (None, (np.zeros((B, self.n)), np.zeros((B, self.n))))
        f, u = np.where(start[:, None], 0.0, f), np.where(start[:, None], 0.0, u)
        tau, inner = self.inner.torque(O, inner, start)
        # a controller that plans the duties itself (mpc) returns them; the others body torque
        duty = tau if getattr(self.inner, "thrusters", None) is not None else self.allocation.allocate(tau)
        if self.on_off:
            cmd, mod = self.modulator.step(duty / self.max_duty, (f, u))
            act = cmd.astype(np.int8)
        else:
            mod, act = (f, u), duty.astype(np.float32)
        return (act[0] if single else act), (inner, mod)
