"""Physical parameters of the hybrid spacecraft: typed, validated dataclasses.

Every length is in metres, every mass in kilograms, stiffness in N m², inertia in kg m².
A bad value raises :class:`ValueError` naming the field, what was expected and what was found::

    >>> Appendage(length=-1.0, mass_per_length=1.2, bending_stiffness=(1.0, 1.0))
    Traceback (most recent call last):
    ValueError: Appendage.length: expected a positive finite number [m], found -1.0

Geometry of an appendage (body frame, Fig. 3 of the paper generalised to any root/orientation):

* ``root``  r_k: the clamped end, a point on the hub [m];
* ``axis``  e1: unit vector along the undeformed beam, so a beam point is r(s) = r_k + s e1,
  s in [0, L];
* ``bending_axis`` e2: first bending direction (must be orthogonal to ``axis``); the second one is
  e3 = e1 x e2.  ``bending_stiffness = (EI2, EI3)``: EI2 resists displacement along e2, EI3 along
  e3.

``mass_per_length`` and the two stiffnesses may be numbers (uniform beam) or vectorised callables
``f(s) -> array`` of the arc length s [m] from the root (non-uniform beam, integrated by
quadrature).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Union

import numpy as np

Profile = Union[float, Callable[[np.ndarray], np.ndarray]]  # noqa: UP007 (runtime alias, py3.10)

__all__ = ["Hub", "Appendage", "Spacecraft", "ReactionWheel", "Thruster", "CircularOrbit", "Profile",
           "MAX_ELASTIC_COORDINATES",
           "check_elastic_coordinates"]


def _positive(owner: str, name: str, value, unit: str, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{owner}.{name}: expected a {'non-negative' if allow_zero else 'positive'} "
            f"finite number [{unit}], found {value!r}"
        ) from None
    ok = math.isfinite(v) and (v >= 0.0 if allow_zero else v > 0.0)
    if not ok:
        kind = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{owner}.{name}: expected a {kind} finite number [{unit}], found {value!r}")
    return v


def _vector3(owner: str, name: str, value, unit: str, unit_norm: bool = False) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name}: expected 3 finite numbers [{unit}], found {value!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{owner}.{name}: expected 3 finite numbers [{unit}], found {value!r}")
    if unit_norm:
        n = float(np.linalg.norm(a))
        if n < 1e-12:
            raise ValueError(f"{owner}.{name}: expected a non-zero direction vector, found {value!r}")
        a = a / n
    return a


def _profile(owner: str, name: str, value: Profile, length: float, unit: str) -> Profile:
    """Validate a uniform value or a callable profile (sampled on [0, L] to check positivity)."""
    if callable(value):
        s = np.linspace(0.0, length, 33)
        try:
            v = np.asarray(value(s), dtype=float)
        except Exception as exc:  # noqa: BLE001 - report any failure of the user's profile
            raise ValueError(
                f"{owner}.{name}: expected a callable f(s) returning an array for s in [0, L] "
                f"[{unit}], calling it failed with {exc!r}"
            ) from exc
        v = np.broadcast_to(v, s.shape) if v.ndim == 0 else v
        if v.shape != s.shape or not np.all(np.isfinite(v)) or np.any(v <= 0):
            raise ValueError(
                f"{owner}.{name}: expected a callable returning positive finite values of the "
                f"same shape as s [{unit}], found values {v!r}"
            )
        return value
    return _positive(owner, name, value, unit)


def _bending_pair(own: str, bs, length: float) -> tuple[Profile, Profile]:
    """The validated pair (EI2, EI3) [N m²] of numbers or profiles."""
    if isinstance(bs, (str, bytes)) or not isinstance(bs, Sequence) or len(bs) != 2:
        if callable(bs) or isinstance(bs, (int, float)):
            raise ValueError(
                f"{own}.bending_stiffness: expected a pair (EI2, EI3) [N m²], found {bs!r}"
            )
        try:
            bs = tuple(bs)
        except TypeError:
            raise ValueError(
                f"{own}.bending_stiffness: expected a pair (EI2, EI3) [N m²], found {bs!r}"
            ) from None
        if len(bs) != 2:
            raise ValueError(
                f"{own}.bending_stiffness: expected a pair (EI2, EI3) [N m²], found {bs!r}"
            )
    return (
        _profile(own, "bending_stiffness[0]", bs[0], length, "N m²"),
        _profile(own, "bending_stiffness[1]", bs[1], length, "N m²"),
    )


def _beam_frame(own: str, axis, bending_axis) -> tuple[np.ndarray, np.ndarray]:
    """The unit beam axis e1 and first bending direction e2 (orthogonal to e1), read-only."""
    e1 = _vector3(own, "axis", axis, "-", unit_norm=True)
    e2 = _vector3(own, "bending_axis", bending_axis, "-", unit_norm=True)
    if abs(float(e1 @ e2)) > 1e-9:
        raise ValueError(
            f"{own}.bending_axis: expected a direction orthogonal to axis {e1.tolist()}, "
            f"found {np.asarray(bending_axis).tolist()} (cosine {float(e1 @ e2):.3g})"
        )
    e2 = e2 - (e1 @ e2) * e1
    e2 /= np.linalg.norm(e2)
    for a in (e1, e2):
        a.setflags(write=False)
    return e1, e2


@dataclass(frozen=True)
class Hub:
    """The rigid hub. Its reference point O is the origin of the body frame.

    Attributes:
        mass: hub mass [kg]; its mass centre is at O.
        inertia: 3x3 inertia matrix of the hub about O, body axes [kg m²]; symmetric positive
            definite.
        radius: hub radius [m] (geometry for visualisation and default appendage roots).
    """

    mass: float
    inertia: Sequence[Sequence[float]] | np.ndarray
    radius: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _positive("Hub", "mass", self.mass, "kg"))
        object.__setattr__(self, "radius", _positive("Hub", "radius", self.radius, "m", allow_zero=True))
        try:
            J = np.asarray(self.inertia, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f"Hub.inertia: expected a symmetric positive definite 3x3 matrix [kg m²], "
                f"found {self.inertia!r}"
            ) from None
        if J.shape == (3,):
            J = np.diag(J)
        ok = J.shape == (3, 3) and np.all(np.isfinite(J))
        if ok:
            ok = np.allclose(J, J.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(J).max()))
        if ok:
            ok = bool(np.all(np.linalg.eigvalsh(0.5 * (J + J.T)) > 0))
        if not ok:
            raise ValueError(
                f"Hub.inertia: expected a symmetric positive definite 3x3 matrix [kg m²], "
                f"found {self.inertia!r}"
            )
        J = 0.5 * (J + J.T)
        # a real body's principal moments about its mass centre (O) obey the triangle
        # inequality I_a <= I_b + I_c (I_a = ∫ (y² + z²) dm, ...); equality is a flat body
        ev = np.linalg.eigvalsh(J)
        if ev[2] > (ev[0] + ev[1]) * (1.0 + 1e-9):
            raise ValueError(
                f"Hub.inertia: expected principal moments obeying the triangle inequality "
                f"(each <= the sum of the other two) [kg m²], found {np.round(ev, 12).tolist()} "
                f"({ev[2]:.6g} > {ev[0]:.6g} + {ev[1]:.6g}) from {self.inertia!r}"
            )
        J.setflags(write=False)
        object.__setattr__(self, "inertia", J)


@dataclass(frozen=True)
class Appendage:
    """An Euler–Bernoulli cantilever clamped to the hub, bending in two directions.

    Attributes:
        length: L [m].
        mass_per_length: rho(s) [kg/m]; a number or a callable of s [m].
        bending_stiffness: (EI2, EI3) [N m²]: EI2 for displacement along ``bending_axis``, EI3
            along ``axis x bending_axis``; numbers or callables of s.
        root: clamped end r_k in body axes [m].
        axis: direction e1 of the undeformed beam (normalised here).
        bending_axis: first bending direction e2, orthogonal to ``axis`` (normalised here).
        n_modes: number of assumed modes per bending direction (>= 1).
        damping_ratio: modal damping ratio zeta of the clamped modes [-], 0 <= zeta < 1.
        tip_mass: point mass at s = L [kg] (no rotary inertia).
        neutral_axis_distance: (c2, c3) [m]: distance from the neutral axis to the surface where
            strain is sensed, for bending along e2 and e3 (strain = -c u'').
        name: label used in diagnostics and plots.
    """

    length: float
    mass_per_length: Profile
    bending_stiffness: tuple[Profile, Profile]
    root: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)
    axis: Sequence[float] | np.ndarray = (1.0, 0.0, 0.0)
    bending_axis: Sequence[float] | np.ndarray = (0.0, 1.0, 0.0)
    n_modes: int = 4
    damping_ratio: float = 0.0
    tip_mass: float = 0.0
    neutral_axis_distance: tuple[float, float] = (0.01, 0.01)
    name: str = field(default="appendage")

    def __post_init__(self) -> None:
        own = "Appendage"
        L = _positive(own, "length", self.length, "m")
        object.__setattr__(self, "length", L)
        object.__setattr__(
            self, "mass_per_length", _profile(own, "mass_per_length", self.mass_per_length, L, "kg/m")
        )
        object.__setattr__(self, "bending_stiffness", _bending_pair(own, self.bending_stiffness, L))
        object.__setattr__(self, "root", _vector3(own, "root", self.root, "m"))
        e1, e2 = _beam_frame(own, self.axis, self.bending_axis)
        self.root.setflags(write=False)
        object.__setattr__(self, "axis", e1)
        object.__setattr__(self, "bending_axis", e2)
        n = self.n_modes
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"{own}.n_modes: expected an integer >= 1, found {n!r}")
        object.__setattr__(self, "n_modes", int(n))
        z = _positive(own, "damping_ratio", self.damping_ratio, "-", allow_zero=True)
        if z >= 1.0:
            raise ValueError(f"{own}.damping_ratio: expected 0 <= zeta < 1, found {self.damping_ratio!r}")
        object.__setattr__(self, "damping_ratio", z)
        object.__setattr__(self, "tip_mass", _positive(own, "tip_mass", self.tip_mass, "kg", allow_zero=True))
        c = self.neutral_axis_distance
        try:
            c = tuple(float(v) for v in c)
        except TypeError:
            c = ()
        if len(c) != 2 or not all(math.isfinite(v) and v >= 0 for v in c):
            raise ValueError(
                f"{own}.neutral_axis_distance: expected a pair (c2, c3) of non-negative numbers "
                f"[m], found {self.neutral_axis_distance!r}"
            )
        object.__setattr__(self, "neutral_axis_distance", c)

    @property
    def second_bending_axis(self) -> np.ndarray:
        """e3 = axis x bending_axis."""
        return np.cross(self.axis, self.bending_axis)

    @property
    def is_uniform(self) -> bool:
        return not (
            callable(self.mass_per_length)
            or callable(self.bending_stiffness[0])
            or callable(self.bending_stiffness[1])
        )


@dataclass(frozen=True)
class ReactionWheel:
    """A reaction wheel: an axisymmetric rotor spinning about a fixed body axis.

    The rotor's mass and transverse inertia belong to the hub (:class:`Hub` ``mass`` and
    ``inertia``); its axial inertia ``inertia`` is carried by the wheel's state, the absolute
    axial angular momentum ``h = inertia (axis . omega + Omega)`` (docs/physics.md § 2.4).

    Attributes:
        axis: spin axis a in body axes (normalised here; a zero vector is refused).
        inertia: axial moment of inertia I_w [kg m²], > 0.
        max_torque: motor torque limit [N m], > 0: commands beyond it are clipped.
        max_speed: speed limit [rad/s] of the rotor relative to the hub, > 0: at the limit the
            motor cannot accelerate it further in that direction.
        viscous_friction: c_v [N m s/rad], >= 0.
        coulomb_friction: c_c [N m], >= 0, smoothed as c_c tanh(Omega / coulomb_speed).
        coulomb_speed: Omega_s [rad/s], > 0: the width of the Coulomb smoothing.
        name: label (unique within a spacecraft).
    """

    axis: Sequence[float] | np.ndarray
    inertia: float
    max_torque: float
    max_speed: float
    viscous_friction: float = 0.0
    coulomb_friction: float = 0.0
    coulomb_speed: float = 1.0
    name: str = "wheel"

    def __post_init__(self) -> None:
        own = "ReactionWheel"
        a = _vector3(own, "axis", self.axis, "-", unit_norm=True)
        a.setflags(write=False)
        object.__setattr__(self, "axis", a)
        object.__setattr__(self, "inertia", _positive(own, "inertia", self.inertia, "kg m²"))
        object.__setattr__(self, "max_torque", _positive(own, "max_torque", self.max_torque, "N m"))
        object.__setattr__(self, "max_speed", _positive(own, "max_speed", self.max_speed, "rad/s"))
        object.__setattr__(self, "viscous_friction", _positive(
            own, "viscous_friction", self.viscous_friction, "N m s/rad", allow_zero=True))
        object.__setattr__(self, "coulomb_friction", _positive(
            own, "coulomb_friction", self.coulomb_friction, "N m", allow_zero=True))
        object.__setattr__(self, "coulomb_speed", _positive(own, "coulomb_speed", self.coulomb_speed, "rad/s"))
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"{own}.name: expected a non-empty string, found {self.name!r}")

    @property
    def max_momentum(self) -> float:
        """Axial momentum I_w Omega_max at the speed limit with the hub at rest [N m s]."""
        return self.inertia * self.max_speed


#: standard gravity, for the propellant mass flow of a thruster [m/s²]
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class Thruster:
    """An on/off thruster: a body-fixed point force of constant magnitude while it fires
    (Eq. 21; docs/physics.md § 2.6).

    It sits on the hub at ``position`` or, when ``appendage`` names one, at ``station`` metres
    from that appendage's root, where it moves with the beam's deflection and its force enters
    the elastic equations through the mode shapes at the station.  The force direction is fixed
    in the body axes (the beam's small slope does not turn it).

    Attributes:
        direction: force direction in body axes (normalised here; a zero vector is refused).
        thrust: force magnitude while firing [N], > 0.
        min_on_time: minimum impulse bit [s], >= 0: the valve cannot fire for less.
        position: hub point [m], body axes (used when ``appendage`` is None).
        appendage: the name of the appendage carrying the thruster, or None (on the hub).
        station: distance from the appendage's root [m], in [0, length] (checked by
            :class:`Spacecraft`).
        isp: specific impulse [s], > 0: propellant flow thrust / (isp g0) [kg/s] while firing.
        name: label (unique within a spacecraft).
    """

    direction: Sequence[float] | np.ndarray
    thrust: float
    min_on_time: float = 0.0
    position: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0)
    appendage: str | None = None
    station: float = 0.0
    isp: float = 220.0
    name: str = "thruster"

    def __post_init__(self) -> None:
        own = "Thruster"
        d = _vector3(own, "direction", self.direction, "-", unit_norm=True)
        p = _vector3(own, "position", self.position, "m")
        for a in (d, p):
            a.setflags(write=False)
        object.__setattr__(self, "direction", d)
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "thrust", _positive(own, "thrust", self.thrust, "N"))
        object.__setattr__(self, "min_on_time", _positive(own, "min_on_time", self.min_on_time, "s",
                                                          allow_zero=True))
        object.__setattr__(self, "station", _positive(own, "station", self.station, "m", allow_zero=True))
        object.__setattr__(self, "isp", _positive(own, "isp", self.isp, "s"))
        if self.appendage is not None and (not isinstance(self.appendage, str) or not self.appendage):
            raise ValueError(f"{own}.appendage: expected an appendage name or None, found "
                             f"{self.appendage!r}")
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"{own}.name: expected a non-empty string, found {self.name!r}")

    @property
    def mass_flow(self) -> float:
        """Propellant mass flow while firing, thrust / (isp g0) [kg/s]."""
        return self.thrust / (self.isp * STANDARD_GRAVITY)


@dataclass(frozen=True)
class CircularOrbit:
    """A circular orbit, for the gravity-gradient torque (docs/physics.md § 2.5).

    The orbit lies in the inertial X–Y plane, its normal along +Z; the unit vector from the
    Earth's centre to the spacecraft (zenith) is ``r^ = (cos u, sin u, 0)`` with the argument of
    latitude ``u = phase + rate t``.  The LVLH frame (the usual target): z nadir (``-r^``), y
    against the orbit normal (``-Z``), x along the velocity (``Z x r^``).

    Attributes:
        rate: orbital rate n [rad/s] (n² = mu / r³; 1.1e-3 rad/s is a 95-minute low orbit), > 0.
        phase: argument of latitude u at t = 0 [rad].
    """

    rate: float
    phase: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rate", _positive("CircularOrbit", "rate", self.rate, "rad/s"))
        try:
            ph = float(self.phase)
        except (TypeError, ValueError):
            ph = math.nan
        if not math.isfinite(ph):
            raise ValueError(f"CircularOrbit.phase: expected a finite angle [rad], found {self.phase!r}")
        object.__setattr__(self, "phase", ph)

    def zenith(self, t) -> np.ndarray:
        """``r^`` in inertial axes at times ``t`` [s]: (..., 3)."""
        u = self.phase + self.rate * np.asarray(t, dtype=float)
        return np.stack([np.cos(u), np.sin(u), np.zeros_like(u)], -1)

    def lvlh_matrix(self, t) -> np.ndarray:
        """LVLH-to-inertial rotation matrix at times ``t`` [s] (columns x, y, z of LVLH): (..., 3, 3)."""
        r = self.zenith(t)
        y = np.broadcast_to(np.array([0.0, 0.0, -1.0]), r.shape)
        z = -r
        return np.stack([np.cross(y, z), y, z], -1)


#: Most elastic coordinates N (the sum of 2 n_modes over the appendages) a spacecraft may have.
#: The compiled step handles any N (its cost per step grows with N^2), but building a model grows
#: with N^3: the generic invariants (:func:`.invariants.compute_invariants`: N^2 3x3 contractions
#: at every mass point, and the mass points grow with the appendages) and the matrix exponentials
#: of the exponential integrators (``expm`` of a matrix of order about 8N).  Measured ``gym.make`` time on the
#: development machine: N = 16: 0.1 s, 48: 0.5 s, 96: 2.8 s, 240 (10 appendages of 12 modes):
#: 68 s.  At 96 (e.g. 4 appendages of 12 modes, 8 of 6) a make stays within a few seconds.
MAX_ELASTIC_COORDINATES = 96


def check_elastic_coordinates(owner: str, n_modes) -> int:
    """The total elastic coordinates of appendages with ``n_modes`` modes per direction, or a
    ValueError naming ``owner`` when it exceeds :data:`MAX_ELASTIC_COORDINATES`."""
    n = sum(2 * int(m) for m in n_modes)
    if n > MAX_ELASTIC_COORDINATES:
        raise ValueError(
            f"{owner}: {n} elastic coordinates (sum of 2 x n_modes per appendage); at most "
            f"{MAX_ELASTIC_COORDINATES} (building the model grows with N^3)")
    return n


@dataclass(frozen=True)
class Spacecraft:
    """A hub with any number of appendages (zero gives a rigid body), reaction wheels (none
    by default; their momenta are then appended to the state, docs/physics.md § 3) and
    thrusters (none by default; inputs, not states)."""

    hub: Hub
    appendages: Sequence[Appendage] = ()
    name: str = "spacecraft"
    wheels: Sequence[ReactionWheel] = ()
    thrusters: Sequence[Thruster] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.hub, Hub):
            raise ValueError(f"Spacecraft.hub: expected a Hub, found {type(self.hub).__name__}")
        apps = tuple(self.appendages)
        for i, a in enumerate(apps):
            if not isinstance(a, Appendage):
                raise ValueError(
                    f"Spacecraft.appendages[{i}]: expected an Appendage, found {type(a).__name__}"
                )
        check_elastic_coordinates("Spacecraft.appendages", (a.n_modes for a in apps))
        object.__setattr__(self, "appendages", apps)
        wheels = tuple(self.wheels)
        names: set = set()
        for i, wh in enumerate(wheels):
            if not isinstance(wh, ReactionWheel):
                raise ValueError(
                    f"Spacecraft.wheels[{i}]: expected a ReactionWheel, found {type(wh).__name__}")
            if wh.name in names:
                raise ValueError(f"Spacecraft.wheels[{i}].name: expected a unique wheel name, found "
                                 f"{wh.name!r} twice")
            names.add(wh.name)
        object.__setattr__(self, "wheels", wheels)
        object.__setattr__(self, "thrusters", _checked_thrusters(self.thrusters, apps))

    @property
    def n_elastic(self) -> int:
        """Number of elastic coordinates N = sum over appendages of 2 n_modes."""
        return sum(2 * a.n_modes for a in self.appendages)

    @property
    def n_wheels(self) -> int:
        """Number of reaction wheels."""
        return len(self.wheels)

    @property
    def n_thrusters(self) -> int:
        """Number of thrusters."""
        return len(self.thrusters)


def _checked_thrusters(thrusters, apps) -> tuple:
    """The thrusters as a tuple: each a :class:`Thruster` with a unique name, on the hub or on
    a named appendage at a station within its length; ``ValueError`` naming the field otherwise."""
    out = tuple(thrusters)
    by_name = {a.name: a for a in apps}
    names: set = set()
    for i, th in enumerate(out):
        own = f"Spacecraft.thrusters[{i}]"
        if not isinstance(th, Thruster):
            raise ValueError(f"{own}: expected a Thruster, found {type(th).__name__}")
        if th.name in names:
            raise ValueError(f"{own}.name: expected a unique thruster name, found {th.name!r} twice")
        names.add(th.name)
        if th.appendage is None:
            continue
        if th.appendage not in by_name:
            raise ValueError(f"{own}.appendage: expected one of {sorted(by_name)} (the appendages' "
                             f"names), found {th.appendage!r}")
        L = by_name[th.appendage].length
        if th.station > L:
            raise ValueError(f"{own}.station: expected a station on the beam, in [0, {L}] m, "
                             f"found {th.station}")
    return out
