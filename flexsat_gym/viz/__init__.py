"""Visualising flexible-spacecraft episodes with rerun (optional ``viz`` extra).

Importing this package needs no rerun; creating a recorder without rerun-sdk raises
:class:`RerunNotInstalledError` ("install flexsat-gym[viz]").

* :class:`RerunRecorder` — log a spacecraft's episodes (3-D view + time series on ``sim_time``)
  to an ``.rrd`` file or a live viewer (:class:`RecorderOptions`); what ``render_mode="rerun"``
  uses (:class:`~flexsat_gym.viz.render_mode.RerunRenderMode`).
* :class:`RecordEpisodes` — a gymnasium wrapper recording chosen episodes of a FlexSat env
  (every k-th, or a list) to one ``.rrd`` file each; :class:`RecordSubEnv` /
  :func:`record_sub_env` for one sub-env of a vector env.
* :func:`record_rollouts` — run a policy object and record it (``flexsat viz``), with
  :class:`RolloutOptions`.
* :func:`read_rrd` — read a recording back with rerun's reader (tests, scripts).
"""

from .readback import read_rrd
from .recorder import (
    DEFAULT_EXAGGERATION,
    RecorderOptions,
    RerunRecorder,
    appendage_centerline,
    parse_exaggeration,
    strain_colors,
)
from .rerun_sdk import (
    INSTALL_HINT,
    NoDisplayError,
    RerunNotInstalledError,
    display_problem,
    require_rerun,
    rerun_available,
)
from .rollout import RolloutOptions, record_rollouts
from .wrapper import EpisodeRecordingOptions, RecordEpisodes, RecordSubEnv, record_sub_env

__all__ = [
    "RerunRecorder", "RecorderOptions", "DEFAULT_EXAGGERATION", "parse_exaggeration",
    "RerunNotInstalledError", "INSTALL_HINT", "require_rerun", "rerun_available", "NoDisplayError",
    "display_problem", "appendage_centerline", "strain_colors",
    "RecordEpisodes", "RecordSubEnv", "EpisodeRecordingOptions", "record_sub_env",
    "record_rollouts", "RolloutOptions", "read_rrd",
]
