"""Log a flexible spacecraft's episodes to rerun: :class:`RerunRecorder`.

What gets logged (entity paths are fixed; the tests read them back; ``<a>`` is the appendage's
:func:`~flexsat_gym.envs.naming.entity_name`, e.g. ``wing_px`` for ``wing_+x``)::

    world                                   ViewCoordinates (right-handed, z up)      static
    world/inertial_axes                     inertial X, Y, Z arrows (labelled)        static
    world/strain_legend                     colour bar of the strain scale [µε]       static
    world/spacecraft                        hub pose: Transform3D(R, q body->inertial) sim_time
    world/spacecraft/body_axes              body x, y, z arrows                       static
    world/spacecraft/hub                    Cylinders3D of the hub radius             static
    world/spacecraft/appendages/<a>/undeformed   straight centre line                 static
    world/spacecraft/appendages/<a>/panel   Mesh3D: the panel (real width), deformed along
                                            e2 and e3 (exaggerated), coloured by strain sim_time
    world/spacecraft/appendages/<a>/deformed     deformed centre line, per segment     sim_time
    world/spacecraft/appendages/<a>/tip     tip point (labelled once with the name)   sim_time
    world/spacecraft/torque                 commanded torque (body axes)              sim_time
    world/spacecraft/wheels/<w>             reaction wheel <w>: rim and spoke (the spoke
                                            turned by the wheel's angle relative to the hub
                                            slowed 200x), coloured by |Omega| / limit  sim_time
    world/spacecraft/thrusters/<t>          thruster <t>: a marker at its point (on the hub:
                                            static; on a wing: moving with the drawn,
                                            exaggerated deflection)            static / sim_time
    world/spacecraft/thrusters/<t>/plume    its plume (orange cone opposite to the force,
                                            scene.thruster_plume) on each sample whose step
                                            fired it (thruster_on_time > 0), Clear on the
                                            first sample after                        sim_time
    world/target                            target pose: Transform3D(R, q_target)     sim_time
    world/target/ghost                      wireframe hub + panel outlines (labelled) static
    plots/body_rates                        omega x, y, z [deg/s]                     sim_time
    plots/attitude_error                    rotation angle from the target [deg]      sim_time
    plots/pointing_error                    boresight-to-target angle [deg]           sim_time
    plots/strain/<a>                        root surface strain along e2, e3 [µε]     sim_time
    plots/tip_deflection/<a>                tip deflection along e2, e3 [mm]          sim_time
    plots/torque                            torque x, y, z [N m]                      sim_time
    plots/wheel_speed                       reaction-wheel speeds relative to the hub
                                            [rad/s] (a spacecraft with wheels)        sim_time
    plots/propellant                        propellant used since the reset [g]
                                            (a spacecraft with thrusters)             sim_time
    plots/reward/<term>                     each reward term [-]                      sim_time
    plots/strain_gauges                     extras["strain_gauges"] (an env's gauges) [µε]
    plots/extras/<key>                      other caller-supplied numbers             sim_time
    observation                             the observation vector                    sim_time
    observation/<channel>                   ... per channel, with an observation_layout
    events                                  episode start/end markers (TextLog)       sim_time

Timelines: ``sim_time`` (a duration in seconds) and ``step`` (a sequence over the whole
recording). Episodes recorded by one recorder are laid end to end on ``sim_time``: episode
``k + 1`` starts one control step after episode ``k`` ended (so the time series do not overlap),
and each boundary is marked in ``events``. An episode of ``n`` steps has ``n + 1`` samples (the
reset state and one per step). Recording properties (``/__properties/flexsat``) and the recording
name carry the env id, task, seed, policy, the exaggeration of each episode and the strain limit.

The deformed panel of appendage k in body axes is
``r(s, w) = root + s e1 + a (d2(s) e2 + d3(s) e3) + w e2`` with the exaggeration factor ``a``
(:mod:`flexsat_gym.envs.scene`). With ``exaggeration="auto"`` (the default) ``a`` is chosen per
episode, once it has ended, so that the peak tip deflection shows at 10-15 % of the wing length:
the 3-D geometry of an episode is then logged at its end (the plots stream live). ``a`` is stated
in the 3-D view's title and in the properties. Strain colours use a fixed logarithmic scale from
the env's structural limit (:func:`~flexsat_gym.envs.scene.strain_colors`), shown by the legend.

The layout (blueprint): the 3-D view with the episode log beside tabs of at most three plots,
each plot of one unit, legends in the top-right corner (episodes settle towards their end), the
blueprint and selection panels collapsed. It is sent again at the end of an episode when it
changed (new plots, a new exaggeration); the viewer shows the last one.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from flexsat_gym import __version__
from flexsat_gym.dynamics.rotations import quat_to_matrix
from flexsat_gym.envs import scene
from flexsat_gym.envs.naming import BENDING_DIRECTIONS, appendage_names, entity_name, gauge_label

from .rerun_sdk import check_display, require_rerun, spawn_viewer

__all__ = [
    "RerunRecorder", "RecorderOptions", "DEFAULT_EXAGGERATION", "parse_exaggeration",
    "appendage_centerline", "strain_colors",
]

#: Default exaggeration of elastic deflections in the 3-D view: chosen per episode.
DEFAULT_EXAGGERATION = "auto"

_AXIS_COLORS = np.array([[230, 60, 60], [60, 200, 60], [60, 110, 240]], dtype=np.uint8)
_GREY = [150, 150, 150]
_GHOST = [255, 150, 40]
_THRUSTER = [90, 90, 105]     # a thruster's marker
_PLUME = [255, 110, 10]       # a firing thruster's plume
_FLUSH_TIMEOUT_S = 10.0     # a viewer that died must not hang the program


def appendage_centerline(model, x, k: int, stations, exaggeration: float = 1.0):
    """Deformed centre line and surface strain of appendage ``k`` (see
    :func:`flexsat_gym.envs.scene.centerline`): ``(points (n, 3) [m], strain (n, 2) [m/m])``."""
    return scene.centerline(model, x, k, stations, exaggeration)


def strain_colors(magnitude, limit: float = scene.DEFAULT_STRAIN_LIMIT) -> np.ndarray:
    """RGB ``uint8`` colours of strain magnitudes [m/m] on the fixed log scale of an env whose
    structural limit is ``limit`` [m/m] (:func:`flexsat_gym.envs.scene.strain_colors`)."""
    return scene.strain_colors(magnitude, limit)


def _quat_angle_deg(q, qt) -> float:
    """Rotation angle [deg] between two unit quaternions (sign-insensitive)."""
    c = min(1.0, abs(float(np.dot(q, qt))) / (np.linalg.norm(q) * np.linalg.norm(qt)))
    return float(np.degrees(2.0 * np.arccos(c)))


def _quat_to_matrix(q) -> np.ndarray:
    """Body-to-inertial matrix of a (normalised here) scalar-first quaternion."""
    q = np.asarray(q, dtype=float)
    return quat_to_matrix(q / np.linalg.norm(q))


#: Height of one plot [px] in the default layout (three to a tab, a 900 px page), for the room
#: its legend needs.
_PLOT_HEIGHT_PX = 230.0


def _plot_range(lo: float, hi: float, n_series: int) -> tuple[float, float]:
    """y range of a plot holding data in [lo, hi]: a little room below, and room on top for the
    legend of ``n_series`` lines (top-right corner, about 22 px a line), so that it covers no
    data."""
    d = hi - lo
    if not d > 0:
        pad = max(abs(hi), 1.0) * 0.5
        lo, hi, d = lo - pad, hi + pad, 2.0 * pad
    frac = min(0.6, (22.0 * max(n_series, 1) + 14.0) / _PLOT_HEIGHT_PX)
    return lo - 0.04 * d, hi + d * frac / (1.0 - frac)


def parse_exaggeration(value) -> float | None:
    """An exaggeration setting checked: None for ``"auto"``/None (chosen per episode), else the
    number (finite, >= 0); anything else raises ``ValueError``."""
    if value is None or (isinstance(value, str) and value.strip().lower() == "auto"):
        return None
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if not (ok and np.isfinite(value) and value >= 0):
        raise ValueError(f"RerunRecorder.exaggeration: expected 'auto' or a number >= 0, "
                         f"found {value!r}")
    return float(value)


@dataclass(frozen=True)
class RecorderOptions:
    """What a :class:`RerunRecorder` records and where (checked at construction).

    Attributes:
        env_id, task, seed, policy: what is recorded; they name the recording and are stored as
            recording properties (``/__properties/flexsat``).
        path: write an ``.rrd`` file there (parent folders are created). Flushed at the end of
            every episode, finalised by :meth:`RerunRecorder.close`.
        spawn: start a rerun viewer and stream to it live (needs a display: without one,
            :class:`~flexsat_gym.viz.NoDisplayError` is raised at once).
            With neither ``path`` nor ``spawn``, a file ``flexsat_<env>_<UTC time>.rrd`` is written
            in the current folder (headless default), opened at the first
            :meth:`~RerunRecorder.log_step` (no step, no file); :attr:`RerunRecorder.path` says
            where.
        exaggeration: factor on elastic deflections in the 3-D view, or ``"auto"`` (default):
            chosen per episode so that its peak tip deflection shows at 10-15 % of the wing
            length (the 3-D geometry is then logged when the episode ends).
        application_id: rerun application id (recordings with the same id share a blueprint).
        n_stations: points sampled along each appendage.
        boresight: the body-axis boresight direction of the pointing-error plot.
        strain_limit: the env's structural limit [m/m] (``reward.max_strain``): the top (red) of
            the fixed logarithmic strain colour scale, which spans three decades below it.
        recording_id: rerun recording id (a fresh UUID by default).
        observation_layout: ``{name: channel}`` with ``.slice``, ``.scale``, ``.unit``,
            ``.labels`` (a FlexSat env's ``observation_layout()``): the observation is then
            logged per channel in physical units (``observation/<name>``; m/m as µε) instead
            of as one raw vector (``observation``).
    """

    env_id: str | None = None
    task: str | None = None
    seed: int | None = None
    policy: str | None = None
    path: str | Path | None = None
    spawn: bool = False
    exaggeration: float | str | None = DEFAULT_EXAGGERATION
    application_id: str = "flexsat_gym"
    n_stations: int = 21
    boresight: Any = (0.0, 0.0, 1.0)
    strain_limit: float = scene.DEFAULT_STRAIN_LIMIT
    recording_id: str | None = None
    observation_layout: Mapping | None = None

    def __post_init__(self) -> None:
        parse_exaggeration(self.exaggeration)
        n = self.n_stations
        if not (isinstance(n, (int, np.integer)) and n >= 2):
            raise ValueError(f"RerunRecorder.n_stations: expected an integer >= 2, found {n!r}")
        b = np.asarray(self.boresight, dtype=float).reshape(-1)
        if b.shape != (3,) or not np.all(np.isfinite(b)) or np.linalg.norm(b) == 0:
            raise ValueError(f"RerunRecorder.boresight: expected a non-zero 3-vector, "
                             f"found {self.boresight!r}")
        lim = self.strain_limit
        if not (isinstance(lim, (int, float, np.floating)) and np.isfinite(lim) and lim > 0):
            raise ValueError(f"RerunRecorder.strain_limit: expected a positive number [m/m], "
                             f"found {lim!r}")


class RerunRecorder(contextlib.AbstractContextManager):
    """Record episodes of a flexible spacecraft to rerun (a file, a spawned viewer, or both).

    Args:
        model: the :class:`~flexsat_gym.dynamics.HybridModel` being simulated.
        options: a :class:`RecorderOptions` (what is recorded, where, how it is drawn); or its
            fields as keywords (``env_id=..., path=...``).

    Use::

        rec = RerunRecorder(model, env_id="FlexSat-Vibration-v0", seed=0, policy="zero",
                            path="out.rrd")
        for t, x in zip(ts, xs):
            rec.log_step(t, x, torque)
        rec.end_episode()
        rec.close()

    :meth:`log_static` (geometry, blueprint, properties) runs on the first :meth:`log_step` when
    it was not called; :meth:`start_episode` likewise. The recorder is a context manager.

    Attributes:
        appendage_names: display names of the appendages (``wing_+x``; see
            :mod:`flexsat_gym.envs.naming`).
        appendage_paths: their entity-path parts (``wing_px``).
        exaggerations: the factor used in each episode so far.
    """

    def __init__(self, model, options: RecorderOptions | None = None, **keywords: Any) -> None:
        rr, rrb = require_rerun()
        self._rr, self._rrb = rr, rrb
        if options is not None and keywords:
            raise TypeError("RerunRecorder: give options or their keywords, not both")
        opts = options if options is not None else RecorderOptions(**keywords)
        if opts.spawn:
            check_display()             # fail now, with what to do instead
        self.options = opts
        self.model = model
        self.env_id, self.task, self.seed, self.policy = opts.env_id, opts.task, opts.seed, \
            opts.policy
        #: the fixed factor, or None for "auto" (per episode)
        self.fixed_exaggeration = parse_exaggeration(opts.exaggeration)
        self.exaggerations: list[float] = []
        self.application_id = opts.application_id
        b = np.asarray(opts.boresight, dtype=float).reshape(-1)
        self.boresight = b / np.linalg.norm(b)
        self.strain_limit = float(opts.strain_limit)
        self.observation_layout = None if opts.observation_layout is None else dict(
            opts.observation_layout)
        self._init_geometry(model.spacecraft, int(opts.n_stations))
        self._init_state(bool(opts.spawn))
        self.recording = rr.RecordingStream(
            opts.application_id, recording_id=opts.recording_id or uuid.uuid4().hex)
        self.recording.set_log_time_enabled(False)   # deterministic files: sim_time, step
        self.blueprint = self._blueprint()
        # a viewer gets the layout at once (and again when it changes); a file gets it when the
        # first episode ends (or at close), so that it usually holds a single, final layout
        self._blueprint_key = self._layout_key() if opts.spawn else None
        # the default file is opened at the first step only (a recorder that never logs a step,
        # e.g. gymnasium's render-mode check, leaves no file behind)
        path = opts.path
        self._deferred_file = path is None and not opts.spawn
        if self._deferred_file:
            stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
            name = entity_name(opts.env_id or model.spacecraft.name or "model", "model")
            path = f"flexsat_{name}_{stamp}.rrd"
        #: the ``.rrd`` file written (None when only streaming to a viewer)
        self.path = None if path is None else Path(path)
        if not self._deferred_file:
            self._open_sinks(opts.spawn)

    def _init_geometry(self, sc, n_stations: int) -> None:
        """The appendages' names, entity paths and stations, and the drawing's sizes."""
        self._apps = list(sc.appendages)
        self.appendage_names = appendage_names(sc)
        paths: list[str] = []
        for k, n in enumerate(self.appendage_names):
            e = entity_name(n, f"appendage_{k}")
            paths.append(e if e not in paths else f"{e}_{k}")
        self.appendage_paths = paths
        self._stations = [np.linspace(0.0, a.length, n_stations) for a in self._apps]
        self._L = max([a.length for a in self._apps], default=1.0)
        self._span = scene.span(sc)
        self._r_hub = float(sc.hub.radius)
        self._arrow_len = max(3.0 * self._r_hub, 0.6 * self._L, 1.0)
        #: the reaction wheels' entity names (``world/spacecraft/wheels/<w>``)
        self.wheel_paths = [entity_name(w.name, f"wheel_{i}") for i, w in enumerate(sc.wheels)]
        self._wheel_centres, self._wheel_radius = scene.wheel_layout(sc)
        #: the thrusters' entity names (``world/spacecraft/thrusters/<t>``)
        self.thruster_paths = []
        for j, th in enumerate(sc.thrusters):
            e = entity_name(th.name, f"thruster_{j}")
            self.thruster_paths.append(e if e not in self.thruster_paths else f"{e}_{j}")

    def _init_state(self, spawn: bool) -> None:
        """What the recorder keeps track of while it records (none of it logged yet)."""
        self._peak_torque = 0.0
        self._static_done = False
        self._closed = False
        self._spawned = spawn
        self._reward_names: set[str] = set()
        self._extra_names: dict[str, str] = {}        # entity -> caller's key
        self._obs_channels: list[tuple[str, str]] = []  # (entity, unit)
        self._obs_n: int | None = None
        self._has_target = False
        #: series names for array-valued extras, by key (default ``key[i]``)
        self.series_names: dict[str, list[str]] = {}
        self.episode = -1              # index of the current (or last) episode
        self._in_episode = False
        self._offset = 0.0             # sim_time of the current episode's t = 0
        self._last_time = None         # last sim_time logged
        self._step = 0                 # global sample counter (the ``step`` timeline)
        self._episode_samples = 0
        # auto: (sim_time, step, x, thruster on-times or None)
        self._buffer: list[tuple[float, int, np.ndarray, np.ndarray | None]] = []
        self._blueprint_key = None
        self._ranges: dict[str, list] = {}     # plot -> [min, max, number of series]
        #: sim_time [s] of the largest tip deflection of each episode ended so far
        self.peak_times: list[float] = []
        self._peak = (-1.0, 0.0)       # (tip deflection [m], sim_time) of the current episode
        n_w = len(self.wheel_paths)
        #: each wheel's angle relative to the hub [rad], its speed and the episode time at the
        #: last sample (the angle integrates the speed by the trapezoidal rule)
        self.wheel_angle = np.zeros(n_w)
        self._wheel_last = (np.zeros(n_w), 0.0)
        #: whether each thruster's plume is drawn at the last sample logged (cleared at the next
        #: sample that does not fire it)
        self._plume_drawn = np.zeros(len(self.thruster_paths), dtype=bool)

    def _open_sinks(self, spawn: bool = False) -> None:
        rr = self._rr
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        if spawn and self.path is not None:
            url = spawn_viewer()
            self.recording.set_sinks(rr.GrpcSink(url), rr.FileSink(str(self.path)),
                                     default_blueprint=self.blueprint)
        elif spawn:
            self.recording.connect_grpc(spawn_viewer(), default_blueprint=self.blueprint)
        else:
            self.recording.save(str(self.path))

    # ------------------------------------------------------------------ layout
    @property
    def episode_offset(self) -> float:
        """sim_time [s] at which the current (or next) episode's t = 0 lies."""
        return self._offset

    @property
    def exaggeration(self) -> float | None:
        """The factor of the current (or last) episode; None before an auto episode ended."""
        if self.fixed_exaggeration is not None:
            return self.fixed_exaggeration
        return self.exaggerations[-1] if self.exaggerations else None

    def _title(self) -> str:
        if self.fixed_exaggeration is not None:
            a = f"×{self.fixed_exaggeration:g}"
        elif not self.exaggerations:
            a = "×auto (set when the episode ends)"
        elif len(set(self.exaggerations)) == 1:
            a = f"×{self.exaggerations[0]:g}"
        else:
            a = ", ".join(f"×{v:g}" for v in self.exaggerations) + " (per episode)"
        return f"spacecraft · deflection {a} · target: orange ghost"

    def _layout_key(self):
        return (self._title(), tuple(sorted(self._reward_names)), tuple(self._extra_names),
                tuple(self._obs_channels), self._obs_n, self._has_target,
                tuple((k, *(float(f"{v:.3g}") for v in r[:2])) for k, r in self._ranges.items()))

    def _plot_views(self) -> list[tuple[str, list]]:
        """``[(tab name, [TimeSeriesView, ...]), ...]``: every plot of one unit, <= 3 per tab."""
        rrb = self._rrb
        legend = rrb.PlotLegend(corner="RightTop")

        def ts(origin, name, contents=None):
            kw = {} if contents is None else {"contents": contents}
            r = self._ranges.get(origin)
            if r is not None:
                kw["axis_y"] = rrb.ScalarAxis(range=_plot_range(*r))
            return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend, **kw)

        tabs: list[tuple[str, list]] = [
            ("motion", [ts("plots/body_rates", "body rates [deg/s]"),
                        ts("plots", "attitude / pointing error [deg]",
                           ["plots/attitude_error", "plots/pointing_error"]),
                        ts("plots/torque", "commanded torque [N m]")]),
            ("flex", [ts("plots/strain", "root strain [µε]"),
                      ts("plots/tip_deflection", "tip deflection [mm]"),
                      ts("plots/strain_gauges", "strain gauges (true) [µε]")]),
        ]
        if self.wheel_paths:
            tabs.append(("wheels", [ts("plots/wheel_speed", "wheel speeds relative to the hub [rad/s]")]))
        if self.thruster_paths:
            tabs.append(("thrusters", [ts("plots/propellant", "propellant used [g]")]))
        known = {"action": "action [-]", "disturbance_torque": "disturbance torque [N m]",
                 "elastic_energy": "elastic energy [J]"}
        more = [ts("plots/reward", "reward terms [-]")] if self._reward_names else []
        others = []
        for ent, key in self._extra_names.items():
            if ent == "plots/strain_gauges":
                continue
            (more if key in known else others).append(ts(ent, known.get(key, key)))
        for i in range(0, len(more), 3):
            tabs.append(("reward & inputs" if i == 0 else f"reward & inputs {i // 3 + 1}",
                         more[i:i + 3]))
        obs = []
        if self._obs_channels:
            obs = [ts(ent, f"{ent.split('/')[-1]} [{unit}]") for ent, unit in self._obs_channels]
        elif self._obs_n:
            obs = [ts("observation", "observation (raw vector)")]
        for i in range(0, len(obs), 3):
            tabs.append(("observation" if i == 0 else f"observation {i // 3 + 1}", obs[i:i + 3]))
        for i in range(0, len(others), 3):
            tabs.append(("extras" if i == 0 else f"extras {i // 3 + 1}", others[i:i + 3]))
        return tabs

    def _blueprint(self):
        rrb = self._rrb
        eye, look = scene.camera(self.model.spacecraft)
        view3d = rrb.Spatial3DView(
            origin="world", name=self._title(),
            eye_controls=rrb.EyeControls3D(position=eye, look_target=look, eye_up=[0, 0, 1]))
        tabs = [rrb.Vertical(*views, name=name) for name, views in self._plot_views()]
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(view3d, rrb.TextLogView(origin="events", name="episodes"),
                             row_shares=[6, 1]),
                rrb.Tabs(*tabs),
                column_shares=[3, 2],
            ),
            rrb.BlueprintPanel(state="collapsed"),
            rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(timeline="sim_time", state="collapsed"),
        )

    def _update_blueprint(self) -> None:
        key = self._layout_key()
        if key != self._blueprint_key:
            self._blueprint_key = key
            self.blueprint = self._blueprint()
            self.recording.send_blueprint(self.blueprint, make_active=True, make_default=True)

    def _send_properties(self) -> None:
        rr = self._rr
        ex: Any = self.fixed_exaggeration
        if ex is None:
            ex = (self.exaggerations[0] if len(self.exaggerations) == 1
                  else list(self.exaggerations) or None)
        props = {"env_id": self.env_id, "task": self.task, "seed": self.seed,
                 "policy": self.policy, "exaggeration": ex,
                 "exaggeration_mode": "fixed" if self.fixed_exaggeration is not None else "auto",
                 "strain_limit_microstrain": self.strain_limit * 1e6,
                 "spacecraft": self.model.spacecraft.name, "dt": float(self.model.dt),
                 "flexsat_gym_version": __version__}
        self.recording.send_property("flexsat", rr.AnyValues(
            **{k: v for k, v in props.items() if v is not None}))

    # ------------------------------------------------------------------ static
    def log_static(self) -> None:
        """Log what does not change: properties, axes, hub, undeformed appendages, the target
        ghost, the strain legend, series styles, labels. Idempotent; called by the first
        :meth:`log_step` if needed."""
        if self._static_done:
            return
        self._check_open()
        rr, rec = self._rr, self.recording
        title = " · ".join(str(v) for v in (
            self.env_id or self.model.spacecraft.name, self.task,
            None if self.seed is None else f"seed {self.seed}",
            None if self.policy is None else f"policy {self.policy}") if v is not None)
        rec.send_recording_name(title)
        self._send_properties()
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/inertial_axes", rr.Arrows3D(
            vectors=np.eye(3) * self._arrow_len, colors=_AXIS_COLORS, radii=0.02,
            labels=["X", "Y", "Z"]), static=True)
        rec.log("world/spacecraft/body_axes", rr.Arrows3D(
            vectors=np.eye(3) * 2.0 * self._r_hub, colors=_AXIS_COLORS, radii=0.03),
            static=True)
        r = self._r_hub
        rec.log("world/spacecraft/hub", rr.Cylinders3D(
            lengths=[2.0 * r], radii=[r], colors=[[200, 170, 90]], fill_mode="solid"),
            static=True)
        self._log_legend()
        for a, n, p in zip(self._apps, self.appendage_names, self.appendage_paths, strict=True):
            ends = np.stack([a.root, a.root + a.length * a.axis])
            base = f"world/spacecraft/appendages/{p}"
            rec.log(f"{base}/undeformed", rr.LineStrips3D([ends], colors=[_GREY], radii=0.01),
                    static=True)
            rec.log(f"{base}/tip", rr.Points3D.from_fields(labels=[n], show_labels=True),
                    static=True)
            rec.log(f"plots/strain/{p}", rr.SeriesLines(
                names=[gauge_label(n, 0.0, d) for d in BENDING_DIRECTIONS]), static=True)
            rec.log(f"plots/tip_deflection/{p}", rr.SeriesLines(
                names=[f"{n}/{d}" for d in BENDING_DIRECTIONS]), static=True)
        rec.log("plots/body_rates", rr.SeriesLines(names=["x", "y", "z"],
                                                   colors=_AXIS_COLORS), static=True)
        rec.log("plots/torque", rr.SeriesLines(names=["x", "y", "z"], colors=_AXIS_COLORS),
                static=True)
        if self.wheel_paths:
            rec.log("plots/wheel_speed", rr.SeriesLines(
                names=[w.name for w in self.model.spacecraft.wheels]), static=True)
        if self.thruster_paths:
            self._log_thrusters_static()
        rec.log("plots/attitude_error", rr.SeriesLines(names=["attitude error"]), static=True)
        rec.log("plots/pointing_error", rr.SeriesLines(names=["pointing error"]), static=True)
        self._static_done = True

    def _log_thrusters_static(self) -> None:
        """The markers of the thrusters on the hub (fixed in body axes) and the propellant plot's
        series name."""
        rr, rec = self._rr, self.recording
        for th, p in zip(self.model.spacecraft.thrusters, self.thruster_paths, strict=True):
            if th.appendage is None:
                rec.log(f"world/spacecraft/thrusters/{p}", rr.Points3D(
                    [th.position], colors=[_THRUSTER], radii=0.08), static=True)
        rec.log("plots/propellant", rr.SeriesLines(names=["propellant used [g]"]), static=True)

    def _log_legend(self) -> None:
        """The strain colour bar: a strip in world axes below the spacecraft, one labelled stop
        per decade (µε)."""
        rr, rec = self._rr, self.recording
        stops = scene.strain_legend(self.strain_limit)
        S = self._span
        x = np.linspace(-0.5 * S, 0.5 * S, len(stops))
        y0, z0, h = -0.35 * S, -0.45 * S, 0.05 * S
        u = np.linspace(0.0, 1.0, 33)
        xs = -0.5 * S + u * S
        mag = self.strain_limit * 10.0 ** ((u - 1.0) * scene.STRAIN_DECADES)
        cols = scene.strain_colors(mag, self.strain_limit)
        verts = np.concatenate([np.stack([xs, np.full_like(xs, y0), np.full_like(xs, z0)], 1),
                                np.stack([xs, np.full_like(xs, y0), np.full_like(xs, z0 + h)],
                                         1)])
        n = len(xs)
        i = np.arange(n - 1)
        tri = np.concatenate([np.stack([i, i + 1, n + i], 1), np.stack([i + 1, n + i + 1, n + i],
                                                                        1)])
        rec.log("world/strain_legend/bar", rr.Mesh3D(
            vertex_positions=verts, triangle_indices=tri.astype(np.uint32),
            vertex_colors=np.concatenate([cols, cols])), static=True)
        rec.log("world/strain_legend/stops", rr.Points3D(
            np.stack([x, np.full_like(x, y0), np.full_like(x, z0 - 0.6 * h)], 1),
            colors=[c for _, c in stops], radii=0.06,
            labels=[("strain " if j == 0 else "") + lab for j, (lab, _) in enumerate(stops)],
            show_labels=True), static=True)

    def _log_target_ghost(self) -> None:
        """The spacecraft at the target attitude: wireframe hub and panel outlines (static, in
        the ``world/target`` frame), labelled once."""
        rr, rec = self._rr, self.recording
        r = self._r_hub
        rec.log("world/target/ghost/hub", rr.Cylinders3D(
            lengths=[2.0 * r], radii=[r], colors=[_GHOST], fill_mode="majorwireframe",
            line_radii=0.02), static=True)
        outlines = []
        for a in self._apps:
            half = 0.5 * scene.panel_width(a) * a.bending_axis
            p0, p1 = a.root, a.root + a.length * a.axis
            outlines.append(np.stack([p0 - half, p1 - half, p1 + half, p0 + half, p0 - half]))
        rec.log("world/target/ghost/panels", rr.LineStrips3D(outlines, colors=[_GHOST],
                                                             radii=0.03), static=True)
        if self._apps:
            a = self._apps[0]
            tip = a.root + a.length * a.axis - 0.5 * scene.panel_width(a) * a.bending_axis
            rec.log("world/target/ghost/label", rr.Points3D(
                [tip], colors=[_GHOST], radii=0.05, labels=["target"], show_labels=True),
                static=True)

    # ------------------------------------------------------------------ episodes
    def start_episode(self, seed: int | None = None, **info: Any) -> None:
        """Mark the start of an episode (ends a running one first). Optional: the first
        :meth:`log_step` after construction or :meth:`end_episode` starts one."""
        self._check_open()
        self.log_static()
        if self._in_episode:
            self.end_episode()
        self.episode += 1
        self._in_episode = True
        self._episode_samples = 0
        self._buffer = []
        self._rr_time(self._offset)
        extra = "".join(f", {k}={v}" for k, v in info.items())
        sd = "" if seed is None else f" (seed {seed})"
        self.recording.log("events", self._rr.TextLog(
            f"episode {self.episode} start{sd}{extra}", level="INFO"))

    def log_step(self, t: float, x, torque=None, observation=None,
                 reward_terms: Mapping[str, float] | None = None, target_quaternion=None,
                 extras: dict | None = None) -> None:
        """Log one sample at episode time ``t`` [s].

        Args:
            t: simulated time since the episode's reset [s].
            x: the true state ``(nx,)``.
            torque: commanded body torque ``(3,)`` [N m] (None: not drawn).
            observation: the observation (any array; flattened into ``observation``).
            reward_terms: ``{name: value}``; each goes to ``plots/reward/<name>``.
            target_quaternion: target attitude, scalar-first, body->inertial (None: no target).
            extras: more numbers (scalars or arrays) for ``plots/extras/<key>``. With a
                spacecraft with thrusters, ``thruster_on_time`` (nt,) [s] (the on-times of the
                step that ends here: a thruster with one > 0 is drawn firing) and
                ``propellant_used`` [kg] (``plots/propellant``, in grams) are taken out of them.
        """
        self._check_open()
        if self._deferred_file:
            self._deferred_file = False
            self._open_sinks()          # what was logged so far is buffered, and goes there too
        if not self._in_episode:
            self.start_episode()
        model = self.model
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (model.nx,):
            raise ValueError(f"RerunRecorder.log_step x: expected a state of {model.nx} numbers, "
                             f"found shape {np.shape(x)}")
        if not np.isfinite(t):
            raise ValueError(f"RerunRecorder.log_step t: expected a finite time [s], found {t!r}")
        on_time, propellant, extras = self._thruster_inputs(extras)
        self._rr_time(self._offset + float(t))
        self._step += 1
        self._episode_samples += 1
        q = np.asarray(model.quaternion(x), dtype=float).reshape(4)
        self._log_structure(x, q, on_time)
        if propellant is not None:
            self.recording.log("plots/propellant", self._rr.Scalars(propellant * 1e3))
            self._grow("plots/propellant", propellant * 1e3)
        w = x[model.sl_omega]
        self.recording.log("plots/body_rates", self._rr.Scalars(np.degrees(w)))
        self._grow("plots/body_rates", np.degrees(w))
        if target_quaternion is not None:
            self._log_target(x, q, target_quaternion)
        if self.wheel_paths:
            self._log_wheels(x, float(t))
        if torque is not None:
            self._log_torque(torque)
        if observation is not None:
            self._log_observation(np.asarray(observation, dtype=float).reshape(-1))
        if reward_terms:
            self._log_reward_terms(reward_terms)
        if extras:
            self._log_extras(extras)

    def _thruster_inputs(self, extras: dict | None):
        """``(on-times (nt,) [s] or None, propellant used [kg] or None, the other extras)``:
        ``thruster_on_time`` and ``propellant_used`` taken out of ``extras`` when the spacecraft
        has thrusters (else left there, plotted as any extra)."""
        if not self.thruster_paths or not extras:
            return None, None, extras
        rest = dict(extras)
        on = rest.pop("thruster_on_time", None)
        prop = rest.pop("propellant_used", None)
        if on is not None:
            on = np.asarray(on, dtype=float).reshape(-1)
            if on.shape != (len(self.thruster_paths),):
                raise ValueError(f"RerunRecorder.log_step extras['thruster_on_time']: expected "
                                 f"{len(self.thruster_paths)} on-times [s], found shape {on.shape}")
        if prop is not None:
            prop = float(np.asarray(prop, dtype=float).reshape(()))
        return on, prop, rest or None

    def _log_structure(self, x: np.ndarray, q: np.ndarray, on_time: np.ndarray | None = None) -> None:
        """The hub pose, the 3-D geometry (or its buffering until the episode's end) with the
        thrusters firing for ``on_time`` (nt,) [s] (None: none), and each appendage's root strain
        and tip deflection."""
        rr, rec, model = self._rr, self.recording, self.model
        rec.log("world/spacecraft", rr.Transform3D(
            translation=x[model.sl_R], quaternion=rr.Quaternion(xyzw=[q[1], q[2], q[3], q[0]])))
        if self.fixed_exaggeration is not None:
            self._log_geometry(x, self.fixed_exaggeration, on_time)
        else:
            self._buffer.append((self._last_time, self._step - 1, x.copy(), on_time))
        for k, p in enumerate(self.appendage_paths):
            root_eps = np.asarray(model.strain(x, k, [0.0])).reshape(2)
            tip = np.asarray(model.tip_deflection(x, k)).reshape(2)
            if float(np.hypot(*tip)) > self._peak[0]:
                self._peak = (float(np.hypot(*tip)), self._last_time)
            rec.log(f"plots/strain/{p}", rr.Scalars(root_eps * 1e6))
            rec.log(f"plots/tip_deflection/{p}", rr.Scalars(tip * 1e3))
            n2 = 2 * len(self.appendage_paths)
            self._grow("plots/strain", root_eps * 1e6, n2)
            self._grow("plots/tip_deflection", tip * 1e3, n2)

    def _log_target(self, x: np.ndarray, q: np.ndarray, target_quaternion) -> None:
        """The target: a ghost of the spacecraft at the target attitude, and the attitude and
        pointing errors."""
        rr, rec = self._rr, self.recording
        qt = np.asarray(target_quaternion, dtype=float).reshape(4)
        qt = qt / np.linalg.norm(qt)
        if not self._has_target:
            self._has_target = True
            self._log_target_ghost()
        rec.log("world/target", rr.Transform3D(
            translation=x[self.model.sl_R],
            quaternion=rr.Quaternion(xyzw=[qt[1], qt[2], qt[3], qt[0]])))
        bore = _quat_to_matrix(q) @ self.boresight
        tgt = _quat_to_matrix(qt) @ self.boresight
        att = _quat_angle_deg(q, qt)
        rec.log("plots/attitude_error", rr.Scalars(att))
        cosang = float(np.clip(bore @ tgt, -1.0, 1.0))
        pe = float(np.degrees(np.arccos(cosang)))
        rec.log("plots/pointing_error", rr.Scalars(pe))
        self._grow("plots", [att, pe])

    def _log_torque(self, torque) -> None:
        """The commanded torque: an arrow scaled to the largest so far, and its plot."""
        rr, rec = self._rr, self.recording
        tau = np.asarray(torque, dtype=float).reshape(3)
        mag = float(np.linalg.norm(tau))
        self._peak_torque = max(self._peak_torque, mag)
        scale = self._arrow_len / max(self._peak_torque, 1e-12)
        rec.log("world/spacecraft/torque", rr.Arrows3D(
            vectors=[tau * scale], colors=[[255, 0, 255]], radii=0.05))
        rec.log("plots/torque", rr.Scalars(tau))
        self._grow("plots/torque", tau)

    def _log_wheels(self, x: np.ndarray, t: float) -> None:
        """Each reaction wheel's rim and spoke (:func:`~flexsat_gym.envs.scene.wheel_drawing`;
        the spoke at the wheel's angle relative to the hub slowed down
        :data:`~flexsat_gym.envs.scene.WHEEL_SPIN_SLOWDOWN` times) and the wheel speeds' plot,
        at episode time ``t`` [s]."""
        rr, rec, model = self._rr, self.recording, self.model
        om = np.asarray(model.wheel_speeds(x), dtype=float).reshape(-1)
        last, t_last = self._wheel_last
        if self._episode_samples > 1:                        # the episode's first sample: no turn
            self.wheel_angle = self.wheel_angle + 0.5 * (om + last) * (t - t_last)
        self._wheel_last = (om, t)
        wa = model.wheel_arrays
        cols = scene.wheel_colors(om, wa.max_speed)
        for i, p in enumerate(self.wheel_paths):
            rim, spoke = scene.wheel_drawing(wa.axes[i], self._wheel_centres[i], self._wheel_radius,
                                             self.wheel_angle[i] / scene.WHEEL_SPIN_SLOWDOWN)
            rec.log(f"world/spacecraft/wheels/{p}", rr.LineStrips3D(
                [rim, spoke], colors=[cols[i], cols[i]], radii=[0.02, 0.04]))
        rec.log("plots/wheel_speed", rr.Scalars(om))
        self._grow("plots/wheel_speed", om)

    def _log_reward_terms(self, reward_terms: Mapping[str, float]) -> None:
        rr, rec = self._rr, self.recording
        for key, v in reward_terms.items():
            name = entity_name(key, "term")
            if name not in self._reward_names:
                self._reward_names.add(name)
                rec.log(f"plots/reward/{name}", rr.SeriesLines(names=[str(key)]), static=True)
            rec.log(f"plots/reward/{name}", rr.Scalars(float(v)))
            self._grow("plots/reward", [float(v)], len(self._reward_names))

    def _log_extras(self, extras: dict) -> None:
        rr, rec = self._rr, self.recording
        for key, v in extras.items():
            arr = np.asarray(v, dtype=float).reshape(-1)
            if key == "strain_gauges":
                ent, arr = "plots/strain_gauges", arr * 1e6     # m/m -> µε
            else:
                ent = f"plots/extras/{entity_name(key, 'extra')}"
            if ent not in self._extra_names:
                self._extra_names[ent] = str(key)
                names = self.series_names.get(key)
                if names is None or len(names) != arr.size:
                    names = [str(key)] if arr.size == 1 else [f"{key}[{i}]"
                                                              for i in range(arr.size)]
                rec.log(ent, rr.SeriesLines(names=list(names)), static=True)
            rec.log(ent, rr.Scalars(arr))
            self._grow(ent, arr)

    def _grow(self, plot: str, values, n_series: int | None = None) -> None:
        """Widen the y range of ``plot`` (a view origin) to hold ``values``."""
        v = np.asarray(values, dtype=float).reshape(-1)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return
        r = self._ranges.setdefault(plot, [float(v.min()), float(v.max()), 0])
        r[0], r[1] = min(r[0], float(v.min())), max(r[1], float(v.max()))
        r[2] = max(r[2], v.size if n_series is None else n_series)

    def _log_geometry(self, x: np.ndarray, a: float, on_time: np.ndarray | None = None) -> None:
        """The deformed panels, centre lines and tips of one sample, exaggerated by ``a``
        (at the recording's current time), and the thrusters firing for ``on_time`` [s]."""
        rr, rec, model = self._rr, self.recording, self.model
        if self.thruster_paths:
            self._log_thrusters(x, a, on_time)
        for k, p in enumerate(self.appendage_paths):
            verts, tri, vmag = scene.panel_mesh(model, x, k, self._stations[k], a)
            pts, eps = scene.centerline(model, x, k, self._stations[k], a)
            mag = np.hypot(eps[:, 0], eps[:, 1])
            base = f"world/spacecraft/appendages/{p}"
            rec.log(f"{base}/panel", rr.Mesh3D(
                vertex_positions=verts, triangle_indices=tri,
                vertex_colors=scene.strain_colors(vmag, self.strain_limit)))
            segs = np.stack([pts[:-1], pts[1:]], axis=1)
            rec.log(f"{base}/deformed", rr.LineStrips3D(
                segs, colors=scene.strain_colors(0.5 * (mag[1:] + mag[:-1]), self.strain_limit),
                radii=0.03))
            rec.log(f"{base}/tip", rr.Points3D(
                pts[-1:], radii=0.1, colors=scene.strain_colors(mag[-1:], self.strain_limit)))

    def _log_thrusters(self, x: np.ndarray, a: float, on_time: np.ndarray | None) -> None:
        """The markers of the thrusters on the appendages (at ``r + a phi eta``,
        :func:`~flexsat_gym.envs.scene.thruster_points`), the plume of each thruster with an
        on-time > 0 (:func:`~flexsat_gym.envs.scene.thruster_plume`), and a Clear of each plume
        drawn at the last sample that no longer fires."""
        rr, rec = self._rr, self.recording
        pts = scene.thruster_points(self.model, x, a)
        fired = np.zeros(len(self.thruster_paths), dtype=bool) if on_time is None else on_time > 0
        for j, (th, p) in enumerate(zip(self.model.spacecraft.thrusters, self.thruster_paths, strict=True)):
            base = f"world/spacecraft/thrusters/{p}"
            if th.appendage is not None:
                rec.log(base, rr.Points3D(pts[j:j + 1], colors=[_THRUSTER], radii=0.08))
            if fired[j]:
                strips = scene.thruster_plume(pts[j], th.direction, th.thrust)
                rec.log(f"{base}/plume", rr.LineStrips3D(
                    strips, colors=[_PLUME], radii=[0.04] + [0.02] * (len(strips) - 1)))
            elif self._plume_drawn[j]:
                rec.log(f"{base}/plume", rr.Clear(recursive=False))
        self._plume_drawn = fired

    def _log_observation(self, o: np.ndarray) -> None:
        rr, rec = self._rr, self.recording
        layout = self.observation_layout
        if layout is None:
            if self._obs_n != o.size:
                self._obs_n = o.size
                rec.log("observation", rr.SeriesLines(
                    names=[f"obs[{i}]" for i in range(o.size)]), static=True)
            rec.log("observation", rr.Scalars(o))
            self._grow("observation", o)
            return
        first = not self._obs_channels
        for name, ch in layout.items():
            v = o[ch.slice] * np.asarray(getattr(ch, "scale", 1.0), dtype=float)
            unit = str(getattr(ch, "unit", ""))
            if unit == "m/m":
                v, unit = v * 1e6, "µε"
            ent = f"observation/{entity_name(name, 'channel')}"
            if first:
                self._obs_channels.append((ent, unit))
                labels = list(getattr(ch, "labels", ()) or ())
                if len(labels) != v.size:
                    labels = [f"{name}[{i}]" for i in range(v.size)]
                rec.log(ent, rr.SeriesLines(names=[str(lab) for lab in labels]), static=True)
            rec.log(ent, rr.Scalars(v))
            self._grow(ent, v)

    def end_episode(self, **summary: Any) -> None:
        """Mark the end of the episode (``summary`` items are added to the marker), log its 3-D
        geometry when the exaggeration is chosen per episode, send the updated layout and
        properties, and flush the sinks, so that the file holds every episode ended so far.
        No-op outside an episode."""
        self._check_open()
        if not self._in_episode:
            return
        a = self.fixed_exaggeration
        if a is None:
            peak = scene.peak_tip_deflection(self.model, [b[2] for b in self._buffer]) \
                if self._buffer else 0.0
            a = scene.exaggeration_for(peak, self._L)
            for sim_time, step, x, on_time in self._buffer:
                self.recording.set_time("sim_time", duration=sim_time)
                self.recording.set_time("step", sequence=step)
                self._log_geometry(x, a, on_time)
            self._buffer = []
        self.exaggerations.append(a)
        self.peak_times.append(self._peak[1])
        self._peak = (-1.0, 0.0)
        extra = "".join(f", {k}={v}" for k, v in summary.items())
        last = self._offset if self._last_time is None else self._last_time
        self._rr_time(last)
        steps = max(self._episode_samples - 1, 0)
        self.recording.log("events", self._rr.TextLog(
            f"episode {self.episode} end: {steps} steps ({self._episode_samples} samples), "
            f"{last - self._offset:.3f} s, deflection ×{a:g}{extra}", level="INFO"))
        self._in_episode = False
        self._offset = last + float(self.model.dt)
        if not self._deferred_file:
            self._send_properties()
            self._update_blueprint()
            self._flush()

    def close(self) -> None:
        """End a running episode, flush and close the sinks (writes the file's footer).
        Idempotent."""
        if self._closed:
            return
        if self._in_episode:
            self.end_episode()
        if not self._deferred_file:
            self.log_static()   # an empty recording still opens with its layout
            self._update_blueprint()
            self._flush()
        self.recording.disconnect()
        self._closed = True

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ helpers
    def _flush(self) -> None:
        # a viewer that went away must not block the program (rerun would wait forever)
        if self._spawned:
            self.recording.flush(timeout_sec=_FLUSH_TIMEOUT_S)
        else:
            self.recording.flush()

    def _rr_time(self, sim_time: float) -> None:
        self._last_time = float(sim_time)
        self.recording.set_time("sim_time", duration=float(sim_time))
        self.recording.set_time("step", sequence=self._step)

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("RerunRecorder: the recording is closed")

    def __repr__(self) -> str:
        where = self.path if self.path is not None else "viewer"
        return f"RerunRecorder({self.env_id or self.model.spacecraft.name!r} -> {where})"
