"""Validated configuration of the FlexSat environments.

Every setting of an environment lives in one of the frozen dataclasses below; together they form
an :class:`EnvConfig`.  The defaults are Python defaults (an installed wheel needs no file); the
spacecraft and env presets ship as package data (``flexsat_gym/configs/spacecraft/`` and
``flexsat_gym/configs/env/``, the checkout's ``configs/``).

Sources, merged in this order (later wins, nested mappings merged key by key):

1. the task's defaults (:func:`default_config`);
2. ``config=``: an :class:`EnvConfig`, a mapping, a preset name (``"slew_randomized"``) or a
   YAML path;
3. keyword arguments of ``gym.make(...)``: one per section (``spacecraft=``, ``task=``,
   ``sensors=``, ``actuator=``, ``reward=``, ``randomization=``) plus ``dt=`` and
   ``geometric_stiffening=``.  ``spacecraft`` may also be a preset name or a YAML path.

A bad value raises :class:`ConfigError` (a ``ValueError``) naming the field, what was expected
and what was found, plus the file and line when it came from YAML::

    actuator.max_torque: expected a positive finite number [N m], found -1.0 (slew.yaml:7)

Unknown keys are rejected the same way (with the list of known ones).  YAML is read with
``yaml.safe_load`` after the checks of :func:`flexsat_gym.util.yaml_io.load` (size, alias expansion,
duplicate keys); line numbers come from ``yaml.compose`` of the same text.
"""

from __future__ import annotations

import copy
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from typing import Any, get_args, get_origin, get_type_hints

import numpy as np

from flexsat_gym.dynamics import (
    Appendage,
    Hub,
    Spacecraft,
    check_elastic_coordinates,
    default_spacecraft,
    rcs_thrusters,
)
from flexsat_gym.util.resources import shipped_config
from flexsat_gym.util.yaml_io import ConfigFileError, YamlError, line_of, read_text
from flexsat_gym.util.yaml_io import load as load_yaml

__all__ = [
    "ConfigError", "HubConfig", "AppendageConfig", "SpacecraftConfig", "VibrationTaskConfig",
    "SlewTaskConfig", "DisturbanceTaskConfig", "SensorConfig", "ActuatorConfig", "RewardConfig",
    "RandomizationConfig", "EnvConfig", "TASKS", "ACTUATOR_KINDS", "load_config", "default_config",
    "load_spacecraft", "spacecraft_presets", "env_presets", "preset_dir", "read_yaml",
]

TASKS = ("vibration", "slew", "disturbance")


class ConfigError(ValueError):
    """A configuration value is invalid: names the field, the expectation and the value found."""


class _FieldError(ValueError):
    """Raised inside ``__post_init__`` with a field name relative to its dataclass."""

    def __init__(self, name: str, expected: str, found: Any, message: str | None = None) -> None:
        super().__init__(f"{name}: " + (message or f"expected {expected}, found {found!r}"))
        self.field = name


# --------------------------------------------------------------------------- validators
def _num(name, v, unit, lo=None, hi=None, lo_open=False, integer=False) -> float | int:
    kind = "an integer" if integer else "a finite number"
    rng = ""
    if lo is not None:
        rng += f" {'>' if lo_open else '>='} {lo}"
    if hi is not None:
        rng += f"{' and' if rng else ''} <= {hi}"
    exp = f"{kind}{rng} [{unit}]"
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise _FieldError(name, exp, v)
    if integer and not float(v).is_integer():
        raise _FieldError(name, exp, v)
    f = float(v)
    if not math.isfinite(f) or (lo is not None and (f <= lo if lo_open else f < lo)) or (
            hi is not None and f > hi):
        raise _FieldError(name, exp, v)
    return int(f) if integer else f


def _pos(name, v, unit):
    return _num(name, v, unit, lo=0.0, lo_open=True)


def _nonneg(name, v, unit):
    return _num(name, v, unit, lo=0.0)


def _range(name, v, unit, lo=None, hi=None) -> tuple[float, float]:
    exp = f"a pair [low, high] with low <= high [{unit}]"
    if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) != 2:
        raise _FieldError(name, exp, v)
    a = _num(f"{name}[0]", v[0], unit, lo=lo, hi=hi)
    b = _num(f"{name}[1]", v[1], unit, lo=lo, hi=hi)
    if a > b:
        raise _FieldError(name, exp, v)
    return (a, b)


def _vec(name, v, unit, n=3) -> tuple[float, ...]:
    exp = f"{n} finite numbers [{unit}]"
    if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) != n:
        raise _FieldError(name, exp, v)
    return tuple(_num(f"{name}[{i}]", x, unit) for i, x in enumerate(v))


def _bool(name, v) -> bool:
    if not isinstance(v, (bool, np.bool_)):
        raise _FieldError(name, "true or false", v)
    return bool(v)


def _choice(name, v, options) -> str:
    if not isinstance(v, str) or v not in options:
        raise _FieldError(name, "one of " + ", ".join(repr(o) for o in options), v)
    return v


def _set(obj, name, value) -> None:
    object.__setattr__(obj, name, value)


# --------------------------------------------------------------------------- spacecraft
# The configuration form of the spacecraft: the YAML keys are the fields of the dynamics'
# Hub / Appendage / Spacecraft (uniform beams only), and the defaults are the values of the
# dynamics' default spacecraft (:func:`flexsat_gym.dynamics.default_spacecraft`), the one
# place they are written; configs/spacecraft/default.yaml is checked against it by the tests.
_DEFAULT_CRAFT = default_spacecraft()
_DEFAULT_HUB, _DEFAULT_WING = _DEFAULT_CRAFT.hub, _DEFAULT_CRAFT.appendages[0]


def _floats(a) -> tuple:
    return tuple(float(v) for v in np.asarray(a).reshape(-1))


