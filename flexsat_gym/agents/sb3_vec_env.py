"""The agent-side transforms (:class:`~flexsat_gym.agents.wrappers.AgentIO`) as a
stable-baselines3 ``VecEnv`` wrapper, for training (needs the ``train`` extra)."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from .wrappers import AgentIO

__all__ = ["AgentIOVecEnv"]


class AgentIOVecEnv(VecEnvWrapper):
    """Applies :class:`AgentIO` to an SB3 VecEnv of raw (un-normalised) observations."""

    def __init__(self, venv, io: AgentIO) -> None:
        super().__init__(venv, observation_space=io.observation_space(venv.observation_space))
        self.io = io

    def reset(self):
        raw = self.venv.reset()
        return self.io.observe(raw, np.ones(self.num_envs, dtype=bool))

    def step_async(self, actions):
        self.venv.step_async(self.io.act(actions))

    def step_wait(self):
        raw, rew, done, infos = self.venv.step_wait()
        done = np.asarray(done, dtype=bool)
        if self.io.changes_observation and done.any():
            idx = np.flatnonzero(done)
            term = np.array(raw, copy=True)
            for i in idx:
                term[i] = infos[i]["terminal_observation"]
            aug = self.io.peek(term, self.io.steps + 1)
            for i in idx:
                infos[i] = {**infos[i], "terminal_observation": aug[i]}
        return self.io.observe(raw, done), rew, done, infos
