"""Episode metrics of FlexSat rollouts: return, pointing error, settling time, root strain,
control effort.  Pure numpy, checked in the tests on synthetic signals with known answers.

Settling time (:func:`settling_time`): the first time ``t_k`` after which, for every later
sample, the pointing error is within ``pointing_tol`` [rad] *and* the vibration measure
(elastic energy [J] by default) is below ``vibration_tol``.  ``None`` when the last sample
violates either (the episode never settles); 0 when no sample violates.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

#: default pointing tolerance [rad] for settling: 0.01 deg (36 arcsec)
POINTING_TOL_RAD = float(np.radians(0.01))
#: default elastic-energy threshold [J] for settling (the reward's energy scale E_ref)
ENERGY_TOL_J = 1e-2


@dataclass
class Trajectory:
    """One episode, sampled after every step: ``time`` [s] (T,), ``attitude_error`` [rad]
    (T, 3) rotation vector, ``elastic_energy`` [J] (T,), ``strain`` [m/m] (T, G),
    ``torque`` [N m] (T, 3), ``reward`` (T,)."""

    time: np.ndarray
    attitude_error: np.ndarray
    elastic_energy: np.ndarray
    strain: np.ndarray
    torque: np.ndarray
    reward: np.ndarray
    terminated: bool = False
    reason: str = ""


def settling_time(t, pointing_error, vibration, pointing_tol: float = POINTING_TOL_RAD,
                  vibration_tol: float = ENERGY_TOL_J) -> float | None:
    """See the module docstring.  ``pointing_error`` (T,) [rad] (norm), ``vibration`` (T,)."""
    t = np.asarray(t, dtype=float)
    bad = (np.asarray(pointing_error, dtype=float) > pointing_tol) | \
          (np.asarray(vibration, dtype=float) > vibration_tol) | \
          ~np.isfinite(pointing_error) | ~np.isfinite(vibration)
    if len(t) == 0 or bad[-1]:
        return None
    if not bad.any():
        return float(t[0]) if len(t) else None
    last = int(np.flatnonzero(bad)[-1])
    return float(t[last + 1])


def root_strain_columns(labels) -> list[int]:
    """Indices of the root gauges (station 0) among gauge labels; all when none is marked."""
    idx = [i for i, lab in enumerate(labels or []) if _station(lab) == 0.0]
    return idx or list(range(len(labels or [])))


def _station(label: str):
    m = re.search(r"(?:@|x=|s=|station[ =]?)\s*([0-9.]+)", str(label))
    if m:
        try:
            return float(m.group(1).rstrip("."))
        except ValueError:
            return None
    return 0.0 if "root" in str(label).lower() else None


def episode_metrics(tr: Trajectory, root_cols=None, pointing_tol: float = POINTING_TOL_RAD,
                    energy_tol: float = ENERGY_TOL_J) -> dict:
    err = np.linalg.norm(np.asarray(tr.attitude_error, dtype=float).reshape(len(tr.time), -1), axis=1)
    strain = np.asarray(tr.strain, dtype=float).reshape(len(tr.time), -1)
    root = strain[:, root_cols] if root_cols is not None and strain.shape[1] else strain
    torque = np.asarray(tr.torque, dtype=float)
    return {
        "return": float(np.sum(tr.reward)),
        "length": int(len(tr.time)),
        "duration_s": float(tr.time[-1]) if len(tr.time) else 0.0,
        "terminated": bool(tr.terminated),
        "reason": tr.reason,
        "settling_time_s": settling_time(tr.time, err, tr.elastic_energy, pointing_tol, energy_tol),
        "final_pointing_error_rad": float(err[-1]),
        "rms_pointing_error_rad": float(np.sqrt(np.mean(err ** 2))),
        "max_pointing_error_rad": float(err.max()),
        "peak_root_strain": float(np.abs(root).max()) if root.size else 0.0,
        "rms_root_strain": float(np.sqrt(np.mean(root ** 2))) if root.size else 0.0,
        "final_elastic_energy_j": float(tr.elastic_energy[-1]),
        "rms_torque_nm": float(np.sqrt(np.mean(np.sum(torque ** 2, axis=1)))),
        "control_effort_nms": float(np.sum(np.linalg.norm(torque, axis=1)) * (
            float(tr.time[1] - tr.time[0]) if len(tr.time) > 1 else 0.0)),
    }


def aggregate(rows: list[dict]) -> dict:
    """Means over episodes (settling: mean over the episodes that settle, ``None`` if none does,
    with the fraction that settled)."""
    rets = np.array([r["return"] for r in rows], dtype=float)
    settle = [r["settling_time_s"] for r in rows if r["settling_time_s"] is not None]
    out = {
        "episodes": len(rows),
        "mean_return": float(rets.mean()),
        "std_return": float(rets.std()),
        "mean_settling_time_s": float(np.mean(settle)) if settle else None,
        "settled_fraction": len(settle) / len(rows) if rows else 0.0,
        "terminated_fraction": float(np.mean([r["terminated"] for r in rows])),
    }
    for key in ("final_pointing_error_rad", "final_elastic_energy_j", "control_effort_nms"):
        out[key] = float(np.mean([r[key] for r in rows]))
    for key in ("max_pointing_error_rad", "peak_root_strain"):      # worst episode
        out[key] = float(np.max([r[key] for r in rows]))
    for key in ("rms_pointing_error_rad", "rms_root_strain", "rms_torque_nm"):   # RMS over all episodes
        out[key] = float(np.sqrt(np.mean(np.square([r[key] for r in rows]))))
    return out


def normalized_score(ret: float, zero_return: float, oracle_return: float) -> float | None:
    """``100 (R - R_zero) / (R_oracle - R_zero)`` (as Atari / D4RL normalise): 0 is zero
    torque, 100 the privileged oracle, on the same episodes.  ``None`` when the oracle is no
    better than zero torque (the scale is undefined), never NaN."""
    span = float(oracle_return) - float(zero_return)
    if not np.isfinite(span) or span <= 1e-12 * max(abs(float(zero_return)), 1.0):
        return None
    return float(100.0 * (float(ret) - float(zero_return)) / span)