@dataclass(frozen=True)
class HubConfig:
    """Rigid hub.  ``inertia``: 3 principal values or a 3x3 matrix about O, body axes [kg m²]."""

    mass: float = _DEFAULT_HUB.mass                                  # [kg]
    inertia: Any = _floats(np.diag(_DEFAULT_HUB.inertia))            # [kg m²]
    radius: float = _DEFAULT_HUB.radius                              # [m]

    def __post_init__(self) -> None:
        _set(self, "mass", _pos("mass", self.mass, "kg"))
        _set(self, "radius", _nonneg("radius", self.radius, "m"))
        J = self.inertia
        try:
            a = np.asarray(J, dtype=float)
        except (TypeError, ValueError):
            raise _FieldError("inertia", "3 numbers or a 3x3 matrix [kg m²]", J) from None
        if a.shape not in ((3,), (3, 3)):
            raise _FieldError("inertia", "3 numbers or a 3x3 matrix [kg m²]", J)
        _set(self, "inertia", tuple(a.tolist()) if a.ndim == 1 else tuple(map(tuple, a.tolist())))
        try:
            self.to_hub()
        except ValueError as exc:   # not positive definite, or not a real body's (triangle)
            raise _FieldError("inertia", "", J, message=str(exc).split(": ", 1)[-1]) from exc

    @classmethod
    def from_hub(cls, hub: Hub) -> HubConfig:
        """The configuration of a dynamics :class:`Hub` (``inertia`` as 3 principal values when
        the matrix is diagonal, as the presets write it)."""
        J = np.asarray(hub.inertia)
        inertia = _floats(np.diag(J)) if np.array_equal(J, np.diag(np.diag(J))) else \
            tuple(map(tuple, J.tolist()))
        return cls(mass=hub.mass, inertia=inertia, radius=hub.radius)

    def to_hub(self, inertia_scale: float = 1.0) -> Hub:
        return Hub(mass=self.mass, inertia=np.asarray(self.inertia, float) * inertia_scale,
                   radius=self.radius)


@dataclass(frozen=True)
class AppendageConfig:
    """A uniform Euler–Bernoulli cantilever appendage (see :class:`flexsat_gym.dynamics.Appendage`).

    ``bending_stiffness``: EI [N m²], one number (both directions) or ``[EI2, EI3]``."""

    length: float = _DEFAULT_WING.length                              # [m]
    mass_per_length: float = _DEFAULT_WING.mass_per_length            # [kg/m]
    bending_stiffness: Any = _DEFAULT_WING.bending_stiffness[0]       # [N m²], both directions
    root: tuple = _floats(_DEFAULT_WING.root)                         # [m], body axes
    axis: tuple = _floats(_DEFAULT_WING.axis)                         # [-]
    bending_axis: tuple = _floats(_DEFAULT_WING.bending_axis)         # [-]
    n_modes: int = _DEFAULT_WING.n_modes                 # assumed modes per bending direction
    damping_ratio: float = _DEFAULT_WING.damping_ratio                # [-]
    tip_mass: float = _DEFAULT_WING.tip_mass                          # [kg]
    neutral_axis_distance: tuple = _DEFAULT_WING.neutral_axis_distance   # [m] (c2, c3), -c u''
    name: str = Appendage.name                                        # the dynamics' default

    def __post_init__(self) -> None:
        _set(self, "length", _pos("length", self.length, "m"))
        _set(self, "mass_per_length", _pos("mass_per_length", self.mass_per_length, "kg/m"))
        bs = self.bending_stiffness
        if isinstance(bs, (int, float)) and not isinstance(bs, bool):
            bs = (bs, bs)
        if isinstance(bs, (str, bytes)) or not isinstance(bs, Sequence) or len(bs) != 2:
            raise _FieldError("bending_stiffness", "a number or a pair [EI2, EI3] [N m²]", bs)
        _set(self, "bending_stiffness",
             tuple(_pos(f"bending_stiffness[{i}]", b, "N m²") for i, b in enumerate(bs)))
        for nm, unit in (("root", "m"), ("axis", "-"), ("bending_axis", "-")):
            _set(self, nm, _vec(nm, getattr(self, nm), unit))
        _set(self, "n_modes", _num("n_modes", self.n_modes, "-", lo=1, hi=12, integer=True))
        _set(self, "damping_ratio", _num("damping_ratio", self.damping_ratio, "-", lo=0.0, hi=0.99))
        _set(self, "tip_mass", _nonneg("tip_mass", self.tip_mass, "kg"))
        _set(self, "neutral_axis_distance", tuple(
            _nonneg(f"neutral_axis_distance[{i}]", c, "m")
            for i, c in enumerate(_vec("neutral_axis_distance", self.neutral_axis_distance, "m",
                                       n=2))))
        if not isinstance(self.name, str):
            raise _FieldError("name", "a string", self.name)
        try:
            self.to_appendage()
        except ValueError as exc:   # geometry (e.g. bending_axis not orthogonal to axis)
            msg = str(exc)
            fld = msg.split(":", 1)[0].split(".")[-1] if ":" in msg else "axis"
            raise _FieldError(fld, "", None, message=msg.split(": ", 1)[-1]) from exc

    @classmethod
    def from_appendage(cls, a: Appendage) -> AppendageConfig:
        """The configuration of a uniform dynamics :class:`Appendage` (a configuration holds
        numbers, not profile callables)."""
        if not a.is_uniform:
            raise ValueError(f"AppendageConfig: {a.name!r} is not a uniform beam (profiles are "
                             f"callables); a configuration holds numbers only")
        return cls(length=a.length, mass_per_length=a.mass_per_length,
                   bending_stiffness=tuple(a.bending_stiffness), root=_floats(a.root),
                   axis=_floats(a.axis), bending_axis=_floats(a.bending_axis), n_modes=a.n_modes,
                   damping_ratio=a.damping_ratio, tip_mass=a.tip_mass,
                   neutral_axis_distance=a.neutral_axis_distance, name=a.name)

    def to_appendage(self, stiffness_scale: float = 1.0, mass_scale: float = 1.0,
                     damping_ratio: float | None = None) -> Appendage:
        return Appendage(
            length=self.length, mass_per_length=self.mass_per_length * mass_scale,
            bending_stiffness=tuple(b * stiffness_scale for b in self.bending_stiffness),
            root=self.root, axis=self.axis, bending_axis=self.bending_axis, n_modes=self.n_modes,
            damping_ratio=self.damping_ratio if damping_ratio is None else damping_ratio,
            tip_mass=self.tip_mass, neutral_axis_distance=self.neutral_axis_distance,
            name=self.name)


