"""The native batched FlexSat vector environment.

``gym.make_vec("FlexSat-Slew-v0", num_envs=N, vectorization_mode="vector_entry_point")`` (or
``FlexSatVectorEnv(num_envs=N, task="slew", ...)``) steps all N envs with one
:class:`FlexSatCore` — the same code as the single env, batched: one ``model.step`` on the whole
``(N, nx)`` state array per distinct physical model (one without domain randomisation).

* Seeding: ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (like ``SyncVectorEnv``); a list of
  seeds is used as given.  Env ``i`` then produces exactly the trajectory of a single
  ``FlexSatEnv`` reset with seed ``s + i`` and fed the same actions.
* Truncation: after ``max_episode_steps`` steps (the registered value), as ``TimeLimit`` does.
* Autoreset (``metadata["autoreset_mode"]``): ``"next_step"`` (default, gymnasium's default:
  the step after an episode ended resets that env and returns its first observation with
  reward 0) or ``"same_step"`` (reset inside the ending step; the last observation and info are
  in ``info["final_obs"]`` / ``info["final_info"]``, masked by ``info["_final_obs"]``); the
  SB3 adapter uses the latter.
* ``infos``: the single env's keys, batched (arrays with a leading N; ``reward_terms`` a dict of
  (N,) arrays; ``reason`` an (N,) object array of strings).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .actuator import validate_action
from .config import EnvConfig, load_config
from .core import DesignAPI, FlexSatCore
from .env import unbatch_info

__all__ = ["FlexSatVectorEnv"]

_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP}


class FlexSatVectorEnv(DesignAPI, VectorEnv):
    """N FlexSat envs stepped as one batch (see the module docstring and :class:`FlexSatEnv`).

    Args:
        num_envs: number of envs N.
        task, config, **kwargs: as for :class:`FlexSatEnv`.
        max_episode_steps: truncation length [steps]; ``"default"``: the registered value of
            the task (Vibration 600, Slew 1000, Disturbance 600); None: never truncate.
        autoreset_mode: ``"next_step"`` or ``"same_step"`` (or the ``AutoresetMode`` values).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    _members = slice(None)

    def __init__(self, num_envs: int = 1, task: Any = "vibration", config: Any = None,
                 max_episode_steps: int | str | None = "default",
                 autoreset_mode: str | AutoresetMode = "next_step", render_mode: None = None,
                 **kwargs) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or \
                num_envs < 1:
            raise ValueError(f"num_envs: expected an integer >= 1, found {num_envs!r}")
        if render_mode is not None:
            raise ValueError("render_mode: the vector env does not render; use FlexSatEnv")
        mode = _MODES.get(autoreset_mode, autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode: expected 'next_step' or 'same_step', found "
                             f"{autoreset_mode!r}")
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.config: EnvConfig = load_config(config, task=task, **kwargs)
        self.num_envs = int(num_envs)
        self.core = FlexSatCore(self.config, self.num_envs)
        high = self.core.layout.high
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (3,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        if max_episode_steps == "default":
            from . import ENV_IDS

            max_episode_steps = {t: s for t, s, _ in ENV_IDS.values()}[self.config.task.kind]
        if max_episode_steps is not None and (
                isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int)
                or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps: expected a positive integer, 'default' or "
                             f"None, found {max_episode_steps!r}")
        self.max_episode_steps = max_episode_steps
        self.render_mode = None
        self._rngs: list[np.random.Generator] | None = None
        self._needs_reset = np.zeros(self.num_envs, dtype=bool)
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)

    # --------------------------------------------------------------- controller-design API
    @property
    def model(self):
        """The nominal :class:`HybridModel` (env ``i``'s own: ``core.model_of(i)``)."""
        return self.core.model

    # --------------------------------------------------------------- VectorEnv API
    @property
    def sub_env_rngs(self) -> list[np.random.Generator]:
        """The per-env generators (env ``i`` draws only from ``sub_env_rngs[i]``)."""
        if self._rngs is None:
            self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        return self._rngs

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        if seed is not None:
            seeds = ([seed + i for i in range(self.num_envs)] if isinstance(seed, (int, np.integer))
                     else list(seed))
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset seed: expected an int or {self.num_envs} seeds, found "
                                 f"{len(seeds)}")
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        idx = np.arange(self.num_envs)
        obs, info = self.core.reset(idx, self.sub_env_rngs, options)
        info["physics"] = [self.core.params_of(i) for i in idx]
        self._needs_reset[:] = False
        self._elapsed[:] = 0
        return obs, info

    def step(self, actions):
        a = validate_action(actions, (self.num_envs, 3))
        rngs = self.sub_env_rngs
        mode = self.metadata["autoreset_mode"]
        todo = self._needs_reset
        if mode == AutoresetMode.NEXT_STEP and todo.any():
            active = ~todo
            obs, reward, terminated, info = self.core.step(a, rngs, active=active)
            ridx = np.flatnonzero(todo)
            robs, rinfo = self.core.reset(ridx, [rngs[i] for i in ridx])
            obs[ridx] = robs
            reward[ridx] = 0.0
            terminated[ridx] = False
            _scatter(info, rinfo, ridx)
            self._elapsed[ridx] = 0
        else:
            obs, reward, terminated, info = self.core.step(a, rngs)
        self._elapsed += 1
        if mode == AutoresetMode.NEXT_STEP:
            self._elapsed[todo] = 0
        truncated = (np.zeros(self.num_envs, dtype=bool) if self.max_episode_steps is None
                     else self._elapsed >= self.max_episode_steps)
        done = terminated | truncated
        if mode == AutoresetMode.NEXT_STEP:
            self._needs_reset = done
        elif done.any():
            ridx = np.flatnonzero(done)
            final_obs = np.empty(self.num_envs, dtype=object)
            final_info = np.empty(self.num_envs, dtype=object)
            for i in ridx:
                final_obs[i] = obs[i].copy()
                final_info[i] = unbatch_info(info, int(i))
            robs, rinfo = self.core.reset(ridx, [rngs[i] for i in ridx])
            obs[ridx] = robs
            _scatter(info, rinfo, ridx)
            self._elapsed[ridx] = 0
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        return obs, reward, terminated, truncated, info


def _scatter(info: dict, part: dict, idx: np.ndarray) -> None:
    """Overwrite rows ``idx`` of a batched info with those of ``part`` (for envs just reset)."""
    for k, v in part.items():
        if k == "reward_terms":
            for n, t in v.items():
                info[k][n][idx] = t
        elif isinstance(v, np.ndarray) and k in info:
            info[k][idx] = v
    for i in idx:
        info.get("reason_detail", {}).pop(int(i), None)
