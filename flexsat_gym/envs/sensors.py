"""Sensors and the observation layout (batched; the single env is a batch of one).

The observation is the concatenation of the configured channels, each ``value / scale`` (so
``physical value = obs * scale``) clipped to ``+-obs_clip``, as float32:

=============================  =========  ======  =============================================
channel                        size       unit    value
=============================  =========  ======  =============================================
``gyro``                       3          rad/s   omega + bias + white noise (body axes)
``attitude``                   3          rad     star tracker: rotation vector of
                                                  q_target* ⊗ q (body axes) + white noise
``strain``                     2 n_g      m/m     gauge strain at each (appendage, station,
                               per app            bending direction e2 / e3) + white noise
``previous_action``            3          none    last clipped action
``true_state`` (optional)      12+2N      SI      [R, e, V, omega, eta, eta_dot] (the
                                                  ``model.linearize`` layout), unscaled
=============================  =========  ======  =============================================

:meth:`ObservationLayout.describe` prints this table for a concrete configuration (slices and
scales), and the envs expose it as ``observation_layout()``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat_gym.dynamics import HybridModel
from flexsat_gym.envs.naming import BENDING_DIRECTIONS, appendage_names, gauge_label

from .config import SensorConfig

__all__ = ["Channel", "ObservationLayout", "strain_map"]


@dataclass(frozen=True)
class Channel:
    """One observation channel: ``obs[slice] * scale`` is the sensed value in ``unit``.

    ``noise_std``: per-element white-noise standard deviation in ``unit`` (0 when noise is off);
    ``labels``: a name per element."""

    name: str
    slice: slice
    unit: str
    scale: np.ndarray
    noise_std: np.ndarray
    labels: tuple[str, ...]
    description: str

    @property
    def size(self) -> int:
        return self.slice.stop - self.slice.start


def strain_map(model: HybridModel, stations: tuple[float, ...]) -> tuple[np.ndarray, list[str]]:
    """The linear map (N, n_gauges) from eta to gauge strain [m/m], obtained by evaluating
    ``model.strain`` on the N unit elastic states (strain is linear in eta), and gauge labels.
    Order: appendage, station, bending direction (e2, e3)."""
    N = model.n_elastic
    X = np.zeros((N, model.nx))
    X[:, model.sl_eta] = np.eye(N)
    cols, labels = [], []
    names = appendage_names(model.spacecraft)
    for k, app in enumerate(model.spacecraft.appendages):
        s = [f * app.length for f in stations]
        cols.append(model.strain(X, k, s).reshape(N, -1))
        labels += [gauge_label(names[k], f, d) for f in stations for d in BENDING_DIRECTIONS]
    return np.concatenate(cols, axis=1), labels


class ObservationLayout:
    """Channel table of an observation vector; also builds the observation space bounds."""

    def __init__(self, cfg: SensorConfig, model: HybridModel) -> None:
        self.cfg = cfg
        noise = cfg.noise
        _, gauge_labels = strain_map(model, cfg.strain_stations)
        self.n_strain = len(gauge_labels)
        specs = []
        for name in cfg.sensors:
            if name == "gyro":
                specs.append((name, 3, "rad/s", cfg.rate_scale, cfg.gyro_noise_std,
                              ("omega_x", "omega_y", "omega_z"),
                              "gyro rate: omega + bias (random walk) + white noise, body axes"))
            elif name == "attitude":
                specs.append((name, 3, "rad", cfg.attitude_scale, cfg.attitude_noise_std,
                              ("e_x", "e_y", "e_z"),
                              "star tracker attitude error: rotvec(q_target* ⊗ q) + noise"))
            elif name == "strain":
                specs.append((name, self.n_strain, "m/m", cfg.strain_scale, cfg.strain_noise_std,
                              tuple(gauge_labels), "gauge surface strain + white noise"))
            elif name == "previous_action":
                specs.append((name, 3, "-", 1.0, 0.0, ("a_x", "a_y", "a_z"),
                              "previous clipped action"))
        if cfg.include_true_state:
            n = model.n_lin
            labels = (["R_x", "R_y", "R_z", "e_x", "e_y", "e_z", "V_x", "V_y", "V_z",
                       "omega_x", "omega_y", "omega_z"]
                      + [f"eta[{i}]" for i in range(model.n_elastic)]
                      + [f"eta_dot[{i}]" for i in range(model.n_elastic)])
            specs.append(("true_state", n, "SI", 1.0, 0.0, tuple(labels),
                          "true state in the model.linearize layout, unscaled, noise-free"))
        self.channels: dict[str, Channel] = {}
        o = 0
        for name, n, unit, scale, std, labels, desc in specs:
            self.channels[name] = Channel(
                name, slice(o, o + n), unit, np.full(n, float(scale)),
                np.full(n, float(std) if noise else 0.0), labels, desc)
            o += n
        self.size = o
        high = np.full(o, cfg.obs_clip, dtype=np.float32)
        if "true_state" in self.channels:
            high[self.channels["true_state"].slice] = 1e6
        self.high = high

    def __getitem__(self, name: str) -> Channel:
        return self.channels[name]

    def __contains__(self, name: str) -> bool:
        return name in self.channels

    def as_dict(self) -> dict[str, dict]:
        """{name: {"slice", "unit", "scale", "noise_std", "labels", "description"}}."""
        return {c.name: {"slice": c.slice, "unit": c.unit, "scale": c.scale,
                         "noise_std": c.noise_std, "labels": c.labels,
                         "description": c.description} for c in self.channels.values()}

    def describe(self) -> str:
        """The observation structure table (name, slice, unit, scale, noise) as text."""
        rows = [f"{'name':<16} {'slice':<10} {'unit':<6} {'scale':<10} {'noise std':<10} "
                "description"]
        for c in self.channels.values():
            rows.append(f"{c.name:<16} {c.slice.start:>3}:{c.slice.stop:<6} {c.unit:<6} "
                        f"{c.scale[0]:<10.3g} {c.noise_std[0]:<10.3g} {c.description}")
        return "\n".join(rows)