@dataclass(frozen=True)
class SpacecraftConfig:
    """Hub plus appendages.  Default: the ``default`` preset (400 kg hub, two Kane-beam wings)."""

    name: str = _DEFAULT_CRAFT.name
    hub: HubConfig = field(default_factory=HubConfig)
    appendages: tuple[AppendageConfig, ...] = tuple(
        AppendageConfig.from_appendage(a) for a in _DEFAULT_CRAFT.appendages)

    def __post_init__(self) -> None:
        if not isinstance(self.hub, HubConfig):
            raise _FieldError("hub", "a HubConfig or mapping", self.hub)
        apps = tuple(self.appendages)
        if not apps:
            raise _FieldError("appendages", "at least one appendage", self.appendages)
        for i, a in enumerate(apps):
            if not isinstance(a, AppendageConfig):
                raise _FieldError(f"appendages[{i}]", "an AppendageConfig or mapping", a)
        try:   # before any model is built: that cost grows with the cube of this total
            check_elastic_coordinates("appendages", (a.n_modes for a in apps))
        except ValueError as exc:
            raise _FieldError("appendages", "", None, message=str(exc).split(": ", 1)[1]) from None
        _set(self, "appendages", apps)

    @classmethod
    def from_spacecraft(cls, craft: Spacecraft) -> SpacecraftConfig:
        """The configuration of a dynamics :class:`Spacecraft` of uniform beams."""
        return cls(name=craft.name, hub=HubConfig.from_hub(craft.hub),
                   appendages=tuple(AppendageConfig.from_appendage(a) for a in craft.appendages))

    def to_spacecraft(self, stiffness_scale: float = 1.0, mass_scale: float = 1.0,
                      inertia_scale: float = 1.0, damping_ratio: float | None = None,
                      wheels: tuple = (), thrusters: bool = False) -> Spacecraft:
        """The physical description, with optional domain-randomisation factors applied, the
        reaction ``wheels`` (:class:`flexsat_gym.dynamics.ReactionWheel`) added and, with
        ``thrusters``, the reaction-control set :func:`flexsat_gym.dynamics.rcs_thrusters` for
        this hub and these appendages."""
        hub = self.hub.to_hub(inertia_scale)
        apps = [a.to_appendage(stiffness_scale, mass_scale, damping_ratio) for a in self.appendages]
        return Spacecraft(hub=hub, appendages=apps, name=self.name, wheels=tuple(wheels),
                          thrusters=rcs_thrusters(hub.radius, apps) if thrusters else ())


# --------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class VibrationTaskConfig:
    """Appendages start excited, hub at the target attitude: damp the vibration, hold pointing.

    The elastic state is a random combination of the states left by hub-torque bursts (as
    after a thruster firing: every torque-excitable mode gets a random amplitude and phase;
    see :class:`flexsat_gym.envs.tasks.VibrationTask`), scaled so that its elastic energy
    (modal kinetic + strain, [J]) is uniform in ``initial_elastic_energy``; the hub velocity
    and rate then make the total linear and angular momentum zero (the spacecraft as a whole
    at rest), plus N(0, initial_rate_std²) per axis on the rate."""

    kind: str = "vibration"
    initial_elastic_energy: tuple = (0.005, 0.05)      # [J]
    initial_rate_std: float = 0.0                     # [rad/s] per axis, hub rate at start

    def __post_init__(self) -> None:
        _set(self, "initial_elastic_energy",
             _range("initial_elastic_energy", self.initial_elastic_energy, "J", lo=0.0))
        _set(self, "initial_rate_std", _nonneg("initial_rate_std", self.initial_rate_std, "rad/s"))


@dataclass(frozen=True)
class SlewTaskConfig:
    """Rest-to-rest reorientation to a target ``angle`` about ``axis`` from the identity.

    ``axis``: ``"x"``, ``"y"``, ``"z"`` (body axes), ``"random"`` (uniform on the sphere) or 3
    numbers; the angle is uniform in ``angle_range_deg`` with a random sign."""

    kind: str = "slew"
    angle_range_deg: tuple = (2.0, 10.0)              # [deg]
    axis: Any = "z"
    #: the reaction wheels' speeds relative to the hub at the start [rad/s], one per wheel
    #: (empty: at rest); only with ``actuator.kind: reaction_wheels``
    initial_wheel_speed: tuple = ()

    def __post_init__(self) -> None:
        ws = self.initial_wheel_speed
        if isinstance(ws, (str, bytes)) or not isinstance(ws, Sequence):
            raise _FieldError("initial_wheel_speed", "a list of wheel speeds [rad/s]", ws)
        _set(self, "initial_wheel_speed", tuple(
            _num(f"initial_wheel_speed[{i}]", v, "rad/s") for i, v in enumerate(ws)))
        _set(self, "angle_range_deg",
             _range("angle_range_deg", self.angle_range_deg, "deg", lo=0.0, hi=180.0))
        ax = self.axis
        if isinstance(ax, str):
            _choice("axis", ax, ("x", "y", "z", "random"))
        else:
            v = _vec("axis", ax, "-")
            if np.linalg.norm(v) < 1e-12:
                raise _FieldError("axis", "a non-zero direction", ax)
            _set(self, "axis", tuple((np.asarray(v) / np.linalg.norm(v)).tolist()))


