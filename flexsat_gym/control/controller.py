"""What every controller shares: the :class:`Controller` base (batching, clipping to the action
box, the stable-baselines3 ``predict`` signature) and the reads of a FlexSat env that the
designs need (the env under its wrappers, the physical value of an observation channel, the
design state ``z = [e, omega, eta, eta_dot]``)."""

from __future__ import annotations

import numpy as np

from flexsat_gym.dynamics.rotations import quat_multiply, quat_to_rotvec

__all__ = ["Controller", "base_env", "physical", "design_state", "batch_request"]

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


def base_env(env):
    """The FlexSat env under any wrappers (single or vector)."""
    return getattr(env, "unwrapped", env)


def physical(obs: np.ndarray, ch) -> np.ndarray:
    """The sensed value of channel ``ch`` in its unit, from a batch of observations (B, n_obs)."""
    return obs[:, ch.slice].astype(float) * ch.scale


def design_state(model, x: np.ndarray, q_target: np.ndarray) -> np.ndarray:
    """The design state ``z = [e, omega, eta, eta_dot]`` (..., nz) of the state(s) ``x`` (..., nx)
    of ``model`` with target attitude(s) ``q_target`` (..., 4): ``e`` [rad] the rotation vector
    of ``q_target* ⊗ q``, ``omega`` [rad/s], modal amplitudes ``eta`` and velocities."""
    e = quat_to_rotvec(quat_multiply(q_target * _CONJ, x[..., model.sl_att]))
    return np.concatenate([e, x[..., model.sl_omega], x[..., model.sl_eta],
                           x[..., model.sl_eta_dot]], axis=-1)


def batch_request(obs, state, episode_start) -> tuple[np.ndarray, bool, np.ndarray]:
    """A ``predict`` call's inputs as a batch: the observations (B, n_obs), whether one
    observation was given, and the episode starts (B,) bool (all True without a ``state``; all
    False without ``episode_start`` but with a state)."""
    obs = np.asarray(obs)
    single = obs.ndim == 1
    O = obs[None] if single else obs
    B = O.shape[0]
    if state is None:
        return O, single, np.full(B, True)
    if episode_start is None:
        return O, single, np.full(B, False)
    return O, single, np.broadcast_to(np.asarray(episode_start, dtype=bool).reshape(-1), (B,)).copy()


class Controller:
    """Base class: batching, clipping to the action box and the SB3 ``predict`` signature."""

    name = "controller"
    #: True only for the oracle (it reads the true state, the episode's model, the disturbances)
    privileged = False

    def __init__(self, env) -> None:
        base = base_env(env)
        self.env = env
        self.layout = base.observation_layout()
        self.max_torque = np.asarray(base.max_torque, dtype=float)
        self.model = base.nominal_model if hasattr(base, "nominal_model") else base.model
        self.dt = float(base.config.dt)

    def torque(self, obs: np.ndarray, state, episode_start: np.ndarray):
        """Commands [N m] (B, nu) and the new state, for a batch of observations: body torque
        (nu = 3), or with reaction wheels, for a controller that plans them (the oracle), one
        motor torque per wheel."""
        raise NotImplementedError

    def predict(self, obs, state=None, episode_start=None, deterministic: bool = True):
        O, single, start = batch_request(obs, state, episode_start)
        tau, state = self.torque(O, state, start)
        act = np.clip(tau / self.max_torque, -1.0, 1.0).astype(np.float32)
        return (act[0] if single else act), state

    def _need(self, *names):
        for n in names:
            if n not in self.layout:
                raise ValueError(f"{self.name} baseline: the observation has no {n!r} channel "
                                 f"(has {sorted(self.layout)}); enable it in sensors.sensors")
