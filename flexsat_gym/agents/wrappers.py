"""Agent-side action transforms, applied identically in training and evaluation.

* ``action_scale`` s: the policy's action a in [-1, 1] commands s·a (a finer action resolution
  around zero torque; a policy with a small output bias then drifts less).
* ``residual`` (a baseline name, e.g. ``pd``): residual policy learning — the env receives
  clip(base(obs) + s·a, -1, 1), base the classical controller on the same raw observation; the
  policy learns a correction.  (A residual policy is reported as such, never as plain RL.)
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper


class ActionTransform:
    """``env action = clip(base(obs) + scale * a)``, batched, with the base's per-env state."""

    def __init__(self, scale: float = 1.0, residual: str | None = None, env=None) -> None:
        self.scale, self.residual = float(scale), residual
        self.base = None
        self.state = None
        if residual:
            from flexsat_gym.control import make_baseline

            self.base = make_baseline(residual, env)

    @property
    def identity(self) -> bool:
        return self.base is None and self.scale == 1.0

    def __call__(self, obs: np.ndarray, a: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0) * self.scale
        if self.base is not None:
            b, self.state = self.base.predict(obs, state=self.state, episode_start=episode_start,
                                              deterministic=True)
            a = a + b
        return np.clip(a, -1.0, 1.0).astype(np.float32)


class ActionTransformVecEnv(VecEnvWrapper):
    """Applies :class:`ActionTransform` to an SB3 VecEnv of raw (un-normalised) observations."""

    def __init__(self, venv, scale: float = 1.0, residual: str | None = None) -> None:
        super().__init__(venv)
        base_env = getattr(venv, "unwrapped", venv)
        self.transform = ActionTransform(scale, residual, base_env)
        self._obs = None
        self._start = np.ones(venv.num_envs, dtype=bool)

    def reset(self):
        self._obs = self.venv.reset()
        self._start[:] = True
        return self._obs

    def step_async(self, actions):
        self.venv.step_async(self.transform(self._obs, actions, self._start))
        self._start[:] = False

    def step_wait(self):
        obs, rew, done, infos = self.venv.step_wait()
        self._obs = obs
        self._start = np.asarray(done, dtype=bool).copy()
        return obs, rew, done, infos