@dataclass(frozen=True)
class DisturbanceTaskConfig:
    """Hold the target attitude against disturbance torques (body axes):

    ``tau_d = bias + noise + impulses``: ``bias`` ~ N(0, bias_torque_std²) per axis, constant per
    episode; ``noise`` ~ N(0, noise_torque_std²) per axis, new every step; impulses arrive with
    ``impulse_rate`` [1/s] (probability rate*dt per step), uniform magnitude in
    ``impulse_range`` [N m s] along a random direction, delivered within one step."""

    kind: str = "disturbance"
    bias_torque_std: float = 0.05                      # [N m]
    noise_torque_std: float = 0.05                     # [N m]
    impulse_rate: float = 0.1                          # [1/s]
    impulse_range: tuple = (0.05, 0.3)                 # [N m s]

    def __post_init__(self) -> None:
        _set(self, "bias_torque_std", _nonneg("bias_torque_std", self.bias_torque_std, "N m"))
        _set(self, "noise_torque_std", _nonneg("noise_torque_std", self.noise_torque_std, "N m"))
        _set(self, "impulse_rate", _nonneg("impulse_rate", self.impulse_rate, "1/s"))
        _set(self, "impulse_range", _range("impulse_range", self.impulse_range, "N m s", lo=0.0))


_TASK_CLASSES = {"vibration": VibrationTaskConfig, "slew": SlewTaskConfig,
                 "disturbance": DisturbanceTaskConfig}
TaskConfig = VibrationTaskConfig | SlewTaskConfig | DisturbanceTaskConfig

SENSORS = ("gyro", "attitude", "strain", "previous_action")
#: ``actuator.kind`` values
ACTUATOR_KINDS = ("torque", "reaction_wheels", "thrusters")
#: ``actuator.command`` values (thrusters): on/off per step, or a duty cycle per step
THRUSTER_COMMANDS = ("on_off", "duty_cycle")


# --------------------------------------------------------------------------- sensors
@dataclass(frozen=True)
class SensorConfig:
    """What the agent observes, with noise and scaling (``obs = value / scale``, clipped).

    * ``gyro``: ``omega + bias + noise`` [rad/s]; bias drawn N(0, gyro_bias_std²) at reset and
      random-walking with ``gyro_bias_walk`` [rad/s/sqrt(s)].
    * ``attitude``: star-tracker attitude error w.r.t. the target (rotation vector of
      ``q_target* ⊗ q``, body axes, [rad]) plus noise.
    * ``strain``: surface strain [m/m] at ``strain_stations`` (fractions of each appendage's
      length, 0 = root) on every appendage, both bending directions, plus noise.
    * ``previous_action``: the last (clipped) action [-].
    * ``wheel_speed`` (present whenever ``actuator.kind`` is ``"reaction_wheels"``, after the
      channels above): tachometer rotor speeds relative to the hub [rad/s] plus white noise of
      ``wheel_speed_noise_std``, scaled by ``wheel_speed_scale``.
    * ``include_true_state``: append the true linearisation state
      ``[R, e, V, omega, eta, eta_dot]`` (the layout of ``model.linearize``; unscaled SI) for
      full-state control.  Off by default.
    """

    sensors: tuple = SENSORS
    noise: bool = True
    gyro_noise_std: float = 2e-5          # [rad/s] white noise per sample
    gyro_bias_std: float = 2e-5           # [rad/s] initial bias
    gyro_bias_walk: float = 1e-6          # [rad/s/sqrt(s)]
    attitude_noise_std: float = 5e-5      # [rad] (about 10 arcsec)
    strain_noise_std: float = 2e-8        # [m/m] (0.02 microstrain)
    strain_stations: tuple = (0.0, 0.5)   # [-] fraction of the appendage length
    rate_scale: float = 0.02              # [rad/s]
    attitude_scale: float = 0.1           # [rad]
    strain_scale: float = 1e-5            # [m/m] (10 microstrain)
    obs_clip: float = 100.0               # [-] scaled observations are clipped to +-obs_clip
    include_true_state: bool = False
    wheel_speed_noise_std: float = 0.1    # [rad/s] tachometer white noise (reaction wheels)
    wheel_speed_scale: float = 628.3      # [rad/s] (6000 rpm, the default wheels' limit)

    def __post_init__(self) -> None:
        s = self.sensors
        if isinstance(s, str) or not isinstance(s, Sequence):
            raise _FieldError("sensors", "a list drawn from " + ", ".join(SENSORS), s)
        for i, nm in enumerate(s):
            _choice(f"sensors[{i}]", nm, SENSORS)
        if len(set(s)) != len(s):
            raise _FieldError("sensors", "a list without repetitions", s)
        if not s and not self.include_true_state:
            raise _FieldError("sensors", "at least one sensor (or include_true_state)", s)
        _set(self, "sensors", tuple(s))
        _set(self, "noise", _bool("noise", self.noise))
        _set(self, "include_true_state", _bool("include_true_state", self.include_true_state))
        for nm, unit in (("gyro_noise_std", "rad/s"), ("gyro_bias_std", "rad/s"),
                         ("gyro_bias_walk", "rad/s/sqrt(s)"), ("attitude_noise_std", "rad"),
                         ("strain_noise_std", "m/m"), ("wheel_speed_noise_std", "rad/s")):
            _set(self, nm, _nonneg(nm, getattr(self, nm), unit))
        for nm, unit in (("rate_scale", "rad/s"), ("attitude_scale", "rad"),
                         ("strain_scale", "m/m"), ("obs_clip", "-"),
                         ("wheel_speed_scale", "rad/s")):
            _set(self, nm, _pos(nm, getattr(self, nm), unit))
        st = self.strain_stations
        if isinstance(st, (str, bytes)) or not isinstance(st, Sequence) or len(st) == 0:
            raise _FieldError("strain_stations", "a non-empty list of fractions in [0, 1]", st)
        _set(self, "strain_stations", tuple(
            _num(f"strain_stations[{i}]", v, "-", lo=0.0, hi=1.0) for i, v in enumerate(st)))


