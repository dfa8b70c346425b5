"""Reference spacecraft used by the tests, the benchmark and the environments' defaults.

* :func:`kane_beam` — the Kane–Ryan–Banerjee (1987) appendage: L = 10 m, rho = 1.2 kg/m,
  EI = 14 000 N m² (first clamped frequency 3.797 rad/s = 0.60 Hz).
* :func:`default_spacecraft` — a 400 kg hub (radius 1 m) carrying two such beams as solar-array
  wings along ±x, 4 modes per bending direction each (N = 16 elastic coordinates).  The wings
  dominate the yaw inertia (≈ 1 270 kg m² in all); the first free-free modes lie at 0.6–1 Hz.
"""

from __future__ import annotations

from .params import Appendage, Hub, Spacecraft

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


def default_spacecraft(n_modes: int = 4, damping_ratio: float = 0.005) -> Spacecraft:
    """Hub with two Kane-beam solar-array wings along ±x (bending along y and ±z)."""
    hub = Hub(mass=400.0, inertia=[[200.0, 0, 0], [0, 200.0, 0], [0, 0, 200.0]], radius=1.0)
    wings = [
        kane_beam(root=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), bending_axis=(0.0, 1.0, 0.0),
                  n_modes=n_modes, damping_ratio=damping_ratio, name="wing_+x"),
        kane_beam(root=(-1.0, 0.0, 0.0), axis=(-1.0, 0.0, 0.0), bending_axis=(0.0, 1.0, 0.0),
                  n_modes=n_modes, damping_ratio=damping_ratio, name="wing_-x"),
    ]
    return Spacecraft(hub=hub, appendages=wings, name="default")
