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
Wrap with ``VecMonitor`` for episode statistics, with ``VecVideoRecorder`` for videos
(``render_mode="rgb_array"``).  Needs the ``train`` extra.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from .render import FrameRenderer
from .vector import FlexSatVectorEnv

__all__ = ["FlexSatSB3VecEnv", "make_sb3_vec_env"]


class FlexSatSB3VecEnv(VecEnv):
    """SB3 ``VecEnv`` view of a :class:`FlexSatVectorEnv` in same-step autoreset mode.

    ``indices`` are honoured: ``env_method("reset", indices=[0])`` resets env 0 only (through
    ``reset_mask``); ``get_attr`` of ``state``, ``target_attitude`` and ``model`` gives each
    member's own value; settings shared by the batch (everything else) cannot be changed for a
    subset, and ``set_attr``/``env_method`` on a strict subset raise ``ValueError`` saying so.
    ``render_mode="rgb_array"`` makes ``render()``/``get_images()`` draw every member (for
    ``VecVideoRecorder``)."""

    #: attributes with one value per member: name -> f(vector env, index)
    _PER_MEMBER = {
        "state": lambda v, i: v.core.x[i].copy(),
        "target_attitude": lambda v, i: v.core.q_target[i].copy(),
        "model": lambda v, i: v.core.model_of(i),
    }

    def __init__(self, venv: FlexSatVectorEnv, render_mode: str | None = None) -> None:
        if venv.metadata["autoreset_mode"] != AutoresetMode.SAME_STEP:
            raise ValueError("FlexSatSB3VecEnv: expected a FlexSatVectorEnv with "
                             "autoreset_mode='same_step', found "
                             f"{venv.metadata['autoreset_mode']}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', found {render_mode!r}")
        self.venv = venv
        self._render_mode = render_mode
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
        self.reset_infos = [{"physics": _member(info["physics"], i)}
                            for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.venv.step(self._actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        fi = info.get("final_info", {})
        for i in np.flatnonzero(done):
            infos[i] = {"terminal_observation": info["final_obs"][i],
                        "TimeLimit.truncated": bool(truncated[i] and not terminated[i]),
                        "reason": str(fi["reason"][i]),
                        "reward_terms": _member(fi["reward_terms"], i)}
        return obs, reward.astype(np.float32), done, infos

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> list[np.ndarray]:
        v = self.venv
        if getattr(self, "_frames", None) is None:   # one per member: its own exaggeration
            self._frames = [FrameRenderer(strain_limit=v.core.cfg.reward.max_strain)
                            for _ in range(self.num_envs)]
        return [f.render(v.core.model_of(i), v.core.x[i], v.core.q_target[i],
                         t=float(v.core.steps[i]) * v.core.dt, max_torque=v.core.actuator.max_torque)
                for i, f in enumerate(self._frames)]

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        idx = self._idx(indices)
        if attr_name == "render_mode":
            return [self._render_mode for _ in idx]
        if attr_name in self._PER_MEMBER:
            return [self._PER_MEMBER[attr_name](self.venv, i) for i in idx]
        return [getattr(self.venv, attr_name) for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        self._whole_batch(indices, f"set_attr({attr_name!r})")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *args, indices=None, **kwargs) -> list[Any]:
        idx = self._idx(indices)
        if method_name == "reset":
            mask = np.zeros(self.num_envs, dtype=bool)
            mask[list(idx)] = True
            opts = {**(kwargs.pop("options", None) or {}), "reset_mask": mask}
            obs, info = self.venv.reset(*args, options=opts, **kwargs)
            return [(obs[i], _member(info, i)) for i in idx]
        if method_name == "render":
            images = self.get_images()
            return [images[i] for i in idx]
        self._whole_batch(indices, f"env_method({method_name!r})")
        out = getattr(self.venv, method_name)(*args, **kwargs)
        return [out for _ in idx]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices=None) -> list[bool]:
        return [False for _ in self._idx(indices)]

    def _idx(self, indices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        idx = [indices] if isinstance(indices, (int, np.integer)) else list(indices)
        bad = [i for i in idx if not 0 <= int(i) < self.num_envs]
        if bad:
            raise IndexError(f"indices: expected env indices in [0, {self.num_envs}), found "
                             f"{bad[0]!r}")
        return [int(i) for i in idx]

    def _whole_batch(self, indices, what: str) -> None:
        if indices is not None and sorted(set(self._idx(indices))) != list(range(self.num_envs)):
            raise ValueError(f"{what}: the {self.num_envs} envs of a FlexSatVectorEnv share one "
                             f"configuration; call it for all envs (indices=None), found "
                             f"indices={indices!r}")


def _member(info: dict, i: int) -> dict:
    """Env ``i``'s entries of a gymnasium-layout batched info (masks dropped)."""
    out = {}
    for k, v in info.items():
        if k.startswith("_") or not info[f"_{k}"][i]:
            continue
        if isinstance(v, dict):
            out[k] = _member(v, i)
        else:
            x = v[i]
            out[k] = x.item() if isinstance(x, np.generic) else x
    return out


def make_sb3_vec_env(env_id: str = "FlexSat-Vibration-v0", n_envs: int = 8,
                     seed: int | None = None, render_mode: str | None = None,
                     **kwargs) -> FlexSatSB3VecEnv:
    """An SB3 ``VecEnv`` of ``n_envs`` envs of a registered FlexSat id (kwargs as for
    ``gym.make``), seeded with ``seed + i`` at its first reset; ``render_mode="rgb_array"`` for
    ``VecVideoRecorder``."""
    spec = gym.spec(env_id)
    kw = {**spec.kwargs, **kwargs}
    kw.setdefault("max_episode_steps", spec.max_episode_steps)
    venv = FlexSatSB3VecEnv(FlexSatVectorEnv(num_envs=n_envs, autoreset_mode="same_step", **kw),
                            render_mode=render_mode)
    if seed is not None:
        venv.seed(seed)
    return venv