# --------------------------------------------------------------------------- actuator
@dataclass(frozen=True)
class ActuatorConfig:
    """The actuator (``kind``): body-axis hub torque by default, ``action in [-1, 1]³`` (clipped)
    times ``max_torque`` is the command (with reaction wheels: one entry per wheel, times the
    wheel's torque limit);
    then, in this order: ``delay_steps`` pure delay, first-order lag with ``lag_time_constant``
    (0 = none), ``rate_limit`` [N m/s] (``null`` = none), saturation at ``saturation`` [N m]
    (``null`` = ``max_torque``).  The result is held constant over the control step."""

    max_torque: Any = 1.0                 # [N m], one number or 3 per-axis values
    lag_time_constant: float = 0.0        # [s]
    rate_limit: float | None = None       # [N m/s]
    delay_steps: int = 0                  # [steps]
    saturation: Any = None                # [N m], number, 3 numbers or None
    #: what the action drives: ``"torque"`` (a body-axis hub torque, the default),
    #: ``"reaction_wheels"`` (the motor torque commands of the dynamics' four-wheel pyramid,
    #: :func:`flexsat_gym.dynamics.pyramid_wheels`, added to the spacecraft: the action has one
    #: entry per wheel, scaled by the wheels' torque limit, and the same delay, lag and rate
    #: limit apply to each wheel's command) or ``"thrusters"`` (the dynamics' reaction-control
    #: set, :func:`flexsat_gym.dynamics.rcs_thrusters`, added to the spacecraft: one entry per
    #: thruster, see ``command``; the delay applies, a lag or rate limit has no meaning for a valve)
    kind: str = "torque"
    #: thrusters only: ``"on_off"`` (``MultiBinary``: a thruster commanded 1 fires for
    #: ``pulse_time`` from the start of the step) or ``"duty_cycle"`` (``Box(0, 1)``: it fires
    #: for the fraction of the step, rounded to ``pulse_resolution`` and at most ``pulse_time``;
    #: an on-time under the thruster's minimum impulse bit is not fired, and counted in
    #: ``info["thruster_dropped"]``)
    command: str = "on_off"
    #: [s] on-time of an "on" command; with duty cycles the longest on-time (None: the whole step)
    pulse_time: float | None = None
    pulse_resolution: float = 0.005       # [s] the valve driver's timing resolution (duty cycles)

    def __post_init__(self) -> None:
        _choice("kind", self.kind, ACTUATOR_KINDS)
        _choice("command", self.command, THRUSTER_COMMANDS)
        _set(self, "max_torque", self._per_axis("max_torque", self.max_torque))
        _set(self, "lag_time_constant", _nonneg("lag_time_constant", self.lag_time_constant, "s"))
        if self.rate_limit is not None:
            _set(self, "rate_limit", _pos("rate_limit", self.rate_limit, "N m/s"))
        _set(self, "delay_steps", _num("delay_steps", self.delay_steps, "steps", lo=0, hi=1000,
                                       integer=True))
        if self.saturation is not None:
            _set(self, "saturation", self._per_axis("saturation", self.saturation))
        if self.pulse_time is not None:
            _set(self, "pulse_time", _pos("pulse_time", self.pulse_time, "s"))
        _set(self, "pulse_resolution", _pos("pulse_resolution", self.pulse_resolution, "s"))
        if self.kind != "torque" and (self.max_torque != (1.0, 1.0, 1.0) or self.saturation is not None):
            name = "saturation" if self.saturation is not None else "max_torque"
            own = "the wheels' own torque limit" if self.kind == "reaction_wheels" else "the thrust"
            raise _FieldError(name, "", getattr(self, name), message=(
                f"with kind {self.kind!r} {own} scales and saturates the action; leave {name} "
                f"at its default, found {getattr(self, name)!r}"))
        self._check_kind_fields()

    def _check_kind_fields(self) -> None:
        """The fields only thrusters read, and the stages a valve has no use for."""
        if self.kind == "thrusters":
            for name, unset in (("lag_time_constant", self.lag_time_constant == 0.0),
                                ("rate_limit", self.rate_limit is None)):
                if not unset:
                    raise _FieldError(name, "", getattr(self, name), message=(
                        f"with kind 'thrusters' the valves are on or off: {name} has no meaning; "
                        f"leave it unset, found {getattr(self, name)!r}"))
            return
        for name, default in (("command", "on_off"), ("pulse_time", None), ("pulse_resolution", 0.005)):
            if getattr(self, name) != default:
                raise _FieldError(name, "", getattr(self, name), message=(
                    f"read only with kind 'thrusters', found {getattr(self, name)!r} "
                    f"with kind {self.kind!r}"))

    @staticmethod
    def _per_axis(name, v) -> tuple[float, float, float]:
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            v = (v, v, v)
        if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) != 3:
            raise _FieldError(name, "a positive number or 3 positive numbers [N m]", v)
        return tuple(_pos(f"{name}[{i}]", x, "N m") for i, x in enumerate(v))


