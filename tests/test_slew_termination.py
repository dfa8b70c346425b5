"""Can an agent end a Slew episode early?  The termination penalty (100) is smaller than typical
Slew returns (zero torque about -470), so a reachable termination would pay.  On
``FlexSat-Slew-v0`` as registered no admissible torque history reaches one: the worst-case
strain of the linearised model (L1 norm of its impulse response, attained by bang-bang) is ~6 %
of the structural limit and the worst hub rate ~3 % of the integrator's divergence threshold;
the nonlinear env, driven by that worst-case bang-bang history, reaches the bound and stops
there."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401
from flexsat_gym.control.design import design_model, reachable_response
from flexsat_gym.envs.core import MAX_ROTATION_PER_STEP
from flexsat_gym.envs.sensors import strain_map

STEPS = 1000          # the registered episode length of FlexSat-Slew-v0


@pytest.fixture(scope="module")
def slew():
    env = gym.make("FlexSat-Slew-v0")
    env.reset(seed=0)
    u = env.unwrapped
    m, cfg = u.model, u.config
    dm = design_model(m, cfg.dt)
    S, _ = strain_map(m, cfg.sensors.strain_stations)
    n = m.n_elastic
    C = np.zeros((S.shape[1], dm.nz))
    C[:, 6:6 + n] = S.T                                  # gauge strain from eta
    return env, dm, C, np.asarray(cfg.actuator.max_torque), cfg


def test_no_admissible_torque_reaches_the_structural_limit_or_divergence(slew):
    env, dm, C, tm, cfg = slew
    strain = reachable_response(dm, C, tm, STEPS)
    assert strain.max() < 0.1 * cfg.reward.max_strain           # 12.3 vs 200 microstrain
    rate = reachable_response(dm, np.eye(dm.nz)[3:6], tm, STEPS)  # omega rows
    assert rate.max() < 0.1 * MAX_ROTATION_PER_STEP / cfg.dt    # 0.25 vs 8 rad/s


def test_the_worst_case_history_reaches_the_bound_in_the_nonlinear_env(slew):
    """Bang-bang on the sign of the time-reversed impulse response to the worst gauge: the
    linear bound is attained (so it is not loose) and the episode does not end."""
    env, dm, C, tm, cfg = slew
    strain = reachable_response(dm, C, tm, STEPS)
    g = int(np.argmax(strain))
    h, CA = [], C[g]
    for _ in range(STEPS):
        h.append(CA @ dm.Bd)
        CA = CA @ dm.Ad
    u = np.sign(np.array(h[::-1]))          # step k: sign of the response at lag STEPS-1-k
    env.reset(seed=0, options={"target": np.array([1.0, 0.0, 0.0, 0.0])})
    for k in range(STEPS):
        *_, terminated, truncated, info = env.step(u[k].astype(np.float32))
        assert not terminated, info["reason"]
    reached = abs(info["strain"][g])
    assert reached == pytest.approx(strain[g], rel=0.05)
    assert reached < 0.1 * cfg.reward.max_strain
