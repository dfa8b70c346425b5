"""Every registered id, single env and native vector env, reproduces its reference trajectory
(observations, rewards, terminations; tests/data/golden_trajectories.npz, written by
tests/golden.py). A refactor must leave them unchanged: this is its bit-for-bit check. The
comparison is exact on the machine that wrote the file; elsewhere a compiler may contract a
multiply-add differently, so the tolerance is 1e-10 relative, far below any change of a
reward term, a sensor or the physics (each moves these by 1e-6 or more)."""

from __future__ import annotations

import numpy as np
import pytest
from golden import PATH, flexsat_ids, single, vector

REFERENCE = np.load(PATH)


def test_the_reference_covers_every_registered_id():
    stored = sorted({k.split("/")[0] for k in REFERENCE.files})
    assert stored == flexsat_ids()


@pytest.mark.parametrize("kind", ["single", "vector"])
@pytest.mark.parametrize("env_id", flexsat_ids())
def test_trajectory_is_the_reference(env_id, kind):
    got = (single if kind == "single" else vector)(env_id)
    for key, value in got.items():
        ref = REFERENCE[f"{env_id}/{kind}/{key}"]
        assert value.shape == ref.shape, key
        if value.dtype == bool:
            assert np.array_equal(value, ref), key
        else:
            np.testing.assert_allclose(value, ref, rtol=1e-10, atol=1e-12, err_msg=key)