# --------------------------------------------------------------------------- reward
@dataclass(frozen=True)
class RewardConfig:
    """Reward = sum of named terms (all in ``info["reward_terms"]``)::

        pointing    = -pointing_weight * |e| / pointing_scale          e: attitude error [rad]
        vibration   = -vibration_weight * E_el / energy_scale          ("modal_energy", [J])
                    = -vibration_weight * mean(eps²) / strain_scale²   ("strain", gauges, [m/m])
        effort      = -effort_weight * mean((tau / max_torque)²)       tau: applied torque
                      (reaction wheels: the applied wheel commands over the wheels' limit,
                      mean over the wheels; thrusters: each thruster's on-time over the step)
        propellant  = -propellant_weight * m_step / propellant_scale  (thrusters only)
                      m_step: propellant used in the step [kg], sum of thrust / (Isp g0) x on-time
        action_rate = -action_rate_weight * mean((a - a_prev)²)
        settle      = +settle_bonus  while |e| < settle_angle, |omega| < settle_rate and
                      E_el < settle_energy
        termination = -termination_penalty on a terminating step (structural limit, divergence)

    ``max_strain`` [m/m] is the structural allowable: the episode terminates when the true strain
    at any gauge station exceeds it.  Where an agent can reach a termination, keep
    ``termination_penalty`` above the magnitude of the zero-torque return, or ending the episode
    early pays.  With the default actuator no action can reach one on the registered tasks.
    :func:`flexsat_gym.control.design.reachable_response` gives the worst-case strain of any
    admissible torque history (12.3 microstrain on Slew)."""

    pointing_weight: float = 0.1
    pointing_scale: float = 0.0174533          # [rad] (1 deg)
    vibration: str = "modal_energy"
    vibration_weight: float = 0.1
    energy_scale: float = 0.01                 # [J]
    strain_scale: float = 1e-5                 # [m/m]
    effort_weight: float = 0.01
    action_rate_weight: float = 0.0
    settle_bonus: float = 0.0
    settle_angle: float = 0.00174533           # [rad] (0.1 deg)
    settle_rate: float = 1e-3                  # [rad/s]
    settle_energy: float = 1e-4                # [J]
    termination_penalty: float = 100.0
    max_strain: float = 2e-4                   # [m/m] (200 microstrain)
    propellant_weight: float = 0.0             # thrusters only
    propellant_scale: float = 1e-5             # [kg] per step

    def __post_init__(self) -> None:
        _choice("vibration", self.vibration, ("modal_energy", "strain"))
        for nm in ("pointing_weight", "vibration_weight", "effort_weight", "action_rate_weight",
                   "settle_bonus", "termination_penalty", "propellant_weight"):
            _set(self, nm, _nonneg(nm, getattr(self, nm), "-"))
        for nm, unit in (("pointing_scale", "rad"), ("energy_scale", "J"), ("strain_scale", "m/m"),
                         ("settle_angle", "rad"), ("settle_rate", "rad/s"),
                         ("settle_energy", "J"), ("max_strain", "m/m"), ("propellant_scale", "kg")):
            _set(self, nm, _pos(nm, getattr(self, nm), unit))


# --------------------------------------------------------------------------- randomisation
@dataclass(frozen=True)
class RandomizationConfig:
    """Domain randomisation of the physical parameters (off by default, and for evaluation).

    When ``enabled``, ``pool_size`` parameter sets are drawn once from ``pool_seed`` (uniform in
    the ranges: factors on every appendage's EI and rho and on the hub inertia, and the modal
    damping ratio); every reset draws one of them with the env's ``np_random``.  The pool lets
    the vector env step all envs sharing a parameter set with one batched ``model.step``.
    ``reset(options={"physics": {...}})`` sets exact values instead (any subset of the four
    keys; the others stay nominal)."""

    enabled: bool = False
    pool_size: int = 16
    pool_seed: int = 0
    bending_stiffness_scale: tuple = (0.8, 1.2)    # [-]
    mass_per_length_scale: tuple = (0.9, 1.1)      # [-]
    hub_inertia_scale: tuple = (0.9, 1.1)          # [-]
    damping_ratio: tuple = (0.002, 0.01)           # [-]

    def __post_init__(self) -> None:
        _set(self, "enabled", _bool("enabled", self.enabled))
        _set(self, "pool_size", _num("pool_size", self.pool_size, "-", lo=1, hi=4096,
                                     integer=True))
        _set(self, "pool_seed", _num("pool_seed", self.pool_seed, "-", lo=0, integer=True))
        for nm in ("bending_stiffness_scale", "mass_per_length_scale", "hub_inertia_scale"):
            _set(self, nm, _range(nm, getattr(self, nm), "-", lo=SCALE_RANGE[0],
                                  hi=SCALE_RANGE[1]))
        _set(self, "damping_ratio", _range("damping_ratio", self.damping_ratio, "-", lo=0.0,
                                           hi=0.99))


PHYSICS_KEYS = ("bending_stiffness_scale", "mass_per_length_scale", "hub_inertia_scale",
                "damping_ratio")
#: accepted range [-] of the three physics scales (randomisation ranges and
#: ``reset(options={"physics": ...})``): far outside it the beam data overflow
SCALE_RANGE = (1e-3, 1e3)


