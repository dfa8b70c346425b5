"""Record chosen episodes of a FlexSat env to ``.rrd`` files: :class:`RecordEpisodes`.

Recordings of many episodes grow large, so the wrapper records selectively (every k-th episode,
a given list, or a trigger function) and writes one file per recorded episode, closed (flushed,
with its footer) when the episode ends::

    env = RecordEpisodes(gym.make("flexsat_gym:FlexSat-Slew-v0"), "recordings", every=10)

For a vector env, wrap one sub-env inside its factory (:func:`record_sub_env`)::

    fns = record_sub_env([lambda: gym.make(ENV_ID)] * 8, "recordings", index=0, every=5)
    venv = gym.vector.SyncVectorEnv(fns)        # or AsyncVectorEnv
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

from .recorder import DEFAULT_EXAGGERATION, entity_name
from .rollout import _env_meta, env_sample

__all__ = ["RecordEpisodes", "record_sub_env", "capped_cubic_schedule"]


def capped_cubic_schedule(episode: int) -> bool:
    """Episodes 0, 1, 8, 27, ..., 729, then every 1000th (gymnasium's ``RecordVideo`` default)."""
    if episode < 1000:
        return int(round(episode ** (1.0 / 3))) ** 3 == episode
    return episode % 1000 == 0


class RecordEpisodes(gym.Wrapper):
    """Record chosen episodes of a FlexSat env with rerun, one ``.rrd`` file per episode.

    Args:
        env: a FlexSat env (``env.unwrapped.model`` is its HybridModel; ``info["state"]`` the
            true state).
        folder: where the files go (created): ``<folder>/<prefix>-episode-<i>.rrd``.
        every: record every k-th episode (0, k, 2k, ...).
        episodes: record exactly these episode indices (0-based, counted from the first reset).
        episode_trigger: ``f(episode_index) -> bool``. At most one of every / episodes /
            episode_trigger; none: :func:`capped_cubic_schedule`.
        name_prefix: file-name prefix (default: the env id).
        policy: a label stored in the recordings.
        exaggeration: deflection factor in the 3-D view.
        spawn: also stream each recorded episode to a (spawned) viewer.

    Attributes:
        episode_index: index of the current episode (-1 before the first reset).
        recorded_paths: the files written so far (complete once the episode ended).
    """

    def __init__(self, env: gym.Env, folder: str | Path = "recordings", *,
                 every: int | None = None, episodes: Iterable[int] | None = None,
                 episode_trigger: Callable[[int], bool] | None = None,
                 name_prefix: str | None = None, policy: str | None = None,
                 exaggeration: float = DEFAULT_EXAGGERATION, spawn: bool = False) -> None:
        super().__init__(env)
        from ._rerun import require_rerun

        require_rerun()   # fail now, not at the first recorded episode
        if sum(v is not None for v in (every, episodes, episode_trigger)) > 1:
            raise ValueError("RecordEpisodes: give at most one of every, episodes, "
                             "episode_trigger")
        if every is not None:
            if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
                raise ValueError(f"RecordEpisodes.every: expected an integer >= 1, "
                                 f"found {every!r}")
            k = int(every)
            trigger = lambda i: i % k == 0  # noqa: E731
        elif episodes is not None:
            chosen = frozenset(int(i) for i in episodes)
            trigger = chosen.__contains__
        elif episode_trigger is not None:
            trigger = episode_trigger
        else:
            trigger = capped_cubic_schedule
        if not hasattr(env.unwrapped, "model"):
            raise ValueError("RecordEpisodes: expected a FlexSat env (env.unwrapped.model), "
                             f"found {type(env.unwrapped).__name__}")
        self.episode_trigger = trigger
        self.folder = Path(folder)
        meta = _env_meta(env)
        self._meta = meta
        self.name_prefix = name_prefix or entity_name(meta["env_id"] or "flexsat", "flexsat")
        self.policy = policy
        self.exaggeration = float(exaggeration)
        self.spawn = bool(spawn)
        self.episode_index = -1
        self.recorded_paths: list[Path] = []
        self._rec = None
        self._n = 0

    @property
    def recording(self) -> bool:
        """Whether the current episode is being recorded."""
        return self._rec is not None

    def _finish(self, **summary) -> None:
        if self._rec is not None:
            self._rec.end_episode(**summary)
            self._rec.close()
            self._rec = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._finish(interrupted=True)
        self.episode_index += 1
        self._n = 0
        if self.episode_trigger(self.episode_index):
            from .recorder import RerunRecorder

            path = self.folder / f"{self.name_prefix}-episode-{self.episode_index}.rrd"
            kw = {} if self._meta["boresight"] is None else {"boresight": self._meta["boresight"]}
            self._rec = RerunRecorder(
                self.env.unwrapped.model, env_id=self._meta["env_id"], task=self._meta["task"],
                seed=seed, policy=self.policy, path=path, spawn=self.spawn,
                exaggeration=self.exaggeration, **kw)
            self._rec.start_episode(seed=seed, episode=self.episode_index)
            self._rec.log_step(**env_sample(self, obs, info, t=None if _has_t(info) else 0.0))
            self.recorded_paths.append(path)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._n += 1
        if self._rec is not None:
            t = None if _has_t(info) else self._n * float(self.env.unwrapped.model.dt)
            self._rec.log_step(**env_sample(self, obs, info, action, t=t))
            if terminated or truncated:
                self._finish(terminated=bool(terminated))
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        self._finish(interrupted=True)
        super().close()


def _has_t(info: dict) -> bool:
    return any(info.get(k) is not None for k in ("t", "time", "sim_time"))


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
