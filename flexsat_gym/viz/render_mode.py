"""``render_mode="rerun"`` of the FlexSat envs: :class:`RerunRenderMode`, the render-mode plugin
that this package declares (entry point ``rerun`` in the group ``flexsat_gym.render_modes``; see
:mod:`flexsat_gym.envs.render_plugins`).

The env records every episode into one recording: a file (``rerun_path``; by default
``flexsat_<env>_<UTC time>.rrd`` in the current folder, opened at the first reset) or a spawned
viewer (``rerun_spawn=True``). To record chosen episodes, one file each, wrap the env in
:class:`~flexsat_gym.viz.RecordEpisodes` instead (the documented way).
"""

from __future__ import annotations

import importlib.util

from .recorder import RerunRecorder
from .samples import sample_from_info

__all__ = ["RerunRenderMode"]


class RerunRenderMode:
    """Records a FlexSat env's episodes with a :class:`~flexsat_gym.viz.RerunRecorder`, made at
    the first reset (``seed``: that reset's seed).

    Args:
        env: the (unwrapped) FlexSat env.
        path: the ``.rrd`` file (None: the recorder's default file, unless ``spawn``).
        spawn: stream to a new rerun viewer.
    """

    @staticmethod
    def available() -> bool:
        """True where rerun-sdk (the ``viz`` extra) is installed (found, not imported)."""
        return importlib.util.find_spec("rerun") is not None

    def __init__(self, env, path: str | None = None, spawn: bool = False) -> None:
        self.env = env
        self.path, self.spawn = path, spawn
        self.recorder: RerunRecorder | None = None

    def reset(self, obs, info: dict, seed: int | None) -> None:
        """A new episode: make the recorder (first reset) or end the previous episode, then log
        the reset sample."""
        env = self.env
        if self.recorder is None:
            self.recorder = RerunRecorder(
                env.model, env_id=env.spec.id if env.spec else "FlexSat",
                task=env.config.task.kind, seed=seed, policy=None, path=self.path,
                spawn=self.spawn, observation_layout=env.observation_layout(),
                strain_limit=env.config.reward.max_strain)
            self.recorder.log_static()
        else:
            self.recorder.end_episode()
        self.recorder.log_step(**sample_from_info(obs, info, None, unwrapped=env))

    def step(self, obs, info: dict, action) -> None:
        """Log one step (after a reset: there is a recorder)."""
        if self.recorder is not None:
            self.recorder.log_step(**sample_from_info(obs, info, action, unwrapped=self.env))

    def close(self) -> None:
        """Finish the recording (idempotent)."""
        if self.recorder is not None:
            self.recorder.close()
            self.recorder = None