# --------------------------------------------------------------------------- the whole env
@dataclass(frozen=True)
class EnvConfig:
    """Everything that defines an environment.  ``dt``: control step [s]."""

    task: Any = field(default_factory=VibrationTaskConfig)
    spacecraft: SpacecraftConfig = field(default_factory=SpacecraftConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    actuator: ActuatorConfig = field(default_factory=ActuatorConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    dt: float = 0.05                       # [s]
    geometric_stiffening: bool = True
    #: fixed-step integrator of the physics: "rk4" (ETDRK4, default) or "etd2" (ETD2RK: half the
    #: cost, measured 2.4e-6 rad / 0.13 % tip error on a 20 s slew; see flexsat_gym.dynamics)
    integrator: str = "rk4"

    def __post_init__(self) -> None:
        if not isinstance(self.task, tuple(_TASK_CLASSES.values())):
            raise _FieldError("task", "a task config (kind: " + ", ".join(TASKS) + ")", self.task)
        if getattr(self.task, "initial_wheel_speed", ()) and self.actuator.kind != "reaction_wheels":
            raise _FieldError("task", "", self.task.initial_wheel_speed, message=(
                "initial_wheel_speed needs actuator.kind 'reaction_wheels', found "
                f"{self.actuator.kind!r}"))
        _set(self, "dt", _num("dt", self.dt, "s", lo=0.0, lo_open=True, hi=1.0))
        self._check_thruster_fields()
        _set(self, "geometric_stiffening", _bool("geometric_stiffening",
                                                 self.geometric_stiffening))
        _set(self, "integrator", _choice("integrator", self.integrator, ("rk4", "etd2")))

    def _check_thruster_fields(self) -> None:
        a = self.actuator
        if a.kind == "thrusters" and a.pulse_time is not None and a.pulse_time > self.dt:
            raise _FieldError("actuator", "", a.pulse_time, message=(
                f"pulse_time: expected an on-time within the control step (<= dt = {self.dt} s), "
                f"found {a.pulse_time}"))
        if a.kind != "thrusters" and self.reward.propellant_weight:
            raise _FieldError("reward", "", self.reward.propellant_weight, message=(
                "propellant_weight is read only with actuator.kind 'thrusters', found "
                f"{self.reward.propellant_weight} with kind {a.kind!r}"))

    def to_dict(self) -> dict:
        """Plain-data form (what a YAML file would hold)."""
        return _plain(asdict(self))


def _plain(v):
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (tuple, list)):
        return [_plain(x) for x in v]
    return v


# --------------------------------------------------------------------------- building
class _Where:
    """Maps key paths to 'file:line' for error messages (from yaml.compose)."""

    def __init__(self, source: str | None = None, lines: dict | None = None) -> None:
        self.source, self.lines = source, lines or {}

    def __call__(self, path: tuple) -> str:
        if self.source is None:
            return ""
        line = line_of(self.lines, path)
        return f" ({self.source}:{line})" if line else f" ({self.source})"


def _dotted(path: tuple) -> str:
    s = ""
    for p in path:
        s += f"[{p}]" if isinstance(p, int) else (f".{p}" if s else str(p))
    return s


def _build(cls, data, path: tuple, where: _Where):
    """Build dataclass ``cls`` from a mapping, rejecting unknown keys, recursing into sections."""
    if isinstance(data, cls):
        return data
    if not isinstance(data, Mapping):
        raise ConfigError(f"{_dotted(path) or cls.__name__}: expected a mapping of "
                          f"{cls.__name__} settings, found {data!r}{where(path)}")
    names = [f.name for f in fields(cls)]
    hints = get_type_hints(cls)
    kwargs = {}
    for k, v in data.items():
        if k not in names:
            raise ConfigError(f"{_dotted(path + (k,))}: unknown key; expected one of "
                              f"{', '.join(names)}{where(path + (k,))}")
        t = hints[k]
        if is_dataclass(t) and isinstance(t, type):
            v = _build(t, v, path + (k,), where)
        elif get_origin(t) is tuple and get_args(t) and is_dataclass(get_args(t)[0]):
            sub = get_args(t)[0]
            if isinstance(v, (str, bytes, Mapping)) or not isinstance(v, Sequence):
                raise ConfigError(f"{_dotted(path + (k,))}: expected a list of {sub.__name__} "
                                  f"mappings, found {v!r}{where(path + (k,))}")
            v = tuple(_build(sub, x, path + (k, i), where) for i, x in enumerate(v))
        elif k == "task":
            v = _build_task(v, path + (k,), where)
        elif isinstance(v, list):
            v = tuple(v)
        kwargs[k] = v
    try:
        return cls(**kwargs)
    except _FieldError as exc:   # exc.field is e.g. "max_torque[0]"; prefix the section path
        head = exc.field.split("[")[0]
        raise ConfigError(f"{_dotted(path + (head,))}{str(exc)[len(head):]}"
                          f"{where(path + (head,))}") from None


def _build_task(data, path, where):
    if isinstance(data, tuple(_TASK_CLASSES.values())):
        return data
    if isinstance(data, str):
        data = {"kind": data}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{_dotted(path)}: expected a task name or mapping with 'kind', "
                          f"found {data!r}{where(path)}")
    kind = data.get("kind")
    if kind not in _TASK_CLASSES:
        raise ConfigError(f"{_dotted(path + ('kind',))}: expected one of "
                          f"{', '.join(map(repr, TASKS))}, found {kind!r}"
                          f"{where(path + ('kind',))}")
    return _build(_TASK_CLASSES[kind], data, path, where)


def _merge(base: dict, over: Mapping) -> dict:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            # a different task kind replaces the whole task section
            if k == "task" and v.get("kind", out[k].get("kind")) != out[k].get("kind"):
                out[k] = dict(v)
            else:
                out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


# --------------------------------------------------------------------------- YAML and presets
def read_yaml(path: str | os.PathLike, text: str | None = None) -> tuple[Any, _Where]:
    """Load a YAML file (or its ``text``) with :func:`flexsat_gym.util.yaml_io.load`, with the key ->
    line map for errors."""
    name = os.fspath(path)
    if text is None:
        try:
            text = read_text(name)
        except ConfigFileError as exc:
            raise ConfigError(str(exc)) from None
    try:
        data, lines = load_yaml(text)
    except YamlError as exc:
        raise ConfigError(f"config file {name!r}: {'invalid YAML: ' if exc.syntax else ''}{exc}") from None
    if data is not None and not isinstance(data, Mapping):
        # the type only: echoing the value would print another file's contents (a secret)
        raise ConfigError(f"config file {name!r}: expected a YAML mapping of settings, found a "
                          f"{type(data).__name__}")
    return data, _Where(os.path.basename(name), lines)


def preset_dir(kind: str):
    """The folder of the shipped presets of ``kind`` (``"spacecraft"`` or ``"env"``): a
    :mod:`importlib.resources` traversable holding one ``NAME.yaml`` per preset."""
    return shipped_config(kind)


