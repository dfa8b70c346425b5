"""The native batched FlexSat vector environment.

``gym.make_vec("FlexSat-Slew-v0", num_envs=N, vectorization_mode="vector_entry_point")`` (or
``FlexSatVectorEnv(num_envs=N, task="slew", ...)``) steps all N envs with one
:class:`FlexSatCore` — the same code as the single env, batched: one ``model.step`` on the whole
``(N, nx)`` state array per distinct physical model (one without domain randomisation).

* Seeding: ``reset(seed=s)`` seeds env ``i`` with ``s + i`` (like ``SyncVectorEnv``); a list of
  seeds is used as given.  Env ``i`` then produces exactly the trajectory of a single
  ``FlexSatEnv`` reset with seed ``s + i`` and fed the same actions.
* Truncation: after ``max_episode_steps`` steps (the registered value), as ``TimeLimit`` does.
* Autoreset (``autoreset_mode``, also ``metadata["autoreset_mode"]``), exactly as
  ``SyncVectorEnv`` over the single env: ``"next_step"`` (default, gymnasium's default: the
  step after an episode ended resets that env and returns its first observation with reward 0
  and its reset info), ``"same_step"`` (reset inside the ending step; the last observation in
  ``info["final_obs"]`` (an object array), the last info in ``info["final_info"]`` (one batched
  dict), both masked by ``info["_final_obs"]``/``info["_final_info"]``; the SB3 adapter uses
  it) or ``"disabled"`` (no autoreset: reset ended envs with
  ``reset(options={"reset_mask": mask})``, TorchRL's mode; stepping an ended env raises).
* ``infos``: gymnasium's batched layout, as ``SyncVectorEnv`` builds it from the single env's
  infos: every key an array with a leading N and a ``_key`` bool mask (True where that env has
  the key); ``reward_terms`` and ``physics`` (after a reset) nested dicts of (N,) arrays with
  their own masks; ``reason`` and ``reason_detail`` object arrays.  ``DictInfoToList`` turns it
  into the single env's dicts.  ``info_format="flat"`` as for the single env (numbers only, no
  nesting), equally ``SyncVectorEnv``'s layout over single envs made with it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import ENV_IDS
from .config import EnvConfig, load_config
from .core import DesignAPI, FlexSatCore
from .env import check_keywords
from .info_format import check_info_format, flat_info

__all__ = ["FlexSatVectorEnv"]

_MODES = {"next_step": AutoresetMode.NEXT_STEP, "same_step": AutoresetMode.SAME_STEP,
          "disabled": AutoresetMode.DISABLED}


class FlexSatVectorEnv(DesignAPI, VectorEnv):
    """N FlexSat envs stepped as one batch (see the module docstring and :class:`FlexSatEnv`).

    Args:
        num_envs: number of envs N.
        task, config, kwargs: as for :class:`FlexSatEnv` (the keyword arguments likewise).
        max_episode_steps: truncation length [steps]; ``"default"``: the registered value of
            the task (Vibration 600, Slew 1000, Disturbance 600); None: never truncate.
        autoreset_mode: ``"next_step"``, ``"same_step"`` or ``"disabled"`` (or the
            ``AutoresetMode`` values).
        info_format: ``"nested"`` or ``"flat"`` (:mod:`flexsat_gym.envs.info_format`).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}
    _members = slice(None)

    def __init__(self, num_envs: int = 1, task: Any = "vibration", config: Any = None,
                 max_episode_steps: int | str | None = "default",
                 autoreset_mode: str | AutoresetMode = "next_step", render_mode: None = None,
                 info_format: str = "nested", **kwargs) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or \
                num_envs < 1:
            raise ValueError(f"num_envs: expected an integer >= 1, found {num_envs!r}")
        if render_mode is not None:
            raise ValueError("render_mode: the vector env does not render; use FlexSatEnv")
        mode = _MODES.get(autoreset_mode, autoreset_mode) if isinstance(autoreset_mode, str) \
            else autoreset_mode
        if mode not in tuple(AutoresetMode):
            try:
                mode = AutoresetMode(mode)
            except ValueError:
                raise ValueError(f"autoreset_mode: expected 'next_step', 'same_step', "
                                 f"'disabled' or an AutoresetMode, found {autoreset_mode!r}") \
                    from None
        self.metadata = {**self.metadata, "autoreset_mode": mode}
        self.info_format = check_info_format(info_format)
        check_keywords(type(self).__name__, kwargs)
        self.config: EnvConfig = load_config(config, task=task, **kwargs)
        self.num_envs = int(num_envs)
        self.core = FlexSatCore(self.config, self.num_envs)
        high = self.core.layout.high
        self.single_observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.single_action_space = self.core.action_space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        if max_episode_steps == "default":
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
        self._obs: np.ndarray | None = None
        self._all = np.ones(self.num_envs, dtype=bool)

    # --------------------------------------------------------------- controller-design API
    @property
    def model(self):
        """The nominal :class:`HybridModel` (env ``i``'s own: ``core.model_of(i)``)."""
        return self.core.model

    # --------------------------------------------------------------- VectorEnv API
    @property
    def autoreset_mode(self) -> AutoresetMode:
        """The autoreset mode (as ``SyncVectorEnv.autoreset_mode``; also in ``metadata``)."""
        return self.metadata["autoreset_mode"]

    @property
    def sub_env_rngs(self) -> list[np.random.Generator]:
        """The per-env generators (env ``i`` draws only from ``sub_env_rngs[i]``)."""
        if self._rngs is None:
            self._rngs = [seeding.np_random(None)[0] for _ in range(self.num_envs)]
        return self._rngs

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        """Reset all envs, or with ``options={"reset_mask": m}`` (a (N,) bool array) only the
        envs where ``m`` is True (the others keep their state and observation), exactly as
        ``SyncVectorEnv`` does; the other options are the single env's."""
        try:
            return self._reset(seed, options)
        except BaseException:
            self._obs = None    # a reset that raised leaves every env needing one (ResetNeeded)
            self._needs_reset[:] = True
            raise

    def _reset(self, seed, options):
        """:meth:`reset`'s work."""
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is not None:
            if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_ or \
                    mask.shape != (self.num_envs,) or not mask.any():
                raise ValueError(f"reset options['reset_mask']: expected a bool numpy array of "
                                 f"shape ({self.num_envs},) with at least one True, found "
                                 f"{mask!r}")
        else:
            mask = np.ones(self.num_envs, dtype=bool)
        if seed is not None:
            seeds = ([seed + i for i in range(self.num_envs)] if isinstance(seed, (int, np.integer))
                     else list(seed))
            if len(seeds) != self.num_envs:
                raise ValueError(f"reset seed: expected an int or {self.num_envs} seeds, found "
                                 f"{len(seeds)}")
            rngs = self.sub_env_rngs
            for i in np.flatnonzero(mask):
                if seeds[i] is not None:
                    rngs[i] = seeding.np_random(seeds[i])[0]
        idx = np.flatnonzero(mask)
        obs, info = self.core.reset(idx, [self.sub_env_rngs[i] for i in idx], options or None)
        self._obs = np.zeros(self.observation_space.shape, np.float32) if self._obs is None \
            else self._obs
        self._obs[idx] = obs
        self._needs_reset[idx] = False
        self._elapsed[idx] = 0
        return self._obs.copy(), self._reset_info(idx, info)

    def step(self, actions):
        if self._obs is None:   # as gymnasium's OrderEnforcing does for a single env
            raise ResetNeeded("Cannot call step() before calling reset()")
        a = self.core.validate_action(actions, (self.num_envs, self.core.n_action))
        rngs = self.sub_env_rngs
        mode = self.metadata["autoreset_mode"]
        todo = self._needs_reset
        if todo.any() and mode == AutoresetMode.DISABLED:
            raise RuntimeError(
                f"step: envs {np.flatnonzero(todo).tolist()} ended and autoreset_mode is "
                f"DISABLED: reset them first with reset(options={{'reset_mask': mask}})")
        if mode == AutoresetMode.NEXT_STEP and todo.any():
            active = ~todo
            obs, reward, terminated, step_info = self._core_step(a, rngs, active)
            info = gym_info(step_info, active)
            ridx = np.flatnonzero(todo)
            robs, rinfo = self.core.reset(ridx, [rngs[i] for i in ridx])
            obs[ridx] = robs
            reward[ridx] = 0.0
            terminated[ridx] = False
            merge_info(info, self._reset_info(ridx, rinfo))
            self._elapsed[ridx] = -1
        else:
            obs, reward, terminated, step_info = self._core_step(a, rngs, None)
            info = gym_info(step_info, self._all)
        self._elapsed += 1
        truncated = (np.zeros(self.num_envs, dtype=bool) if self.max_episode_steps is None
                     else self._elapsed >= self.max_episode_steps)
        done = terminated | truncated
        if mode == AutoresetMode.SAME_STEP and done.any():
            ridx = np.flatnonzero(done)
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in ridx:
                final_obs[i] = obs[i].copy()
            final_info = gym_info(step_info, done)
            info = gym_info(step_info, ~done)
            robs, rinfo = self.core.reset(ridx, [rngs[i] for i in ridx])
            obs[ridx] = robs
            merge_info(info, self._reset_info(ridx, rinfo))
            self._elapsed[ridx] = 0
            info["final_obs"], info["_final_obs"] = final_obs, done.copy()
            info["final_info"], info["_final_info"] = final_info, done.copy()
        else:
            self._needs_reset = done
        self._obs = obs
        return obs.copy(), reward, terminated, truncated, info

    def _core_step(self, a: np.ndarray, rngs: list, active: np.ndarray | None):
        """The core's step, its info in this env's ``info_format``."""
        obs, reward, terminated, info = self.core.step(a, rngs, active=active)
        if self.info_format == "flat":
            info = flat_info(info, self.core.params_batch(slice(None)))
        return obs, reward, terminated, info

    def _reset_info(self, idx: np.ndarray, info: dict) -> dict:
        """gymnasium layout of the reset info of envs ``idx`` (with their ``physics``)."""
        if self.info_format == "flat":
            full = _rows_to_batch(flat_info(info, self.core.params_batch(idx)), idx,
                                  self.num_envs)
        else:
            full = _rows_to_batch(info, idx, self.num_envs)
            full["physics"] = _dicts_to_batch([self.core.params_of(i) for i in idx], idx,
                                              self.num_envs)
        mask = np.zeros(self.num_envs, dtype=bool)
        mask[idx] = True
        return gym_info(full, mask)


