"""Log a flexible spacecraft's episodes to rerun: :class:`RerunRecorder`.

What gets logged (entity paths are fixed; the tests read them back)::

    world                                   ViewCoordinates (right-handed, z up)      static
    world/inertial_axes                     inertial x, y, z arrows                   static
    world/spacecraft                        hub pose: Transform3D(R, q body->inertial) sim_time
    world/spacecraft/body_axes              body x, y, z arrows                       static
    world/spacecraft/hub                    Cylinders3D of the hub radius             static
    world/spacecraft/appendages/<name>/undeformed   straight centre line              static
    world/spacecraft/appendages/<name>/deformed     deformed centre line, one segment per
                                            pair of stations, coloured by local strain sim_time
    world/spacecraft/appendages/<name>/tip  tip point, labelled with the exaggeration sim_time
    world/spacecraft/torque                 commanded torque (body axes)              sim_time
    world/pointing/boresight                actual boresight (inertial)               sim_time
    world/pointing/target                   target pointing direction (inertial)      sim_time
    plots/body_rates                        omega x, y, z [deg/s]                     sim_time
    plots/attitude_error                    rotation angle from the target [deg]      sim_time
    plots/pointing_error                    boresight-to-target angle [deg]           sim_time
    plots/strain/<name>                     root surface strain along e2, e3 [µε]     sim_time
    plots/tip_deflection/<name>             tip deflection along e2, e3 [mm]          sim_time
    plots/torque                            torque x, y, z [N m]                      sim_time
    plots/reward/<term>                     each reward term                          sim_time
    plots/strain_gauges                     extras["strain_gauges"] (an env's gauges) [µε]
    plots/extras/<key>                      other caller-supplied numbers             sim_time
    observation                             the observation vector                    sim_time
    observation/<channel>                   ... per channel, with an observation_layout
    events                                  episode start/end markers (TextLog)       sim_time

Timelines: ``sim_time`` (a duration in seconds) and ``step`` (a sequence over the whole
recording). Episodes recorded by one recorder are laid end to end on ``sim_time``: episode
``k + 1`` starts one control step after episode ``k`` ended (so the time series do not overlap),
and each boundary is marked in ``events``. Recording properties (``/__properties``) and the
recording name carry the env id, task, seed and policy.

The deformed centre line of appendage k in body axes is
``r(s) = root + s e1 + a (d2(s) e2 + d3(s) e3)`` with the exaggeration factor ``a`` (deflections
are millimetres on a 10 m beam); ``a`` is shown in the 3-D view's title and the tip labels.
"""

from __future__ import annotations

import datetime as _dt
import re
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from flexsat_gym.dynamics.rotations import quat_to_matrix

from ._rerun import require_rerun

__all__ = [
    "RerunRecorder", "DEFAULT_EXAGGERATION", "appendage_centerline", "strain_colors",
    "entity_name",
]

#: Default exaggeration of elastic deflections in the 3-D view.
DEFAULT_EXAGGERATION = 100.0

_AXIS_COLORS = np.array([[230, 60, 60], [60, 200, 60], [60, 110, 240]], dtype=np.uint8)
_GREY = [150, 150, 150]
# |strain| / scale -> colour: blue (unstrained) through yellow to red (peak)
_CMAP_STOPS = np.array([0.0, 0.35, 0.7, 1.0])
_CMAP_RGB = np.array([[40, 90, 220], [60, 200, 200], [250, 210, 50], [225, 40, 40]], float)


def entity_name(name: str, fallback: str) -> str:
    """A readable entity-path part for a user-supplied name (letters, digits, ``_ - .`` kept;
    ``+`` becomes ``p``, anything else ``_``); ``fallback`` for an empty result."""
    s = re.sub(r"[^A-Za-z0-9_.\-]", lambda m: "p" if m.group(0) == "+" else "_", str(name))
    return s.strip("._") or fallback


