"""Episode metrics on synthetic signals with known answers."""

import numpy as np
import pytest

from flexsat_gym.agents.metrics import (
    ENERGY_TOL_J,
    POINTING_TOL_RAD,
    Trajectory,
    aggregate,
    episode_metrics,
    root_strain_columns,
    settling_time,
)


def test_settling_time_of_a_decaying_signal():
    dt, tau, e0, tol = 0.05, 2.0, 1e-2, 1e-4
    t = np.arange(1, 601) * dt
    err = e0 * np.exp(-t / tau)
    t_cross = tau * np.log(e0 / tol)                       # 9.21 s
    expect = t[np.searchsorted(-err, -tol, side="left")]  # first sample at or below tol
    got = settling_time(t, err, np.zeros_like(t), pointing_tol=tol, vibration_tol=1.0)
    assert got == pytest.approx(expect)
    assert abs(got - t_cross) <= dt


def test_settling_needs_both_and_staying():
    t = np.arange(10, dtype=float)
    err = np.array([5, 0, 0, 5, 0, 0, 0, 0, 0, 0], dtype=float)   # re-enters once at t=3
    vib = np.array([9, 9, 9, 9, 9, 9, 0, 0, 0, 0], dtype=float)   # energy settles at t=6
    assert settling_time(t, err, np.zeros(10), 1.0, 1.0) == 4.0
    assert settling_time(t, err, vib, 1.0, 1.0) == 6.0
    assert settling_time(t, np.zeros(10), np.zeros(10), 1.0, 1.0) == 0.0
    err[-1] = 2.0
    assert settling_time(t, err, vib, 1.0, 1.0) is None            # ends outside: never settles
    assert settling_time(t, np.full(10, np.nan), vib, 1.0, 1.0) is None


def test_root_strain_columns_from_gauge_labels():
    labels = ("wing_+x@0L/e2", "wing_+x@0L/e3", "wing_+x@0.5L/e2", "wing_-x@0L/e2", "wing_-x@0.5L/e3")
    assert root_strain_columns(labels) == [0, 1, 3]
    assert root_strain_columns(("a@0.5L/e2", "b@0.7L/e2")) == [0, 1]    # no root gauge: all


def test_episode_metrics_known_values():
    T = 100
    t = np.arange(1, T + 1) * 0.1
    att = np.zeros((T, 3))
    att[:, 2] = np.where(t < 5.0, 1e-2, 1e-5)                  # inside 0.01 deg from t = 5 s
    torque = np.tile([0.3, 0.0, 0.4], (T, 1))                   # |tau| = 0.5 N m
    strain = np.zeros((T, 2))
    strain[10, 0] = -3e-5                                        # root peak
    strain[20, 1] = 9e-5                                         # mid-span: not a root gauge
    tr = Trajectory(time=t, attitude_error=att, elastic_energy=np.full(T, 1e-3), strain=strain,
                    torque=torque, reward=np.full(T, -0.5))
    m = episode_metrics(tr, root_cols=[0])
    assert m["return"] == pytest.approx(-50.0)
    assert m["settling_time_s"] == pytest.approx(5.0)
    assert m["rms_torque_nm"] == pytest.approx(0.5)
    assert m["peak_root_strain"] == pytest.approx(3e-5)
    assert m["final_pointing_error_rad"] == pytest.approx(1e-5)
    assert m["rms_pointing_error_rad"] == pytest.approx(np.sqrt(0.5 * 1e-4 + 0.5 * 1e-10), rel=0.03)
    assert m["control_effort_nms"] == pytest.approx(0.5 * T * 0.1)
    # energy above the threshold all along: never settles
    tr.elastic_energy = np.full(T, 2 * ENERGY_TOL_J)
    assert episode_metrics(tr, [0])["settling_time_s"] is None
    assert POINTING_TOL_RAD == pytest.approx(np.radians(0.01))


def test_aggregate_settling_over_the_episodes_that_settle():
    base = {"terminated": False, "final_pointing_error_rad": 0.0, "final_elastic_energy_j": 0.0,
            "control_effort_nms": 0.0, "max_pointing_error_rad": 0.0, "peak_root_strain": 1.0,
            "rms_pointing_error_rad": 3.0, "rms_root_strain": 0.0, "rms_torque_nm": 4.0}
    rows = [{**base, "return": -1.0, "settling_time_s": 2.0}, {**base, "return": -3.0, "settling_time_s": None},
            {**base, "return": -2.0, "settling_time_s": 4.0, "peak_root_strain": 2.0}]
    a = aggregate(rows)
    assert a["episodes"] == 3
    assert a["mean_return"] == pytest.approx(-2.0)
    assert a["std_return"] == pytest.approx(np.std([-1, -3, -2]))
    assert a["mean_settling_time_s"] == pytest.approx(3.0)
    assert a["settled_fraction"] == pytest.approx(2 / 3)
    assert a["peak_root_strain"] == 2.0
    assert a["rms_torque_nm"] == pytest.approx(4.0)
    assert aggregate([{**base, "return": 0.0, "settling_time_s": None}])["mean_settling_time_s"] is None