def _rows_to_batch(info: dict, idx: np.ndarray, n: int) -> dict:
    """Spread an info of ``len(idx)`` rows over a batch of ``n`` (zeros elsewhere)."""
    out = {}
    for k, v in info.items():
        if isinstance(v, dict):
            out[k] = _rows_to_batch(v, idx, n) if k == "reward_terms" else \
                {int(idx[j]): t for j, t in v.items()}
        else:
            b = np.zeros((n, *v.shape[1:]), dtype=v.dtype)
            b[idx] = v
            out[k] = b
    return out


def _dicts_to_batch(dicts: list[dict], idx: np.ndarray, n: int) -> dict:
    out = {}
    for k in dicts[0]:
        b = np.zeros(n)
        b[idx] = [d[k] for d in dicts]
        out[k] = b
    return out


def _scalar_dtype(v: np.ndarray) -> np.dtype:
    """The dtype ``SyncVectorEnv`` gives a 1-d info entry (built from the Python scalars the
    single env returns: float -> float64, int -> int64, bool -> bool)."""
    if v.dtype == object:
        return v.dtype
    return np.zeros(1, dtype=type(np.zeros(1, v.dtype)[0].item())).dtype


def gym_info(info: dict, mask: np.ndarray) -> dict:
    """The core's batched info in the layout ``SyncVectorEnv`` gives over single envs: the
    rows where ``mask`` is True, zeros/None elsewhere, with ``_key`` masks;
    ``reward_terms`` and ``physics`` nested dicts of arrays; ``reason_detail`` an object array
    (present only where some env has one).  An all-False mask gives ``{}``."""
    n = len(mask)
    if not mask.any():
        return {}
    out: dict = {}
    for k, v in info.items():
        if k == "reason_detail":
            d = np.full(n, None, dtype=object)
            m = np.zeros(n, dtype=bool)
            for i, text in v.items():
                if mask[i]:
                    d[i], m[i] = text, True
            if m.any():
                out[k], out[f"_{k}"] = d, m
            continue
        if isinstance(v, dict):
            out[k] = gym_info(v, mask)
        else:
            dtype = _scalar_dtype(v) if v.ndim == 1 else v.dtype
            if mask.all():
                a = v if v.dtype == dtype else v.astype(dtype)
            else:
                a = (np.full(n, None, dtype=object) if np.dtype(dtype) == np.dtype(object)
                     else np.zeros(v.shape, dtype=dtype))
                a[mask] = v[mask]
            out[k] = a
        out[f"_{k}"] = mask.copy()
    return out


def merge_info(info: dict, part: dict) -> None:
    """Add ``part`` (a gymnasium-layout info) to ``info`` where ``part``'s masks are True."""
    for k, v in part.items():
        if k.startswith("_"):
            continue
        m = part[f"_{k}"]
        if k not in info:
            info[k], info[f"_{k}"] = v, m.copy()
        elif isinstance(v, dict):
            merge_info(info[k], v)
            info[f"_{k}"] |= m
        else:
            info[k][m] = v[m]
            info[f"_{k}"] |= m
