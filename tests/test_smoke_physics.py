"""First oracles of the physics core (the full suite lives in test_dynamics_*.py)."""

import numpy as np

from flexsat_gym.dynamics import HybridModel, Hub, Spacecraft, cantilever_frequency, kane_beam


def test_clamped_cantilever_frequencies_match_closed_form():
    hub = Hub(mass=1e12, inertia=np.eye(3) * 1e14, radius=0.0)
    model = HybridModel(Spacecraft(hub, [kane_beam(n_modes=5)]))
    f = model.natural_frequencies(elastic_only=True)[::2][:5]   # each frequency twice (y and z)
    exact = np.array([cantilever_frequency(i, 10.0, 1.2, 14000.0) for i in range(1, 6)])
    np.testing.assert_allclose(f, exact, rtol=1e-6)
