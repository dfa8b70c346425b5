"""Reward terms (batched; the single env is a batch of one).  See :class:`RewardConfig`.

The formulas are compiled (:func:`flexsat_gym.envs.compiled.reward_rows`, the same code the
core's step runs); these functions are their array interface."""

from __future__ import annotations

import numpy as np

from . import compiled
from .config import RewardConfig

__all__ = ["REWARD_TERMS", "elastic_energy", "reward_terms"]

#: names of the terms in ``info["reward_terms"]``; they sum to the reward.
REWARD_TERMS = ("pointing", "vibration", "effort", "action_rate", "settle", "termination")


def _rows(a, n: int | None = None) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a if n is None else a.reshape(-1, n)


def elastic_energy(model, eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """Modal elastic energy [J] per row (B,), ``1/2 eta_dot^T Mee eta_dot + 1/2 eta^T K eta``
    (the quantity of :meth:`HybridModel.modal_energy`); ``eta``, ``eta_dot`` (B, N)."""
    N = model.n_elastic
    eta, ed = _rows(eta, N), _rows(eta_dot, N)
    out = np.empty(eta.shape[0])
    compiled.modal_energy(eta, ed, _rows(model.inv.Mee), _rows(model.inv.K), out)
    return out


def reward_terms(cfg: RewardConfig, err: np.ndarray, rate: np.ndarray, energy: np.ndarray,
                 strain: np.ndarray, torque_frac: np.ndarray, action: np.ndarray,
                 prev_action: np.ndarray, terminated: np.ndarray) -> dict[str, np.ndarray]:
    """Named terms (each (B,)).

    err: norm of the attitude error [rad]; rate: norm of omega [rad/s]; energy: elastic energy [J];
    strain: true gauge strains (B, n) [m/m]; torque_frac: applied torque / max_torque (B, 3);
    action, prev_action: (B, 3) in [-1, 1]; terminated: (B,) bool."""
    strain = _rows(strain)
    B = strain.shape[0]
    terms = np.empty((compiled.N_TERMS, B))
    compiled.reward_rows(compiled.reward_params(cfg, strain.shape[1]), _rows(err), _rows(rate),
                         _rows(energy), strain, _rows(torque_frac, 3), np.ones(3),
                         _rows(action, 3), _rows(prev_action, 3),
                         np.ascontiguousarray(terminated, dtype=np.bool_), terms, np.empty(B))
    return dict(zip(REWARD_TERMS, terms))
