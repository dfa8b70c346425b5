"""The generic episode loop (flexsat_gym.envs.episodes) and the render-mode plugins
(flexsat_gym.envs.render_plugins)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401  (registers the ids)
from flexsat_gym.envs.episodes import EpisodeResult, run_episode
from flexsat_gym.envs.render_plugins import GROUP, load_plugin, plugin_modes


class _Const:
    def __init__(self):
        self.starts = []

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.starts.append((episode_start, deterministic))
        return np.array([0.1, -0.2, 0.3], np.float32), state


def test_run_episode_matches_a_hand_written_loop():
    env = gym.make("FlexSat-Vibration-v0", max_episode_steps=7)
    pol = _Const()
    seen = []
    res = run_episode(env, pol, seed=3, deterministic=False,
                      on_reset=lambda obs, info: seen.append(("reset", info["time"])),
                      on_step=lambda n, obs, a, r, info: seen.append((n, r)))
    assert isinstance(res, EpisodeResult)
    assert (res.length, res.terminated, res.truncated) == (7, False, True)
    assert pol.starts == [(True, False)] + [(False, False)] * 6
    obs, info = env.reset(seed=3)
    rewards = []
    for _ in range(7):
        obs, r, *_ = env.step(np.array([0.1, -0.2, 0.3], np.float32))
        rewards.append(r)
    assert seen[0] == ("reset", 0.0)
    assert [s[1] for s in seen[1:]] == rewards           # bit for bit: the same episode
    assert res.total_reward == pytest.approx(sum(rewards), rel=1e-12, abs=0)


def test_run_episode_max_steps():
    env = gym.make("FlexSat-Vibration-v0")
    res = run_episode(env, _Const(), seed=0, max_steps=4)
    assert (res.length, res.terminated, res.truncated) == (4, False, False)


def test_render_plugins():
    assert "rerun" in [ep.name for ep in __import__("importlib.metadata").metadata.entry_points(
        group=GROUP)]
    with pytest.raises(gym.error.DependencyNotInstalled, match="no entry point 'nosuch'"):
        load_plugin("nosuch")
    rerun = pytest.importorskip("rerun")
    assert rerun is not None and plugin_modes() == ["rerun"]
    cls = load_plugin("rerun")
    assert cls.__module__ == "flexsat_gym.viz.render_mode" and cls.available()