def appendage_centerline(model, x, k: int, stations, exaggeration: float = DEFAULT_EXAGGERATION):
    """Deformed centre line and surface strain of appendage ``k``.

    Args:
        model: the :class:`~flexsat_gym.dynamics.HybridModel`.
        x: one state ``(nx,)``.
        stations: arc lengths from the root [m], ``(n,)``.
        exaggeration: factor on the elastic deflection.

    Returns:
        ``(points, strain)``: ``(n, 3)`` body-axis positions [m] and ``(n, 2)`` strain [m/m]
        along (e2, e3).
    """
    a = model.spacecraft.appendages[k]
    s = np.asarray(stations, dtype=float)
    d = np.asarray(model.deflection(x, k, s)).reshape(len(s), 2)
    eps = np.asarray(model.strain(x, k, s)).reshape(len(s), 2)
    pts = (a.root[None, :] + s[:, None] * a.axis[None, :]
           + exaggeration * (d[:, :1] * a.bending_axis[None, :]
                             + d[:, 1:] * a.second_bending_axis[None, :]))
    return pts, eps


def strain_colors(magnitude, scale: float) -> np.ndarray:
    """RGB ``uint8`` colours for strain magnitudes relative to ``scale`` (clipped to [0, 1])."""
    u = np.clip(np.asarray(magnitude, dtype=float) / max(float(scale), 1e-300), 0.0, 1.0)
    rgb = np.stack([np.interp(u, _CMAP_STOPS, _CMAP_RGB[:, c]) for c in range(3)], axis=-1)
    return np.round(rgb).astype(np.uint8)


def _quat_angle_deg(q, qt) -> float:
    """Rotation angle [deg] between two unit quaternions (sign-insensitive)."""
    c = min(1.0, abs(float(np.dot(q, qt))) / (np.linalg.norm(q) * np.linalg.norm(qt)))
    return float(np.degrees(2.0 * np.arccos(c)))


def _quat_to_matrix(q) -> np.ndarray:
    """Body-to-inertial matrix of a (normalised here) scalar-first quaternion."""
    q = np.asarray(q, dtype=float)
    return quat_to_matrix(q / np.linalg.norm(q))


