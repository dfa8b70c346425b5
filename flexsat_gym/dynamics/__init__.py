"""Pure physics of the hybrid flexible spacecraft (numpy/scipy, and numba for the compiled hot
path; no gymnasium import).

Public interface::

    from flexsat_gym.dynamics import Hub, Appendage, Spacecraft, ReactionWheel, HybridModel

See :mod:`.model` for the state layout, :mod:`.equations` for the equations written out (the
readable formulation and test oracle), :mod:`.kernels` for the compiled hot path (derivative and
control steps), :mod:`.invariants` for the assumed-modes discretisation, :mod:`.integrators` for
the fixed-step and reference integrators.
"""

from .integrators import SimulationDivergedError, simulate
from .model import DEFAULT_DT, HybridModel, State
from .modes import cantilever_frequency, cantilever_roots, cantilever_shapes
from .params import (
    MAX_ELASTIC_COORDINATES,
    Appendage,
    CircularOrbit,
    Hub,
    ReactionWheel,
    Spacecraft,
    Thruster,
    check_elastic_coordinates,
)
from .presets import default_spacecraft, kane_beam, kane_spacecraft, pyramid_wheels, rcs_thrusters

__all__ = [
    "Appendage", "Hub", "Spacecraft", "ReactionWheel", "pyramid_wheels", "Thruster",
    "rcs_thrusters", "CircularOrbit",
    "HybridModel", "State", "DEFAULT_DT",
    "SimulationDivergedError", "simulate", "cantilever_frequency", "cantilever_roots",
    "cantilever_shapes", "default_spacecraft", "kane_beam", "kane_spacecraft",
    "MAX_ELASTIC_COORDINATES", "check_elastic_coordinates",
]
