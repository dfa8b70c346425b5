"""Shared fixtures: spacecraft used across the physics tests."""

import numpy as np
import pytest

from flexsat_gym.dynamics import Appendage, Hub, Spacecraft


def general_spacecraft(n1: int = 3, n2: int = 2, damping: float = 0.0) -> Spacecraft:
    """A deliberately irregular spacecraft: full hub inertia, a tapered beam with a tip mass at a
    skewed root/axis, and a uniform beam along body z with different stiffnesses per direction."""
    hub = Hub(mass=100.0, inertia=[[50, 1, 2], [1, 60, 3], [2, 3, 70]], radius=0.5)
    a1 = Appendage(length=8.0, mass_per_length=lambda s: 2.0 - 0.1 * s,
                   bending_stiffness=(9000.0, lambda s: 12000.0 - 500.0 * s),
                   root=(0.5, 0.1, 0.0), axis=(1.0, 0.2, 0.0), bending_axis=(-0.2, 1.0, 0.3),
                   n_modes=n1, tip_mass=1.5, damping_ratio=damping, name="tapered")
    a2 = Appendage(length=5.0, mass_per_length=1.0, bending_stiffness=(5000.0, 7000.0),
                   root=(0.0, 0.0, 0.5), axis=(0.0, 0.0, 1.0), bending_axis=(1.0, 0.0, 0.0),
                   n_modes=n2, damping_ratio=damping, name="mast")
    return Spacecraft(hub, [a1, a2])


@pytest.fixture(autouse=True, scope="session")
def _oracle_cache(tmp_path_factory):
    """The oracle's returns are cached per env config and seed: one cache for the test session,
    never the user's (~/.cache/flexsat_gym/oracle)."""
    import os

    old = os.environ.get("FLEXSAT_ORACLE_CACHE")
    os.environ["FLEXSAT_ORACLE_CACHE"] = str(tmp_path_factory.mktemp("oracle_cache"))
    yield
    if old is None:
        os.environ.pop("FLEXSAT_ORACLE_CACHE", None)
    else:
        os.environ["FLEXSAT_ORACLE_CACHE"] = old


@pytest.fixture
def craft() -> Spacecraft:
    return general_spacecraft()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