def spacecraft_presets() -> list[str]:
    """Names of the spacecraft presets shipped in the package."""
    return sorted(p.name[:-5] for p in preset_dir("spacecraft").iterdir()
                  if p.name.endswith(".yaml"))


def env_presets() -> list[str]:
    """Names of the full environment presets shipped in the package."""
    return sorted(p.name[:-5] for p in preset_dir("env").iterdir() if p.name.endswith(".yaml"))


def _resolve(kind: str, ref: str) -> tuple[Any, _Where]:
    """A preset name of ``kind`` or a YAML file path."""
    if ref.endswith((".yaml", ".yml")) or os.sep in ref or "/" in ref:
        return read_yaml(ref)
    p = preset_dir(kind).joinpath(ref + ".yaml")
    if not p.is_file():
        names = spacecraft_presets() if kind == "spacecraft" else env_presets()
        raise ConfigError(f"{kind}: expected a preset name ({', '.join(names)}) or a YAML "
                          f"path, found {ref!r}")
    return read_yaml(f"configs/{kind}/{ref}.yaml", p.read_text(encoding="utf-8"))


def load_spacecraft(ref: str | Mapping | SpacecraftConfig = "default") -> SpacecraftConfig:
    """A spacecraft preset by name (see :func:`spacecraft_presets`), YAML path or mapping."""
    if isinstance(ref, SpacecraftConfig):
        return ref
    where = _Where()
    if isinstance(ref, str):
        ref, where = _resolve("spacecraft", ref)
    return _build(SpacecraftConfig, ref, ("spacecraft",), where)


def default_config(task: str = "vibration") -> EnvConfig:
    """The registered defaults of a task (``"vibration"``, ``"slew"``, ``"disturbance"``)."""
    if task not in _TASK_CLASSES:
        raise ConfigError(f"task: expected one of {', '.join(map(repr, TASKS))}, found {task!r}")
    return EnvConfig(task=_TASK_CLASSES[task]())


def _config_base(config: Any) -> tuple[dict, _Where]:
    """The ``config=`` layer of :func:`load_config` as a mapping, and where it came from."""
    where = _Where()
    base: dict = {}
    if isinstance(config, EnvConfig):
        base = asdict(config)
    elif isinstance(config, str):
        data, where = _resolve("env", config)
        if not isinstance(data, Mapping):
            raise ConfigError(f"config: expected a mapping of sections, found {data!r}{where(())}")
        base = dict(data)
    elif isinstance(config, Mapping):
        base = dict(config)
    elif config is not None:
        raise ConfigError(f"config: expected an EnvConfig, mapping, preset name or YAML path, "
                          f"found {config!r}")
    return base, where


def _task_kind(task, base: dict, where: _Where) -> str | None:
    """The task kind of :func:`load_config`: the requested one, else the config's (a requested
    task name that conflicts with the config's task is an error)."""
    kind = None
    if task is not None:
        kind = task if isinstance(task, str) else (task.get("kind") if isinstance(task, Mapping)
                                                   else None)
    base_task = base.get("task")
    base_kind = None
    if base_task is not None:
        base_kind = base_task if isinstance(base_task, str) else (
            base_task.get("kind") if isinstance(base_task, Mapping) else getattr(base_task, "kind",
                                                                                 None))
    if isinstance(task, str) and base_kind is not None and base_kind != task:
        raise ConfigError(f"task: the config's task {base_kind!r} conflicts with the requested "
                          f"task {task!r} (use the env id of that task, or pass task as a "
                          f"mapping to override){where(('task',))}")
    return kind or base_kind


def _plain_layer(layer: Mapping, merged: dict) -> dict:
    """A layer of :func:`load_config` as plain mappings (task names, dataclasses and
    spacecraft presets resolved); drops the default spacecraft from ``merged`` where the layer
    gives a whole one."""
    layer = dict(layer)
    if isinstance(layer.get("task"), str):
        layer["task"] = {"kind": layer["task"]}
    elif is_dataclass(layer.get("task")):
        layer["task"] = asdict(layer["task"])
    sc = layer.get("spacecraft")
    if isinstance(sc, (str, SpacecraftConfig)):
        layer["spacecraft"] = asdict(load_spacecraft(sc))
        merged.pop("spacecraft", None)
    elif isinstance(sc, Mapping) and "appendages" in sc:
        merged.pop("spacecraft", None)   # a full spacecraft replaces the default one
    for k, v in list(layer.items()):
        if is_dataclass(v) and not isinstance(v, type):
            layer[k] = asdict(v)
    return layer


def load_config(config: Any = None, task: str | Mapping | None = None, **overrides) -> EnvConfig:
    """Build an :class:`EnvConfig` (see the module docstring for the merge order).

    Args:
        config: None, an :class:`EnvConfig`, a mapping, an env preset name or a YAML path.
        task: a task name or a task mapping (``{"kind": "slew", "angle_range_deg": [5, 20]}``).
        overrides: section mappings (``sensors={"noise": False}``), ``spacecraft`` as a preset
            name / path / mapping, ``dt``, ``geometric_stiffening``, ``integrator``.
    """
    base, where = _config_base(config)
    kind = _task_kind(task, base, where)
    merged = asdict(default_config(kind or "vibration"))
    # the preset / file wins over the task defaults, explicit arguments over both; a spacecraft
    # given by preset name or path is resolved to a mapping that replaces the default one
    for layer, w in ((base, where), ({"task": task} if task is not None else {}, _Where()),
                     (overrides, _Where())):
        layer = _plain_layer(layer, merged)
        if layer:
            merged = _merge(merged, layer)
            _build(EnvConfig, merged, (), w)   # validate here: errors name this layer's file
    return _build(EnvConfig, merged, (), _Where())