class RerunRecorder:
    """Record episodes of a flexible spacecraft to rerun (a file, a spawned viewer, or both).

    Args:
        model: the :class:`~flexsat_gym.dynamics.HybridModel` being simulated.
        env_id, task, seed, policy: what is recorded; they name the recording and are stored as
            recording properties (``/__properties/flexsat``).
        path: write an ``.rrd`` file there (parent folders are created). Flushed at the end of
            every episode, finalised by :meth:`close`.
        spawn: start a rerun viewer and stream to it live (needs a display).
            With neither ``path`` nor ``spawn``, a file ``flexsat_<env>_<UTC time>.rrd`` is written
            in the current folder (headless default), opened at the first :meth:`log_step` (no
            step, no file); :attr:`path` says where.
        exaggeration: factor on elastic deflections in the 3-D view (shown in the view).
        application_id: rerun application id (recordings with the same id share a blueprint).
        n_stations: points sampled along each appendage.
        boresight: the body-axis boresight direction drawn against the target.
        strain_scale: the strain magnitude [m/m] drawn full red; ``None``: the peak seen so far.
        recording_id: rerun recording id (a fresh UUID by default).
        observation_layout: ``{name: channel}`` with ``.slice``, ``.scale``, ``.unit``,
            ``.labels`` (a FlexSat env's ``observation_layout()``): the observation is then
            logged per channel in physical units (``observation/<name>``; m/m as µε) instead
            of as one raw vector (``observation``).

    Use::

        rec = RerunRecorder(model, env_id="FlexSat-Vibration-v0", seed=0, policy="zero",
                            path="out.rrd")
        for t, x in zip(ts, xs):
            rec.log_step(t, x, torque)
        rec.end_episode()
        rec.close()

    :meth:`log_static` (geometry, blueprint, properties) runs on the first :meth:`log_step` when
    it was not called; :meth:`start_episode` likewise. The recorder is a context manager.
    """

    def __init__(
        self,
        model,
        *,
        env_id: str | None = None,
        task: str | None = None,
        seed: int | None = None,
        policy: str | None = None,
        path: str | Path | None = None,
        spawn: bool = False,
        exaggeration: float = DEFAULT_EXAGGERATION,
        application_id: str = "flexsat_gym",
        n_stations: int = 21,
        boresight=(0.0, 0.0, 1.0),
        strain_scale: float | None = None,
        recording_id: str | None = None,
        observation_layout: Mapping | None = None,
    ) -> None:
        rr, rrb = require_rerun()
        self._rr, self._rrb = rr, rrb
        if not (isinstance(exaggeration, (int, float)) and np.isfinite(exaggeration)
                and exaggeration >= 0):
            raise ValueError(f"RerunRecorder.exaggeration: expected a number >= 0, "
                             f"found {exaggeration!r}")
        if not (isinstance(n_stations, (int, np.integer)) and n_stations >= 2):
            raise ValueError(f"RerunRecorder.n_stations: expected an integer >= 2, "
                             f"found {n_stations!r}")
        b = np.asarray(boresight, dtype=float).reshape(-1)
        if b.shape != (3,) or not np.all(np.isfinite(b)) or np.linalg.norm(b) == 0:
            raise ValueError(f"RerunRecorder.boresight: expected a non-zero 3-vector, "
                             f"found {boresight!r}")
        if strain_scale is not None and not (np.isfinite(strain_scale) and strain_scale > 0):
            raise ValueError(f"RerunRecorder.strain_scale: expected a positive number or None, "
                             f"found {strain_scale!r}")
        self.model = model
        self.env_id, self.task, self.seed, self.policy = env_id, task, seed, policy
        self.exaggeration = float(exaggeration)
        self.application_id = application_id
        self.boresight = b / np.linalg.norm(b)
        self.strain_scale = None if strain_scale is None else float(strain_scale)
        sc = model.spacecraft
        self._apps = list(sc.appendages)
        names: list[str] = []
        for k, a in enumerate(self._apps):
            n = entity_name(getattr(a, "name", ""), f"appendage_{k}")
            names.append(n if n not in names else f"{n}_{k}")
        #: entity-path part of each appendage (``world/spacecraft/appendages/<name>``)
        self.appendage_names = names
        self._stations = [np.linspace(0.0, a.length, int(n_stations)) for a in self._apps]
        L = max([a.length for a in self._apps], default=0.0)
        self._r_hub = float(sc.hub.radius)
        self._arrow_len = max(3.0 * self._r_hub, 0.6 * L, 1.0)
        self._peak_strain = 0.0
        self._peak_torque = 0.0
        self._static_done = False
        self._closed = False
        self._reward_names: set[str] = set()
        self._extra_names: set[str] = set()
        self._obs_n: int | None = None
        self.observation_layout = None if observation_layout is None else dict(
            observation_layout)
        #: series names for array-valued extras, by key (default ``key[i]``)
        self.series_names: dict[str, list[str]] = {}
        self.episode = -1              # index of the current (or last) episode
        self._in_episode = False
        self._offset = 0.0             # sim_time of the current episode's t = 0
        self._last_time = None         # last sim_time logged
        self._step = 0                 # global step counter (the ``step`` timeline)
        self._episode_steps = 0

        self.recording = rr.RecordingStream(
            application_id, recording_id=recording_id or uuid.uuid4().hex)
        self.recording.set_log_time_enabled(False)   # deterministic files: sim_time, step
        self.blueprint = self._blueprint()
        # the default file is opened at the first step only (a recorder that never logs a step,
        # e.g. gymnasium's render-mode check, leaves no file behind)
        self._deferred_file = path is None and not spawn
        if self._deferred_file:
            stamp = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d-%H%M%S")
            path = f"flexsat_{entity_name(env_id or sc.name or 'model', 'model')}_{stamp}.rrd"
        #: the ``.rrd`` file written (None when only streaming to a viewer)
        self.path = None if path is None else Path(path)
        if not self._deferred_file:
            self._open_sinks(spawn)

    def _open_sinks(self, spawn: bool = False) -> None:
        rr = self._rr
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        if spawn and self.path is not None:
            self.recording.spawn(connect=False)
            self.recording.set_sinks(rr.GrpcSink(), rr.FileSink(str(self.path)),
                                     default_blueprint=self.blueprint)
        elif spawn:
            self.recording.spawn(default_blueprint=self.blueprint)
        else:
            self.recording.save(str(self.path), default_blueprint=self.blueprint)

    # ------------------------------------------------------------------ layout
    def _blueprint(self):
        rrb = self._rrb
        ts = rrb.TimeSeriesView
        view3d = rrb.Spatial3DView(
            origin="world", name=f"spacecraft (deflection ×{self.exaggeration:g})")
        signals = rrb.Vertical(
            ts(origin="plots/body_rates", name="body rates [deg/s]"),
            ts(origin="plots", contents=["plots/attitude_error", "plots/pointing_error"],
               name="attitude / pointing error [deg]"),
            ts(origin="plots/strain", name="root strain [µε]"),
            ts(origin="plots/torque", name="torque [N m]"),
            ts(origin="plots/reward", name="reward terms"),
            name="signals",
        )
        more = rrb.Vertical(
            ts(origin="plots/strain_gauges", name="strain gauges [µε]"),
            ts(origin="plots/tip_deflection", name="tip deflection [mm]"),
            ts(origin="observation", name="observation"),
            ts(origin="plots/extras", name="extras"),
            name="more",
        )
        return rrb.Blueprint(
            rrb.Horizontal(
                rrb.Vertical(view3d, rrb.TextLogView(origin="events", name="episodes"),
                             row_shares=[5, 1]),
                rrb.Tabs(signals, more),
                column_shares=[3, 2],
            ),
            rrb.TimePanel(timeline="sim_time"),
        )

    # ------------------------------------------------------------------ static
    def log_static(self) -> None:
        """Log what does not change: properties, axes, hub, undeformed appendages, series
        styles. Idempotent; called by the first :meth:`log_step` if needed."""
        if self._static_done:
            return
        self._check_open()
        rr, rec = self._rr, self.recording
        from flexsat_gym import __version__

        title = " · ".join(str(v) for v in (
            self.env_id or self.model.spacecraft.name, self.task,
            None if self.seed is None else f"seed {self.seed}",
            None if self.policy is None else f"policy {self.policy}") if v is not None)
        rec.send_recording_name(title)
        props = {"env_id": self.env_id, "task": self.task, "seed": self.seed,
                 "policy": self.policy, "exaggeration": self.exaggeration,
                 "spacecraft": self.model.spacecraft.name, "dt": float(self.model.dt),
                 "flexsat_gym_version": __version__}
        rec.send_property("flexsat", rr.AnyValues(**{k: v for k, v in props.items()
                                                     if v is not None}))
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.log("world/inertial_axes", rr.Arrows3D(
            vectors=np.eye(3) * self._arrow_len, colors=_AXIS_COLORS, radii=0.02,
            labels=["X", "Y", "Z"]), static=True)
        rec.log("world/spacecraft/body_axes", rr.Arrows3D(
            vectors=np.eye(3) * 2.0 * self._r_hub, colors=_AXIS_COLORS, radii=0.02,
            labels=["x", "y", "z"]), static=True)
        r = self._r_hub
        rec.log("world/spacecraft/hub", rr.Cylinders3D(
            lengths=[2.0 * r], radii=[r], colors=[[200, 170, 90]], fill_mode="solid"),
            static=True)
        for a, n in zip(self._apps, self.appendage_names, strict=True):
            ends = np.stack([a.root, a.root + a.length * a.axis])
            rec.log(f"world/spacecraft/appendages/{n}/undeformed",
                    rr.LineStrips3D([ends], colors=[_GREY], radii=0.01), static=True)
            rec.log(f"plots/strain/{n}", rr.SeriesLines(names=[f"{n} e2", f"{n} e3"]),
                    static=True)
            rec.log(f"plots/tip_deflection/{n}", rr.SeriesLines(names=[f"{n} e2", f"{n} e3"]),
                    static=True)
        rec.log("plots/body_rates", rr.SeriesLines(names=["x", "y", "z"],
                                                   colors=_AXIS_COLORS), static=True)
        rec.log("plots/torque", rr.SeriesLines(names=["x", "y", "z"], colors=_AXIS_COLORS),
                static=True)
        rec.log("plots/attitude_error", rr.SeriesLines(names=["attitude error"]), static=True)
        rec.log("plots/pointing_error", rr.SeriesLines(names=["pointing error"]), static=True)
        self._static_done = True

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
        self._episode_steps = 0
        self._episode_seed = seed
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
            extras: more numbers (scalars or arrays) for ``plots/extras/<key>``.
        """
        self._check_open()
        if self._deferred_file:
            self._deferred_file = False
            self._open_sinks()          # what was logged so far is buffered, and goes there too
        if not self._in_episode:
            self.start_episode()
        rr, rec, model = self._rr, self.recording, self.model
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.shape != (model.nx,):
            raise ValueError(f"RerunRecorder.log_step x: expected a state of {model.nx} numbers, "
                             f"found shape {np.shape(x)}")
        if not np.isfinite(t):
            raise ValueError(f"RerunRecorder.log_step t: expected a finite time [s], found {t!r}")
        self._rr_time(self._offset + float(t))
        self._step += 1
        self._episode_steps += 1

        q = np.asarray(model.quaternion(x), dtype=float).reshape(4)
        R = x[model.sl_R]
        rec.log("world/spacecraft", rr.Transform3D(
            translation=R, quaternion=rr.Quaternion(xyzw=[q[1], q[2], q[3], q[0]])))
        C = _quat_to_matrix(q)

        # appendages
        for k, n in enumerate(self.appendage_names):
            pts, eps = appendage_centerline(model, x, k, self._stations[k], self.exaggeration)
            mag = np.hypot(eps[:, 0], eps[:, 1])
            seg_mag = 0.5 * (mag[1:] + mag[:-1])
            self._peak_strain = max(self._peak_strain, float(mag.max()))
            scale = self.strain_scale or max(self._peak_strain, 1e-9)
            segs = np.stack([pts[:-1], pts[1:]], axis=1)
            base = f"world/spacecraft/appendages/{n}"
            rec.log(f"{base}/deformed", rr.LineStrips3D(
                segs, colors=strain_colors(seg_mag, scale), radii=0.04))
            rec.log(f"{base}/tip", rr.Points3D(
                pts[-1:], radii=0.08, colors=strain_colors(mag[-1:], scale),
                labels=[f"{n} ×{self.exaggeration:g}"]))
            root_eps = np.asarray(model.strain(x, k, [0.0])).reshape(2)
            tip = np.asarray(model.tip_deflection(x, k)).reshape(2)
            rec.log(f"plots/strain/{n}", rr.Scalars(root_eps * 1e6))
            rec.log(f"plots/tip_deflection/{n}", rr.Scalars(tip * 1e3))

        w = x[model.sl_omega]
        rec.log("plots/body_rates", rr.Scalars(np.degrees(w)))

        # pointing
        bore = C @ self.boresight
        rec.log("world/pointing/boresight", rr.Arrows3D(
            origins=[R], vectors=[bore * self._arrow_len], colors=[[255, 255, 255]], radii=0.03,
            labels=["boresight"]))
        if target_quaternion is not None:
            qt = np.asarray(target_quaternion, dtype=float).reshape(4)
            tgt = _quat_to_matrix(qt) @ self.boresight
            rec.log("world/pointing/target", rr.Arrows3D(
                origins=[R], vectors=[tgt * self._arrow_len], colors=[[255, 120, 0]],
                radii=0.03, labels=["target"]))
            rec.log("plots/attitude_error", rr.Scalars(_quat_angle_deg(q, qt)))
            cosang = float(np.clip(bore @ tgt, -1.0, 1.0))
            rec.log("plots/pointing_error", rr.Scalars(np.degrees(np.arccos(cosang))))

        # torque
        if torque is not None:
            tau = np.asarray(torque, dtype=float).reshape(3)
            mag = float(np.linalg.norm(tau))
            self._peak_torque = max(self._peak_torque, mag)
            scale = self._arrow_len / max(self._peak_torque, 1e-12)
            rec.log("world/spacecraft/torque", rr.Arrows3D(
                vectors=[tau * scale], colors=[[255, 0, 255]], radii=0.04,
                labels=[f"τ {mag:.3g} N m"]))
            rec.log("plots/torque", rr.Scalars(tau))

        if observation is not None:
            self._log_observation(np.asarray(observation, dtype=float).reshape(-1))

        if reward_terms:
            for key, v in reward_terms.items():
                name = entity_name(key, "term")
                if name not in self._reward_names:
                    self._reward_names.add(name)
                    rec.log(f"plots/reward/{name}", rr.SeriesLines(names=[str(key)]),
                            static=True)
                rec.log(f"plots/reward/{name}", rr.Scalars(float(v)))
        if extras:
            for key, v in extras.items():
                arr = np.asarray(v, dtype=float).reshape(-1)
                if key == "strain_gauges":
                    ent, arr = "plots/strain_gauges", arr * 1e6     # m/m -> µε
                else:
                    ent = f"plots/extras/{entity_name(key, 'extra')}"
                if ent not in self._extra_names:
                    self._extra_names.add(ent)
                    names = self.series_names.get(key)
                    if names is None or len(names) != arr.size:
                        names = [str(key)] if arr.size == 1 else [f"{key}[{i}]"
                                                                  for i in range(arr.size)]
                    rec.log(ent, rr.SeriesLines(names=list(names)), static=True)
                rec.log(ent, rr.Scalars(arr))

    def _log_observation(self, o: np.ndarray) -> None:
        rr, rec = self._rr, self.recording
        layout = self.observation_layout
        if layout is None:
            if self._obs_n != o.size:
                self._obs_n = o.size
                rec.log("observation", rr.SeriesLines(
                    names=[f"obs[{i}]" for i in range(o.size)]), static=True)
            rec.log("observation", rr.Scalars(o))
            return
        first = self._obs_n is None
        self._obs_n = o.size
        for name, ch in layout.items():
            v = o[ch.slice] * np.asarray(getattr(ch, "scale", 1.0), dtype=float)
            unit = str(getattr(ch, "unit", ""))
            if unit == "m/m":
                v, unit = v * 1e6, "µε"
            ent = f"observation/{entity_name(name, 'channel')}"
            if first:
                labels = list(getattr(ch, "labels", ()) or ())
                if len(labels) != v.size:
                    labels = [f"{name}[{i}]" for i in range(v.size)]
                rec.log(ent, rr.SeriesLines(names=[f"{lab} [{unit}]" for lab in labels]),
                        static=True)
            rec.log(ent, rr.Scalars(v))

    def end_episode(self, **summary: Any) -> None:
        """Mark the end of the episode (``summary`` items are added to the marker) and flush the
        sinks, so that the file holds every episode ended so far. No-op outside an episode."""
        self._check_open()
        if not self._in_episode:
            return
        extra = "".join(f", {k}={v}" for k, v in summary.items())
        last = self._offset if self._last_time is None else self._last_time
        self._rr_time(last)
        self.recording.log("events", self._rr.TextLog(
            f"episode {self.episode} end: {self._episode_steps} steps, "
            f"{last - self._offset:.3f} s{extra}", level="INFO"))
        self._in_episode = False
        self._offset = last + float(self.model.dt)
        if not self._deferred_file:
            self.recording.flush()

    def close(self) -> None:
        """End a running episode, flush and close the sinks (writes the file's footer).
        Idempotent."""
        if self._closed:
            return
        if self._in_episode:
            self.end_episode()
        if not self._deferred_file:
            self.log_static()   # an empty recording still opens with its layout
            self.recording.flush()
        self.recording.disconnect()
        self._closed = True

    def __enter__(self) -> RerunRecorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------------ helpers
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
