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
``previous_action``            3 (n_w,    none    last clipped action (one per wheel with
                               n_t)               reaction wheels, per thruster with thrusters)
``wheel_speed`` (wheels only)  n_w        rad/s   tachometer: h_i / I_i - a_i . omega (Eq. W1)
                                                  + white noise
``true_state`` (optional)      12+2N      SI      [R, e, V, omega, eta, eta_dot] (the
                                                  ``model.linearize`` layout), unscaled
=============================  =========  ======  =============================================

:meth:`ObservationLayout.describe` prints this table for a concrete configuration (slices and
scales), and the envs expose it as ``observation_layout()``.

The functions under "the sensor model" below are these formulas in numpy, channel by channel.
The env's step does not call them: it runs the compiled kernel
:func:`flexsat_gym.envs.step_kernels.sense` (also inside ``post_step``), and
``tests/test_envs_reward_oracle.py`` checks that kernel against them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat_gym.dynamics import HybridModel
from flexsat_gym.dynamics.rotations import quat_multiply, quat_to_rotvec
from flexsat_gym.envs.naming import BENDING_DIRECTIONS, appendage_names, gauge_label

from .config import SensorConfig

__all__ = ["Channel", "ObservationLayout", "strain_map", "SensorInputs", "attitude_error",
           "gauge_strain", "gyro_reading", "star_tracker_reading", "strain_gauge_reading",
           "tachometer_reading", "true_state_reading", "sensors_reference", "TRUE_STATE_CLIP"]

#: bound of the unscaled ``true_state`` channel (its entries are clipped to +-1e6, SI units)
TRUE_STATE_CLIP = 1e6
_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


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
                labels = tuple(f"a_{a.name}" for a in model.spacecraft.wheels or model.spacecraft.thrusters) \
                    or ("a_x", "a_y", "a_z")
                specs.append((name, len(labels), "-", 1.0, 0.0, labels,
                              "previous clipped action"))
        if model.n_wheels:
            specs.append(("wheel_speed", model.n_wheels, "rad/s", cfg.wheel_speed_scale,
                          cfg.wheel_speed_noise_std,
                          tuple(f"Omega_{w.name}" for w in model.spacecraft.wheels),
                          "tachometer: wheel speed relative to the hub + white noise"))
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


# --------------------------------------------------------------------------- the sensor model
@dataclass(frozen=True)
class SensorInputs:
    """What the sensors read, for a batch of ``B`` envs on one model.

    x: true states (B, nx) (layout: :mod:`flexsat_gym.dynamics.model`); q_target: target
    attitudes (B, 4), scalar first; gyro_bias: the gyro bias before this measurement (B, 3)
    [rad/s]; prev_action: the last clipped action (B, 3); noise: standard-normal samples per
    noise source, ``"gyro"`` (B, 3), ``"bias"`` (B, 3, the bias random walk), ``"attitude"``
    (B, 3), ``"strain"`` (B, n_gauges), ``"wheel_speed"`` (B, n_wheels, the tachometer): a
    source that is absent adds no noise (the env draws a source only when ``sensors.noise`` is
    on and its channel is observed)."""

    x: np.ndarray
    q_target: np.ndarray
    gyro_bias: np.ndarray
    prev_action: np.ndarray
    noise: dict


