"""Run a policy on a FlexSat env and record it: what ``flexsat viz`` (and ``evaluate --rerun``)
use.

The policy is an object with the Stable-Baselines3 interface
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)``; turning a
name (``zero``, ``pd``, ...) or a saved model's path into one is the caller's business
(``flexsat_gym.agents.policies.resolve_policy``, what ``flexsat viz --policy`` uses).
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym

from flexsat_gym.envs.episodes import policy_name, run_episode
from flexsat_gym.util.progress import Meter

from .recorder import DEFAULT_EXAGGERATION, RerunRecorder
from .samples import env_meta, env_sample, has_time, recorder_limits

__all__ = ["RolloutOptions", "record_rollouts", "make_env"]


@dataclass(frozen=True)
class RolloutOptions:
    """How :func:`record_rollouts` runs and records.

    Attributes:
        episodes: episodes to run (>= 1), laid end to end in one recording.
        seed: reset seed of the first episode (episode i uses ``seed + i``); None: unseeded.
        max_steps: end an episode after this many steps (None: the env's own limit).
        deterministic: passed to the policy's ``predict``.
        out: the ``.rrd`` file; spawn: stream to a new viewer (both allowed).
        exaggeration: ``"auto"`` (per episode, see :mod:`flexsat_gym.envs.scene`) or a number.
        progress: show the steps recorded on stderr (for recordings longer than two seconds).
    """

    episodes: int = 1
    seed: int | None = 0
    max_steps: int | None = None
    deterministic: bool = True
    out: str | Path | None = None
    spawn: bool = False
    exaggeration: float | str = DEFAULT_EXAGGERATION
    progress: bool = False

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"record_rollouts episodes: expected >= 1, found {self.episodes}")


def make_env(env_id: str, **kwargs):
    """``gymnasium.make(env_id, **kwargs)`` after importing flexsat_gym (and its envs), so that
    a bare ``FlexSat-...`` id is registered."""
    if ":" not in env_id:
        importlib.import_module("flexsat_gym")
        try:
            importlib.import_module("flexsat_gym.envs")
        except ModuleNotFoundError as exc:
            if exc.name not in ("flexsat_gym.envs",):
                raise
    return gym.make(env_id, **kwargs)


def record_rollouts(env, policy, options: RolloutOptions | None = None, *,
                    name: str | None = None, recorder: RerunRecorder | None = None,
                    env_kwargs: dict | None = None, **option_values: Any) -> dict:
    """Run ``policy`` for ``options.episodes`` episodes and record them in one recording.

    Args:
        env: an env id (made with ``gymnasium.make(env, **env_kwargs)``, closed at the end) or
            an env.
        policy: an object with SB3's ``predict``; named ``name`` in the recording (default:
            :func:`~flexsat_gym.envs.episodes.policy_name`).
        options: a :class:`RolloutOptions`; or its fields as keywords (``option_values``).
        recorder: an existing :class:`RerunRecorder` to log into (then out/spawn are ignored).

    Returns:
        ``{"path", "returns", "lengths", "policy", "exaggerations", "peak_times", "dt"}``:
        ``peak_times`` [s] of the largest tip deflection, from each episode's start.
    """
    if options is not None and option_values:
        raise TypeError("record_rollouts: give options or their keywords, not both")
    opts = options if options is not None else RolloutOptions(**option_values)
    if not callable(getattr(policy, "predict", None)):
        raise TypeError(f"record_rollouts policy: expected an object with predict(obs, state, "
                        f"episode_start, deterministic), found {policy!r}")
    own_env = isinstance(env, str)
    if own_env:
        env = make_env(env, **(env_kwargs or {}))
    try:
        pname = policy_name(policy) if name is None else str(name)
        rec = recorder if recorder is not None else _new_recorder(env, pname, opts)
        try:
            returns, lengths, offsets = _record_episodes(env, policy, rec, opts)
        finally:
            if recorder is None:
                rec.close()
        return {"path": rec.path, "returns": returns, "lengths": lengths, "policy": pname,
                "exaggerations": list(rec.exaggerations[-len(lengths):]),
                "peak_times": [t - o for t, o in zip(rec.peak_times[-len(lengths):],
                                                      offsets, strict=True)],
                "dt": float(env.unwrapped.model.dt)}
    finally:
        if own_env:
            env.close()


def _new_recorder(env, policy: str, opts: RolloutOptions) -> RerunRecorder:
    """The recorder of :func:`record_rollouts` when the caller gives none."""
    meta = env_meta(env)
    rec = RerunRecorder(env.unwrapped.model, env_id=meta["env_id"], task=meta["task"],
                        seed=opts.seed, policy=policy, path=opts.out, spawn=opts.spawn,
                        exaggeration=opts.exaggeration,
                        observation_layout=meta["observation_layout"], **recorder_limits(meta))
    rec.series_names.update(meta["series_names"])
    return rec


def _record_episodes(env, policy, rec: RerunRecorder, opts: RolloutOptions):
    """Play and log the episodes: ``(returns, lengths, episode offsets on sim_time)``."""
    returns, lengths, offsets = [], [], []
    limit = opts.max_steps or (env.spec.max_episode_steps if env.spec is not None else None) or 1
    meter = Meter(f"recording {env_meta(env)['env_id']} ({opts.episodes} episode(s))",
                  opts.episodes * limit, quiet_s=2.0 if opts.progress else float("inf"))

    def on_reset(obs, info, seed):
        rec.start_episode(seed=seed)
        offsets.append(rec.episode_offset)
        rec.log_step(**env_sample(env, obs, info, t=None if has_time(info) else 0.0))

    def on_step(n, obs, action, reward, info):
        t = None if has_time(info) else n * float(env.unwrapped.model.dt)
        rec.log_step(**env_sample(env, obs, info, action, t=t))
        meter.update()

    try:
        for ep in range(opts.episodes):
            s = None if opts.seed is None else int(opts.seed) + ep
            res = run_episode(env, policy, seed=s, deterministic=opts.deterministic,
                              max_steps=opts.max_steps,
                              on_reset=lambda obs, info, s=s: on_reset(obs, info, s),
                              on_step=on_step)
            rec.end_episode(reward=f"{res.total_reward:.4g}", terminated=res.terminated)
            returns.append(res.total_reward)
            lengths.append(res.length)
    finally:
        meter.close()
    return returns, lengths, offsets
