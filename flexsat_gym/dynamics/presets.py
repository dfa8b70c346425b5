"""Reference spacecraft used by the tests, the benchmark and the environments' defaults.

* :func:`kane_beam` — the Kane–Ryan–Banerjee (1987) appendage: L = 10 m, rho = 1.2 kg/m,
  EI = 14 000 N m² (first clamped frequency 3.797 rad/s = 0.60 Hz).
* :func:`default_spacecraft` — a 400 kg hub (radius 1 m) carrying two such beams as solar-array
  wings along ±x, 4 modes per bending direction each (N = 16 elastic coordinates).  The wings
  dominate the yaw inertia (≈ 1 270 kg m² in all); the first free-free modes lie at 0.6–1 Hz.
* :func:`pyramid_wheels` — four reaction wheels in the classic pyramid: spin axes on a cone of
  half-angle arccos(1/√3) = 54.74° about body z, at azimuths 45°, 135°, 225°, 315°, so the four
  axes project equally onto x, y and z (any body torque has a four-wheel solution, and one
  failed wheel leaves three-axis control).  Each wheel is a medium spacecraft wheel:
  I_w = 0.05 kg m², 0.25 N m torque, 6000 rpm (628.3 rad/s) speed limit, hence 31.4 N m s of
  momentum; viscous friction 1e-5 N m s/rad, Coulomb friction 2e-3 N m smoothed over 1 rad/s.
  The pyramid stores about 4 x 31.4 / √3 = 72.6 N m s along any body axis: enough to spin the
  default spacecraft's yaw axis (≈ 1 270 kg m²) at about 0.057 rad/s.
* :func:`rcs_thrusters` — a reaction-control set for :func:`default_spacecraft`: on the hub
  surface (radius 1 m), a pure couple of two 0.5 N thrusters for each sign of each body axis
  (12 thrusters, 1 N m per couple, no net force), and at each wing tip two 0.1 N thrusters
  firing along ±z, the wings' out-of-plane bending direction (4 thrusters, which push the
  structure where the first modes move most, and the craft).  Hydrazine monopropellant:
  Isp 220 s, 20 ms minimum impulse bit.
"""

from __future__ import annotations

import math

import numpy as np

from .params import Appendage, Hub, ReactionWheel, Spacecraft, Thruster

KANE_LENGTH = 10.0           # [m]
KANE_RHO = 1.2               # [kg/m]
KANE_EI = 14_000.0           # [N m²]


def kane_beam(root=(0.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), bending_axis=(0.0, 1.0, 0.0),
              n_modes: int = 4, damping_ratio: float = 0.0, name: str = "kane_beam") -> Appendage:
    """The Kane–Ryan–Banerjee beam as an appendage."""
    return Appendage(length=KANE_LENGTH, mass_per_length=KANE_RHO,
                     bending_stiffness=(KANE_EI, KANE_EI), root=root, axis=axis,
                     bending_axis=bending_axis, n_modes=n_modes, damping_ratio=damping_ratio,
                     tip_mass=0.0, name=name)


def kane_spacecraft(hub_mass: float = 100.0, hub_inertia: float = 50.0, radius: float = 0.5,
                    n_modes: int = 4) -> Spacecraft:
    """A hub (defaults as in the interface example) with one Kane beam along body x."""
    hub = Hub(mass=hub_mass, inertia=[[hub_inertia, 0, 0], [0, hub_inertia, 0], [0, 0, hub_inertia]],
              radius=radius)
    return Spacecraft(hub=hub, appendages=[kane_beam(root=(radius, 0.0, 0.0), n_modes=n_modes)],
                      name="kane")


#: the pyramid wheels' numbers (module docstring)
WHEEL_INERTIA = 0.05          # [kg m²]
WHEEL_MAX_TORQUE = 0.25       # [N m]
WHEEL_MAX_SPEED = 6000.0 * 2.0 * math.pi / 60.0   # [rad/s]
WHEEL_VISCOUS = 1e-5          # [N m s/rad]
WHEEL_COULOMB = 2e-3          # [N m]
WHEEL_COULOMB_SPEED = 1.0     # [rad/s]


