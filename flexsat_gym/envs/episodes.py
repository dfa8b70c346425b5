"""One episode of a policy on a single env: the generic episode loop.

A *policy* is anything with Stable-Baselines3's interface
``predict(obs, state=None, episode_start=None, deterministic=True) -> (action, state)`` (the
baselines of :mod:`flexsat_gym.control`, a trained model, a wrapper of either); its display name
is :func:`policy_name`. :func:`run_episode` resets the env, then asks the policy for an action and
steps the env until the episode ends (terminated, truncated, or ``max_steps`` steps), calling the
caller's ``on_reset`` and ``on_step`` hooks on the way (a recorder logs there).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["EpisodeResult", "policy_name", "run_episode"]


@dataclass(frozen=True)
class EpisodeResult:
    """What one episode of :func:`run_episode` gave: the sum of its rewards (``total_reward``),
    its number of steps (``length``), and whether it ended by termination or truncation."""

    total_reward: float
    length: int
    terminated: bool
    truncated: bool


def policy_name(policy: Any) -> str:
    """The display name of a policy object: its ``label`` attribute, else its ``name`` (when a
    non-empty string), else its type's name."""
    label = getattr(policy, "label", None) or getattr(policy, "name", None)
    return str(label) if isinstance(label, str) and label else type(policy).__name__


def run_episode(env, policy, *, seed: int | None = None, options: dict | None = None,
                deterministic: bool = True, max_steps: int | None = None,
                on_reset: Callable[[Any, dict], None] | None = None,
                on_step: Callable[[int, Any, Any, float, dict], None] | None = None
                ) -> EpisodeResult:
    """Play one episode of ``policy`` on the single env ``env``.

    Args:
        seed, options: passed to ``env.reset``.
        deterministic: passed to ``policy.predict``.
        max_steps: end the episode after this many steps (None: when the env ends it).
        on_reset: ``f(obs, info)`` after the reset.
        on_step: ``f(n, obs, action, reward, info)`` after step ``n`` (1, 2, ...).
    """
    obs, info = env.reset(seed=seed, options=options)
    if on_reset is not None:
        on_reset(obs, info)
    state, start, total, n = None, True, 0.0, 0
    while True:
        action, state = policy.predict(obs, state=state, episode_start=start,
                                       deterministic=deterministic)
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        total += float(reward)
        n += 1
        if on_step is not None:
            on_step(n, obs, action, reward, info)
        if terminated or truncated or (max_steps is not None and n >= max_steps):
            return EpisodeResult(total, n, bool(terminated), bool(truncated))
