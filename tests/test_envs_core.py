"""FlexSatCore's public reads."""

import gymnasium as gym
import numpy as np

import flexsat_gym  # noqa: F401  (registers the ids)
from flexsat_gym.envs.core import NOISE_BLOCK


def test_upcoming_disturbances_are_the_ones_the_steps_apply():
    env = gym.make("FlexSat-Disturbance-v0")
    env.reset(seed=3)
    for _ in range(5):                       # start mid-block
        env.step(np.zeros(3, dtype=np.float32))
    base = env.unwrapped
    n = 2 * NOISE_BLOCK + 7                  # crosses two block refills
    before = base.np_random.bit_generator.state
    want = base.core.upcoming_disturbances(0, n, base.np_random)
    assert base.np_random.bit_generator.state == before     # nothing consumed
    assert want.shape == (n, 3) and np.abs(want).max() > 0
    got = np.array([env.step(np.zeros(3, dtype=np.float32))[4]["disturbance_torque"].reshape(3)
                    for _ in range(n)])
    np.testing.assert_array_equal(got, want)


def test_upcoming_disturbances_are_zero_without_random_disturbances():
    env = gym.make("FlexSat-Vibration-v0")
    env.reset(seed=0)
    base = env.unwrapped
    np.testing.assert_array_equal(base.core.upcoming_disturbances(0, 10, base.np_random),
                                  np.zeros((10, 3)))