def pyramid_wheels(inertia: float = WHEEL_INERTIA, max_torque: float = WHEEL_MAX_TORQUE,
                   max_speed: float = WHEEL_MAX_SPEED, friction: bool = True) -> tuple[ReactionWheel, ...]:
    """Four reaction wheels in the pyramid of the module docstring; ``friction=False`` sets both
    frictions to zero.  ``inertia`` [kg m²], ``max_torque`` [N m], ``max_speed`` [rad/s]."""
    sin_b, cos_b = math.sqrt(2.0 / 3.0), math.sqrt(1.0 / 3.0)     # cone half-angle 54.74°
    out = []
    for i, az in enumerate((45.0, 135.0, 225.0, 315.0)):
        a = np.radians(az)
        out.append(ReactionWheel(
            axis=(sin_b * math.cos(a), sin_b * math.sin(a), cos_b), inertia=inertia,
            max_torque=max_torque, max_speed=max_speed,
            viscous_friction=WHEEL_VISCOUS if friction else 0.0,
            coulomb_friction=WHEEL_COULOMB if friction else 0.0,
            coulomb_speed=WHEEL_COULOMB_SPEED, name=f"rw{i + 1}"))
    return tuple(out)


#: the reaction-control thrusters' numbers (module docstring)
HUB_THRUST = 0.5              # [N]
TIP_THRUST = 0.1              # [N]
THRUSTER_MIN_ON_TIME = 0.02   # [s]
THRUSTER_ISP = 220.0          # [s]


def rcs_thrusters(hub_radius: float = 1.0, appendages=()) -> tuple[Thruster, ...]:
    """The reaction-control set of the module docstring: hub couples at ``hub_radius`` [m] and,
    at the tip of each of ``appendages`` (:class:`Appendage`), two thrusters along ± its second
    bending direction (axis x bending_axis)."""
    out = []
    axes = np.eye(3)
    for k in range(3):            # couple about +e_k and -e_k: lever e_l, force e_f, e_l x e_f = e_k
        l, f = axes[(k + 1) % 3], axes[(k + 2) % 3]
        for sign, tag in ((1.0, "+"), (-1.0, "-")):
            for side in (1.0, -1.0):
                out.append(Thruster(direction=sign * side * f, thrust=HUB_THRUST,
                                    min_on_time=THRUSTER_MIN_ON_TIME, position=side * hub_radius * l,
                                    isp=THRUSTER_ISP, name=f"hub_{tag}{'xyz'[k]}_{'ab'[side < 0]}"))
    for a in appendages:
        for sign in (1.0, -1.0):
            d = sign * a.second_bending_axis
            k = int(np.argmax(np.abs(d)))
            out.append(Thruster(direction=d, thrust=TIP_THRUST, min_on_time=THRUSTER_MIN_ON_TIME,
                                appendage=a.name, station=a.length, isp=THRUSTER_ISP,
                                name=f"tip_{a.name}_{'+' if d[k] > 0 else '-'}{'xyz'[k]}"))
    return tuple(out)


def default_spacecraft(n_modes: int = 4, damping_ratio: float = 0.005, wheels: bool = False,
                       thrusters: bool = False) -> Spacecraft:
    """Hub with two Kane-beam solar-array wings along ±x (bending along y and ±z); ``wheels``
    adds the four :func:`pyramid_wheels`, ``thrusters`` the :func:`rcs_thrusters`."""
    hub = Hub(mass=400.0, inertia=[[200.0, 0, 0], [0, 200.0, 0], [0, 0, 200.0]], radius=1.0)
    wings = [
        kane_beam(root=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), bending_axis=(0.0, 1.0, 0.0),
                  n_modes=n_modes, damping_ratio=damping_ratio, name="wing_+x"),
        kane_beam(root=(-1.0, 0.0, 0.0), axis=(-1.0, 0.0, 0.0), bending_axis=(0.0, 1.0, 0.0),
                  n_modes=n_modes, damping_ratio=damping_ratio, name="wing_-x"),
    ]
    return Spacecraft(hub=hub, appendages=wings, name="default",
                      wheels=pyramid_wheels() if wheels else (),
                      thrusters=rcs_thrusters(hub.radius, wings) if thrusters else ())
