"""Record chosen episodes of a FlexSat env to ``.rrd`` files: :class:`RecordEpisodes`.

Recordings of many episodes grow large, so the wrapper records selectively (every k-th episode,
a given list, or a trigger function) and writes one file per recorded episode, closed (flushed,
with its footer) when the episode ends::

    env = RecordEpisodes(gym.make("flexsat_gym:FlexSat-Slew-v0"), "recordings", every=10)

For a vector env, record one sub-env: :class:`RecordSubEnv` wraps the vector env itself (the
native batched ``FlexSatVectorEnv`` of ``gym.make_vec(..., vectorization_mode=
"vector_entry_point")``, or a ``SyncVectorEnv``), or :func:`record_sub_env` wraps one factory
of a ``SyncVectorEnv`` / ``AsyncVectorEnv``::

    venv = RecordSubEnv(gym.make_vec("FlexSat-Slew-v0", num_envs=8,
                                     vectorization_mode="vector_entry_point"),
                        "recordings", index=0, every=5)
    fns = record_sub_env([lambda: gym.make(ENV_ID)] * 8, "recordings", index=0, every=5)
    venv = gym.vector.AsyncVectorEnv(fns)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from flexsat_gym.envs.naming import entity_name

from .recorder import DEFAULT_EXAGGERATION, RerunRecorder, parse_exaggeration
from .rerun_sdk import require_rerun
from .samples import env_meta, env_sample, has_time, recorder_limits, sample_from_info

__all__ = ["RecordEpisodes", "RecordSubEnv", "EpisodeRecordingOptions", "record_sub_env",
           "capped_cubic_schedule"]


def capped_cubic_schedule(episode: int) -> bool:
    """Episodes 0, 1, 8, 27, ..., 729, then every 1000th (gymnasium's ``RecordVideo`` default)."""
    if episode < 1000:
        return int(round(episode ** (1.0 / 3))) ** 3 == episode
    return episode % 1000 == 0


@dataclass(frozen=True)
class EpisodeRecordingOptions:
    """Which episodes the recording wrappers record, and how (checked by the wrapper).

    Attributes:
        every: record every k-th episode (0, k, 2k, ...).
        episodes: record exactly these episode indices (0-based, counted from the first reset).
        episode_trigger: ``f(episode_index) -> bool``. At most one of every / episodes /
            episode_trigger; none: :func:`capped_cubic_schedule`.
        name_prefix: file-name prefix (default: the env id).
        policy: a label stored in the recordings.
        exaggeration: deflection factor in the 3-D view (``"auto"``: chosen per episode).
        spawn: also stream each recorded episode to a (spawned) viewer.
    """

    every: int | None = None
    episodes: Iterable[int] | None = None
    episode_trigger: Callable[[int], bool] | None = None
    name_prefix: str | None = None
    policy: str | None = None
    exaggeration: float | str = DEFAULT_EXAGGERATION
    spawn: bool = False


def _options(owner: str, options: EpisodeRecordingOptions | None,
             keywords: dict) -> EpisodeRecordingOptions:
    """``options``, or the options given as keywords."""
    if options is not None and keywords:
        raise TypeError(f"{owner}: give options or their keywords, not both")
    return options if options is not None else EpisodeRecordingOptions(**keywords)


class RecordEpisodes(gym.Wrapper):
    """Record chosen episodes of a FlexSat env with rerun, one ``.rrd`` file per episode.

    Args:
        env: a FlexSat env (``env.unwrapped.model`` is its HybridModel; ``info["state"]`` the
            true state).
        folder: where the files go (created): ``<folder>/<prefix>-episode-<i>.rrd``.
        options: an :class:`EpisodeRecordingOptions` (which episodes, file prefix, policy label,
            exaggeration, spawn); or its fields as keywords (``every=10``, ...).

    Attributes:
        episode_index: index of the current episode (-1 before the first reset).
        recorded_paths: the files written so far (complete once the episode ended).
    """

    def __init__(self, env: gym.Env, folder: str | Path = "recordings",
                 options: EpisodeRecordingOptions | None = None, **keywords: Any) -> None:
        super().__init__(env)
        require_rerun()   # fail now, not at the first recorded episode
        if not hasattr(env.unwrapped, "model"):
            raise ValueError("RecordEpisodes: expected a FlexSat env (env.unwrapped.model), "
                             f"found {type(env.unwrapped).__name__}")
        self._episodes = _EpisodeFiles(env, folder, _options("RecordEpisodes", options, keywords),
                                       "RecordEpisodes")
        self._n = 0

    episode_index = property(lambda self: self._episodes.index,
                             doc="index of the current episode (-1 before the first reset)")
    recorded_paths = property(lambda self: self._episodes.paths,
                              doc="the files written so far (complete once the episode ended)")
    recording = property(lambda self: self._episodes.rec is not None,
                         doc="whether the current episode is being recorded")

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._n = 0
        rec = self._episodes.begin(self.env.unwrapped.model, seed)
        if rec is not None:
            rec.log_step(**env_sample(self, obs, info, t=None if has_time(info) else 0.0))
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._n += 1
        rec = self._episodes.rec
        if rec is not None:
            t = None if has_time(info) else self._n * float(self.env.unwrapped.model.dt)
            rec.log_step(**env_sample(self, obs, info, action, t=t))
            if terminated or truncated:
                self._episodes.finish(terminated=bool(terminated))
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self._episodes.finish(interrupted=True)
        super().close()


class _EpisodeFiles:
    """Which episodes to record, and the recorder of the current one (shared by the wrappers)."""

    def __init__(self, env, folder, options: EpisodeRecordingOptions, owner: str) -> None:
        require_rerun()   # fail now, not at the first recorded episode
        every, episodes, episode_trigger = options.every, options.episodes, options.episode_trigger
        if sum(v is not None for v in (every, episodes, episode_trigger)) > 1:
            raise ValueError(f"{owner}: give at most one of every, episodes, episode_trigger")
        if every is not None:
            if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
                raise ValueError(f"{owner}.every: expected an integer >= 1, found {every!r}")
            k = int(every)
            trigger = lambda i: i % k == 0  # noqa: E731
        elif episodes is not None:
            trigger = frozenset(int(i) for i in episodes).__contains__
        elif episode_trigger is not None:
            trigger = episode_trigger
        else:
            trigger = capped_cubic_schedule
        self.trigger = trigger
        parse_exaggeration(options.exaggeration)    # a bad value fails now, not at an episode
        self.folder = Path(folder)
        self.meta = env_meta(env)
        self.prefix = options.name_prefix or entity_name(self.meta["env_id"] or "flexsat",
                                                         "flexsat")
        self.policy, self.exaggeration = options.policy, options.exaggeration
        self.spawn = bool(options.spawn)
        self.index = -1
        self.paths: list[Path] = []
        self.rec = None

    def begin(self, model, seed):
        """A new episode starts (ending a running one); its recorder when it is recorded."""
        self.finish(interrupted=True)
        self.index += 1
        if not self.trigger(self.index):
            return None
        path = self.folder / f"{self.prefix}-episode-{self.index}.rrd"
        m = self.meta
        self.rec = RerunRecorder(model, env_id=m["env_id"], task=m["task"], seed=seed,
                                 policy=self.policy, path=path, spawn=self.spawn,
                                 exaggeration=self.exaggeration,
                                 observation_layout=m["observation_layout"],
                                 **recorder_limits(m))
        self.rec.series_names.update(m["series_names"])
        self.rec.start_episode(seed=seed, episode=self.index)
        self.paths.append(path)
        return self.rec

    def finish(self, **summary) -> None:
        if self.rec is not None:
            self.rec.end_episode(**summary)
            self.rec.close()
            self.rec = None


class RecordSubEnv(gym.vector.VectorWrapper):
    """Record chosen episodes of sub-env ``index`` of a FlexSat vector env, one ``.rrd`` each.

    Works with the native ``FlexSatVectorEnv`` (both autoreset modes) and with gymnasium's
    ``SyncVectorEnv`` of FlexSat envs (batched infos with ``state``, ``time``, ...). The other
    arguments are those of :class:`RecordEpisodes` (``options``, or its fields as keywords);
    the recorded episode's seed is the sub-env's reset seed (``seed + index`` for an int seed)
    for the first episode, None after autoresets.
    Files: ``<folder>/<prefix>-episode-<i>.rrd``, the prefix defaulting to ``<env id>-env<index>``.
    """

    def __init__(self, env: gym.vector.VectorEnv, folder: str | Path = "recordings",
                 options: EpisodeRecordingOptions | None = None, *, index: int = 0,
                 **keywords: Any) -> None:
        super().__init__(env)
        opts = _options("RecordSubEnv", options, keywords)
        n = env.num_envs
        if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or \
                not 0 <= index < n:
            raise ValueError(f"RecordSubEnv.index: expected 0 <= index < {n}, found {index!r}")
        self.index = int(index)
        if opts.name_prefix is None:
            spec = getattr(env, "spec", None) or getattr(env.unwrapped, "spec", None)
            base = entity_name(getattr(spec, "id", None) or "flexsat", "flexsat")
            opts = dataclasses.replace(opts, name_prefix=f"{base}-env{self.index}")
        self._episodes = _EpisodeFiles(env, folder, opts, "RecordSubEnv")
        mode = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        self._same_step = mode == gym.vector.AutoresetMode.SAME_STEP
        self._pending_reset = False

    episode_index = property(lambda self: self._episodes.index)
    recorded_paths = property(lambda self: self._episodes.paths)

    def _model(self):
        u = self.env.unwrapped
        if hasattr(u, "core") and hasattr(u.core, "model_of"):
            return u.core.model_of(self.index)
        if hasattr(u, "envs"):
            return u.envs[self.index].unwrapped.model
        return u.model

    def _begin(self, obs, info, seed) -> None:
        rec = self._episodes.begin(self._model(), seed)
        if rec is not None:
            rec.log_step(**sample_from_info(obs, info, t=None if has_time(info) else 0.0))

    def reset(self, *, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        i = self.index
        s = seed + i if isinstance(seed, (int, np.integer)) else (
            None if seed is None else list(seed)[i])
        self._pending_reset = False
        self._begin(obs[i], _unbatch(infos, i), None if s is None else int(s))
        return obs, infos

    def step(self, actions):
        obs, rewards, terminated, truncated, infos = self.env.step(actions)
        i = self.index
        done = bool(terminated[i] or truncated[i])
        if self._pending_reset:                       # next-step autoreset: this is a reset
            self._pending_reset = False
            self._begin(obs[i], _unbatch(infos, i), None)
            return obs, rewards, terminated, truncated, infos
        rec = self._episodes.rec
        if self._same_step and done:
            final_obs = infos["final_obs"][i]
            fi = infos["final_info"]
            final = fi[i] if isinstance(fi, np.ndarray) else _unbatch(fi, i)
            if rec is not None:
                rec.log_step(**sample_from_info(final_obs, final, np.asarray(actions)[i]))
            self._episodes.finish(terminated=bool(terminated[i]))
            self._begin(obs[i], _unbatch(infos, i), None)
        else:
            if rec is not None:
                rec.log_step(**sample_from_info(obs[i], _unbatch(infos, i),
                                                np.asarray(actions)[i]))
            if done:
                self._episodes.finish(terminated=bool(terminated[i]))
                self._pending_reset = True
        return obs, rewards, terminated, truncated, infos

    def close(self, **kwargs) -> None:
        self._episodes.finish(interrupted=True)
        super().close(**kwargs)


def _unbatch(info: dict, i: int) -> dict:
    """Member ``i`` of a batched vector-env info dict (``_key`` masks dropped)."""
    out = {}
    for k, v in info.items():
        if not isinstance(k, str) or k.startswith("_") or k in ("final_obs", "final_info"):
            continue
        if isinstance(v, dict):
            out[k] = (_unbatch(v, i) if all(isinstance(n, str) for n in v) else v.get(i))
        elif isinstance(v, (np.ndarray, list, tuple)) and len(v) > i:
            mask = info.get(f"_{k}")
            if mask is not None and not bool(np.asarray(mask)[i]):
                continue
            out[k] = v[i]
        else:
            out[k] = v
    return out


def record_sub_env(env_fns: Sequence[Callable[[], gym.Env]], folder: str | Path = "recordings",
                   index: int = 0, **kwargs) -> list[Callable[[], gym.Env]]:
    """Env factories for a vector env in which sub-env ``index`` is wrapped in
    :class:`RecordEpisodes` (``kwargs`` go to it); the others are left alone."""
    fns = list(env_fns)
    if not 0 <= index < len(fns):
        raise ValueError(f"record_sub_env index: expected 0 <= index < {len(fns)}, found {index}")
    inner = fns[index]

    def make() -> gym.Env:
        return RecordEpisodes(inner(), folder, **kwargs)

    fns[index] = make
    return fns
