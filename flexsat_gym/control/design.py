"""Linear design models for the classical baselines, from :meth:`HybridModel.linearize`.

The controllers act on the attitude/elastic subsystem ``z = [e (3), omega (3), eta (N),
eta_dot (N)]`` of the linearised state ``[R, e, V, omega, eta, eta_dot]`` at rest: at rest the
translation (R, V) is driven by the torque but never feeds back into z (no gyroscopic or
gravity coupling), so dropping it is exact (a test checks the zero block).  The env holds the
torque over each control step, so the design model is the exact zero-order-hold discretisation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, solve_discrete_are

from flexsat_gym.dynamics import HybridModel

__all__ = ["DesignModel", "design_model", "dlqr", "kalman_gain", "first_flexible_mode"]


@dataclass(frozen=True)
class DesignModel:
    """ZOH-discretised attitude/elastic subsystem ``z+ = Ad z + Bd tau`` (tau in N m)."""

    A: np.ndarray          # continuous (nz, nz)
    B: np.ndarray          # continuous (nz, 3)
    Ad: np.ndarray
    Bd: np.ndarray
    dt: float
    n_elastic: int
    idx: np.ndarray        # rows of z in the linearize layout

    @property
    def nz(self) -> int:
        return self.A.shape[0]


def design_model(model: HybridModel, dt: float | None = None) -> DesignModel:
    """Linearise ``model`` at rest and discretise with a zero-order hold of ``dt`` [s]."""
    dt = model.dt if dt is None else float(dt)
    A, B = model.linearize(model.state())
    N = model.n_elastic
    idx = np.r_[3:6, 9:12, 12:12 + 2 * N]
    trans = np.r_[0:3, 6:9]
    coupling = np.abs(A[np.ix_(idx, trans)]).max() if N or True else 0.0
    if coupling > 1e-9 * max(1.0, np.abs(A).max()):
        raise ValueError("design_model: translation feeds back into the attitude/elastic subsystem "
                         f"(max |coupling| {coupling:.3g}); expected a linearisation at rest")
    Ar, Br = A[np.ix_(idx, idx)], B[idx]
    n = Ar.shape[0]
    Mx = np.zeros((n + 3, n + 3))
    Mx[:n, :n], Mx[:n, n:] = Ar * dt, Br * dt
    E = expm(Mx)
    return DesignModel(Ar, Br, E[:n, :n], E[:n, n:], dt, N, idx)


def dlqr(Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Discrete LQR gain K (u = -K z) minimising sum z^T Q z + u^T R u."""
    P = solve_discrete_are(Ad, Bd, Q, R)
    return np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


def kalman_gain(Ad: np.ndarray, C: np.ndarray, W: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Steady-state gain L of the predictor–corrector Kalman filter
    ``z- = Ad z + Bd u``, ``z = z- + L (y - C z-)`` for process noise W and measurement noise V."""
    P = solve_discrete_are(Ad.T, C.T, W, V)          # a-priori covariance
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + V)


def first_flexible_mode(model: HybridModel, axis: np.ndarray, rel_threshold: float = 0.05):
    """Lowest free-free mode that a torque about ``axis`` excites and that shows in the rate
    about ``axis``: returns ``(omega_n [rad/s], zeta [-])``.

    Each elastic eigenpair of the rest linearisation gets a residue ``|c_w v| |w_l B axis|``
    (rate observability x torque controllability); the lowest-frequency pair whose residue is at
    least ``rel_threshold`` of the largest is the one an input shaper must cancel."""
    A, B = model.linearize(model.state())
    ev, V = np.linalg.eig(A)
    W = np.linalg.inv(V)
    axis = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    sel = ev.imag > 1e-6
    res = np.abs(axis @ V[9:12][:, sel]) * np.abs(W[sel] @ (B @ axis))
    if res.size == 0:
        raise ValueError("first_flexible_mode: the model has no elastic modes")
    lam = ev[sel]
    ok = res >= rel_threshold * res.max()
    j = np.argmin(np.where(ok, np.abs(lam), np.inf))
    wn = float(np.abs(lam[j]))
    return wn, float(-lam[j].real / wn)
