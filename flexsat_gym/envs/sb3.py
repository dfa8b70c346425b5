"""stable-baselines3 adapter: the native FlexSat vector env as an SB3 ``VecEnv``.

SB3 rejects gymnasium ``VectorEnv`` objects; :class:`FlexSatSB3VecEnv` presents a
:class:`FlexSatVectorEnv` (built with ``autoreset_mode="same_step"``, SB3's convention) through
SB3's ``VecEnv`` interface, so that SB3 algorithms train on the batched physics directly::

    from flexsat_gym.envs.sb3 import make_sb3_vec_env
    venv = make_sb3_vec_env("FlexSat-Slew-v0", n_envs=64, seed=0, sensors={"noise": False})
    model = PPO("MlpPolicy", venv).learn(100_000)

Per SB3 convention, a finished env is reset inside ``step_wait``; its last observation is in
``infos[i]["terminal_observation"]`` and ``infos[i]["TimeLimit.truncated"]`` tells truncation
from termination.  Each info also carries ``reason`` and, at episode end, ``reward_terms``.
Wrap with ``VecMonitor`` for episode statistics.  Needs the ``train`` extra.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .vector import FlexSatVectorEnv

__all__ = ["FlexSatSB3VecEnv", "make_sb3_vec_env"]


class FlexSatSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` view of a :class:`FlexSatVectorEnv` in same-step autoreset mode."""

    def __init__(self, venv: FlexSatVectorEnv) -> None:
        if venv.metadata["autoreset_mode"] != AutoresetMode.SAME_STEP:
            raise ValueError("FlexSatSB3VecEnv: expected a FlexSatVectorEnv with "
                             "autoreset_mode='same_step', found "
                             f"{venv.metadata['autoreset_mode']}")
        self.venv = venv
        super().__init__(venv.num_envs, venv.single_observation_space,
                         venv.single_action_space)
        self._actions: np.ndarray | None = None

    @property
    def unwrapped(self) -> FlexSatVectorEnv:
        return self.venv

    def reset(self):
        seeds = self._seeds
        seed = None if all(s is None for s in seeds) else [
            s if s is not None else int(np.random.SeedSequence().entropy % 2**31) for s in seeds]
        opts = self._options[0] if self._options and self._options[0] else None
        obs, info = self.venv.reset(seed=seed, options=opts)
        self.reset_infos = [{"physics": p} for p in info["physics"]]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            fi = info["final_info"][i]
            infos[i] = {"terminal_observation": info["final_obs"][i],
                        "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                        "reason": fi["reason"], "reward_terms": fi["reward_terms"]}
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        return [getattr(self.venv, attr_name) for _ in self._idx(indices)]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        out = getattr(self.venv, method_name)(*args, **kwargs)
        return [out for _ in self._idx(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False for _ in self._idx(indices)]

    def _idx(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else list(indices)


def make_sb3_vec_env(env_id: str = "FlexSat-Vibration-v0", n_envs: int = 8,
                     seed: int | None = None, **kwargs) -> FlexSatSB3VecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` envs of a registered FlexSat id (kwargs as for
    ``gym.make``), seeded with ``seed + i`` at its first reset."""
    spec = gym.spec(env_id)
    kw = {**spec.kwargs, **kwargs}
    kw.setdefault("max_episode_steps", spec.max_episode_steps)
    venv = FlexSatSB3VecEnv(FlexSatVectorEnv(num_envs=n_envs, autoreset_mode="same_step", **kw))
    if seed is not None:
        venv.seed(seed)
    return venv
