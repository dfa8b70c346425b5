"""FlexSat tasks: starting states, targets and disturbances follow their configuration."""

from __future__ import annotations

import numpy as np
import pytest

from flexsat_gym.dynamics.rotations import quat_to_rotvec
from flexsat_gym.envs import FlexSatEnv


def test_vibration_start_energy_range_and_zero_momentum():
    env = FlexSatEnv(task={"kind": "vibration", "initial_elastic_energy": [0.01, 0.02]})
    for s in range(4):
        _, info = env.reset(seed=s)
        assert 0.01 - 1e-12 <= info["elastic_energy"] <= 0.02 + 1e-12
        p, H, _ = env.model.momenta(info["state"])
        np.testing.assert_allclose(p, 0.0, atol=1e-12)
        np.testing.assert_allclose(H, 0.0, atol=1e-12)
        np.testing.assert_allclose(info["attitude_error"], 0.0, atol=1e-15)


@pytest.mark.parametrize("axis", ["z", "random", [1.0, 1.0, 0.0]])
def test_slew_target_angle_and_axis(axis):
    env = FlexSatEnv(task={"kind": "slew", "angle_range_deg": [5.0, 7.0], "axis": axis})
    for s in range(5):
        _, info = env.reset(seed=s)
        rv = quat_to_rotvec(info["target_attitude"])
        ang = np.degrees(np.linalg.norm(rv))
        assert 5.0 - 1e-9 <= ang <= 7.0 + 1e-9
        if axis == "z":
            np.testing.assert_allclose(rv[:2], 0.0, atol=1e-15)
        elif axis != "random":
            np.testing.assert_allclose(abs(rv[0]), abs(rv[1]), rtol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(info["attitude_error"]), np.radians(ang),
                                   rtol=1e-9)


def test_disturbance_bias_noise_and_impulses():
    env = FlexSatEnv(task={"kind": "disturbance", "bias_torque_std": 0.05,
                           "noise_torque_std": 0.0, "impulse_rate": 2.0,
                           "impulse_range": [0.1, 0.2]})
    env.reset(seed=0)
    d = np.array([env.step(np.zeros(3))[4]["disturbance_torque"] for _ in range(200)])
    bias = np.median(d, axis=0)
    jumps = np.linalg.norm(d - bias, axis=1)
    hits = jumps > 1e-9
    assert 0.05 < hits.mean() < 0.2                     # p = rate * dt = 0.1 per step
    np.testing.assert_allclose(jumps[hits] * 0.05, np.clip(jumps[hits] * 0.05, 0.1, 0.2),
                               rtol=1e-9)               # angular impulse in range [N m s]
    quiet = FlexSatEnv(task={"kind": "disturbance", "bias_torque_std": 0.0,
                             "noise_torque_std": 0.0, "impulse_rate": 0.0})
    quiet.reset(seed=0)
    np.testing.assert_array_equal(quiet.step(np.zeros(3))[4]["disturbance_torque"], 0.0)


def test_noise_off_gives_exact_sensors_and_gyro_bias_when_on():
    env = FlexSatEnv(task="disturbance", sensors={"noise": False})
    obs, info = env.reset(seed=0)
    lay = env.observation_layout()
    np.testing.assert_array_equal(obs[lay["gyro"].slice], 0.0)
    noisy = FlexSatEnv(task="disturbance", sensors={"gyro_noise_std": 0.0,
                                                     "gyro_bias_walk": 0.0})
    obs, _ = noisy.reset(seed=0)
    bias = obs[lay["gyro"].slice] * lay["gyro"].scale
    assert np.all(np.abs(bias) > 0)
    obs2 = noisy.step(np.zeros(3))[0]
    x = noisy.state
    np.testing.assert_allclose(obs2[lay["gyro"].slice] * lay["gyro"].scale,
                               x[noisy.model.sl_omega] + bias, rtol=1e-5, atol=1e-9)


def test_cli_envs_lists_ids_and_layout(capsys):
    import argparse

    from flexsat_gym.cli.envs import add_commands

    parser = argparse.ArgumentParser()
    add_commands(parser.add_subparsers(dest="command"))

    def main(argv):
        args = parser.parse_args(argv)
        return args.func(args)

    assert main(["envs"]) == 0
    assert "FlexSat-Disturbance-v0" in capsys.readouterr().out
    assert main(["envs", "FlexSat-Slew-v0", "--yaml"]) == 0
    out = capsys.readouterr().out
    assert "previous_action" in out and "angle_range_deg" in out
