"""Reward terms (batched; the single env is a batch of one).  See :class:`RewardConfig`."""

from __future__ import annotations

import numpy as np

from .config import RewardConfig

__all__ = ["REWARD_TERMS", "elastic_energy", "reward_terms"]

#: names of the terms in ``info["reward_terms"]``; they sum to the reward.
REWARD_TERMS = ("pointing", "vibration", "effort", "action_rate", "settle", "termination")


def elastic_energy(model, eta: np.ndarray, eta_dot: np.ndarray):
    """Modal elastic energy [J] per row (B,): :meth:`HybridModel.modal_energy`."""
    return model.modal_energy(eta, eta_dot)


def reward_terms(cfg: RewardConfig, err: np.ndarray, rate: np.ndarray, energy: np.ndarray,
                 strain: np.ndarray, torque_frac: np.ndarray, action: np.ndarray,
                 prev_action: np.ndarray, terminated: np.ndarray) -> dict[str, np.ndarray]:
    """Named terms (each (B,)).

    err: norm of the attitude error [rad]; rate: norm of omega [rad/s]; energy: elastic energy [J];
    strain: true gauge strains (B, n) [m/m]; torque_frac: applied torque / max_torque (B, 3);
    action, prev_action: (B, 3) in [-1, 1]; terminated: (B,) bool."""
    if cfg.vibration == "modal_energy":
        vib = -cfg.vibration_weight * energy / cfg.energy_scale
    else:
        vib = (-cfg.vibration_weight / cfg.strain_scale ** 2 / strain.shape[1]) * np.einsum(
            "ij,ij->i", strain, strain)
    settled = (err < cfg.settle_angle) & (rate < cfg.settle_rate) & (energy < cfg.settle_energy)
    da = action - prev_action
    return {
        "pointing": -cfg.pointing_weight * err / cfg.pointing_scale,
        "vibration": vib,
        "effort": (-cfg.effort_weight / 3.0) * np.einsum("ij,ij->i", torque_frac, torque_frac),
        "action_rate": (-cfg.action_rate_weight / 3.0) * np.einsum("ij,ij->i", da, da),
        "settle": cfg.settle_bonus * settled,
        "termination": -cfg.termination_penalty * terminated,
    }