def attitude_error(q_target: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The attitude error [rad] (B, 3): the rotation vector of ``q_target* ⊗ q`` (body axes, the
    short way round)."""
    return quat_to_rotvec(quat_multiply(q_target * _CONJ, q))


def gauge_strain(smap: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """True surface strain [m/m] (B, n_gauges) at the gauges: ``eta @ smap`` (:func:`strain_map`),
    strain being linear in the modal amplitudes ``eta`` (B, N)."""
    return eta @ smap


def gyro_reading(cfg: SensorConfig, dt: float, omega: np.ndarray, bias: np.ndarray,
                 noise: dict) -> tuple[np.ndarray, np.ndarray]:
    """The gyro's rate [rad/s] (B, 3) and its new bias [rad/s]: with noise, the bias first takes
    a random-walk step ``gyro_bias_walk sqrt(dt) n_b`` [rad/s/sqrt(s) * sqrt(s)], then the
    reading is ``omega + bias + gyro_noise_std n_g``; without noise it is ``omega``."""
    if "bias" not in noise:
        return omega, bias
    bias = bias + cfg.gyro_bias_walk * np.sqrt(dt) * noise["bias"]
    return omega + bias + cfg.gyro_noise_std * noise["gyro"], bias


def star_tracker_reading(cfg: SensorConfig, err: np.ndarray, noise: dict) -> np.ndarray:
    """The star tracker's attitude error [rad] (B, 3): ``e + attitude_noise_std n_a``."""
    return err + cfg.attitude_noise_std * noise["attitude"] if "attitude" in noise else err


def strain_gauge_reading(cfg: SensorConfig, strain: np.ndarray, noise: dict) -> np.ndarray:
    """The gauges' strain [m/m] (B, n_gauges): ``eps + strain_noise_std n_s``."""
    return strain + cfg.strain_noise_std * noise["strain"] if "strain" in noise else strain


def tachometer_reading(cfg: SensorConfig, model: HybridModel, x: np.ndarray, noise: dict) -> np.ndarray:
    """The tachometers' rotor speeds [rad/s] (B, n_wheels): Eq. (W1)
    ``Omega_i = h_i / I_i - a_i . omega`` (:meth:`HybridModel.wheel_speeds`) plus
    ``wheel_speed_noise_std n_w``."""
    om = model.wheel_speeds(x)
    return om + cfg.wheel_speed_noise_std * noise["wheel_speed"] if "wheel_speed" in noise else om


def true_state_reading(model: HybridModel, x: np.ndarray, err: np.ndarray) -> np.ndarray:
    """The ``true_state`` channel (B, 12 + 2N): ``[R, e, V, omega, eta, eta_dot]`` (SI units,
    the ``model.linearize`` layout), clipped to +-:data:`TRUE_STATE_CLIP`."""
    ts = np.concatenate([x[:, model.sl_R], err, x[:, model.sl_V], x[:, model.sl_omega],
                         x[:, model.sl_eta], x[:, model.sl_eta_dot]], axis=1)
    return np.clip(ts, -TRUE_STATE_CLIP, TRUE_STATE_CLIP)


def sensors_reference(layout: ObservationLayout, model: HybridModel, dt: float,
                      s: SensorInputs) -> dict[str, np.ndarray]:
    """The sensors by the formulas above (a test oracle of the compiled kernel): ``obs`` (B,
    size) float32, each channel ``reading / scale`` clipped to +-obs_clip (``previous_action``
    unscaled, ``true_state`` by :func:`true_state_reading`); the true ``attitude_error`` (B, 3)
    [rad], ``strain`` (B, n_gauges) [m/m], ``elastic_energy`` (B,) [J]
    (:meth:`HybridModel.modal_energy`) and the new ``gyro_bias`` (B, 3) [rad/s]."""
    cfg = layout.cfg
    x, eta = s.x, s.x[:, model.sl_eta]
    err = attitude_error(s.q_target, x[:, model.sl_att])
    strain = gauge_strain(strain_map(model, cfg.strain_stations)[0], eta)
    bias = s.gyro_bias
    obs = np.zeros((len(x), layout.size))
    if "gyro" in layout:
        rate, bias = gyro_reading(cfg, dt, x[:, model.sl_omega], bias, s.noise)
        obs[:, layout["gyro"].slice] = rate / cfg.rate_scale
    if "attitude" in layout:
        obs[:, layout["attitude"].slice] = star_tracker_reading(cfg, err, s.noise) / cfg.attitude_scale
    if "strain" in layout:
        obs[:, layout["strain"].slice] = strain_gauge_reading(cfg, strain, s.noise) / cfg.strain_scale
    if "previous_action" in layout:
        obs[:, layout["previous_action"].slice] = s.prev_action
    if "wheel_speed" in layout:
        obs[:, layout["wheel_speed"].slice] = tachometer_reading(cfg, model, x, s.noise) / cfg.wheel_speed_scale
    obs = np.clip(obs, -cfg.obs_clip, cfg.obs_clip)
    if "true_state" in layout:
        obs[:, layout["true_state"].slice] = true_state_reading(model, x, err)
    return {"obs": obs.astype(np.float32), "attitude_error": err, "strain": strain,
            "elastic_energy": model.modal_energy(eta, x[:, model.sl_eta_dot]), "gyro_bias": bias}
