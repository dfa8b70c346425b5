"""The reward (batched; the single env is a batch of one).  See :class:`RewardConfig`.

The reward of a step is the sum of six named terms, each a function below (the documented
formula, in numpy).  The env's step does not call these functions: it runs the compiled kernel
:func:`flexsat_gym.envs.step_kernels.reward_rows` (through :func:`reward_terms`, its array
interface), and ``tests/test_envs_reward_oracle.py`` checks that kernel against these formulas.

Every input is batched over envs (leading axis ``B``) and described once in
:class:`RewardInputs`; every term is dimensionless.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import step_kernels
from .config import RewardConfig

__all__ = ["REWARD_TERMS", "RewardInputs", "elastic_energy", "reward_terms",
           "pointing_term", "vibration_term", "effort_term", "action_rate_term", "settle_term",
           "termination_term", "reward_terms_reference", "propellant_term", "THRUSTER_TERMS"]

#: names of the terms in ``info["reward_terms"]``; they sum to the reward.
REWARD_TERMS = ("pointing", "vibration", "effort", "action_rate", "settle", "termination")
#: the extra term of envs with ``actuator.kind: thrusters`` (after the six)
THRUSTER_TERMS = ("propellant",)


@dataclass(frozen=True)
class RewardInputs:
    """What a step's reward depends on, for a batch of ``B`` envs.

    err: ``|e|`` (B,) [rad], the norm of the attitude error after the step;
    rate: ``|omega|`` (B,) [rad/s], the hub rate; energy: modal elastic energy ``E_el`` (B,) [J];
    strain: the true gauge strains (B, n_gauges) [m/m]; torque_frac: the applied torque over
    ``max_torque`` (B, 3) [-]; action, prev_action: this step's and the previous step's actions
    (B, 3) in [-1, 1]; terminated: (B,) bool, the step ends the episode."""

    err: np.ndarray
    rate: np.ndarray
    energy: np.ndarray
    strain: np.ndarray
    torque_frac: np.ndarray
    action: np.ndarray
    prev_action: np.ndarray
    terminated: np.ndarray


# --------------------------------------------------------------------------- the formulas
def pointing_term(cfg: RewardConfig, attitude_error: np.ndarray) -> np.ndarray:
    """``-pointing_weight * |e| / pointing_scale``: |e| [rad] over the scale [rad]."""
    return -cfg.pointing_weight * attitude_error / cfg.pointing_scale


def vibration_term(cfg: RewardConfig, energy: np.ndarray, strain: np.ndarray) -> np.ndarray:
    """``vibration = "modal_energy"``: ``-vibration_weight * E_el / energy_scale`` (E_el, the
    scale [J]); ``"strain"``: ``-vibration_weight * mean_g(eps_g²) / strain_scale²`` over the
    gauges (eps, the scale [m/m])."""
    if cfg.vibration == "modal_energy":
        return -cfg.vibration_weight * energy / cfg.energy_scale
    return -cfg.vibration_weight * np.mean(strain**2, axis=1) / cfg.strain_scale**2


def effort_term(cfg: RewardConfig, torque_fraction: np.ndarray) -> np.ndarray:
    """``-effort_weight * mean_axes((tau / max_torque)²)``: tau the applied torque [N m]."""
    return -cfg.effort_weight * np.mean(torque_fraction**2, axis=1)


def action_rate_term(cfg: RewardConfig, action: np.ndarray, prev_action: np.ndarray) -> np.ndarray:
    """``-action_rate_weight * mean_axes((a - a_prev)²)``, actions in [-1, 1]."""
    return -cfg.action_rate_weight * np.mean((action - prev_action) ** 2, axis=1)


def settle_term(cfg: RewardConfig, attitude_error: np.ndarray, rate: np.ndarray,
                energy: np.ndarray) -> np.ndarray:
    """``+settle_bonus`` while ``|e| < settle_angle`` [rad], ``|omega| < settle_rate`` [rad/s]
    and ``E_el < settle_energy`` [J] (all three, strictly), else 0."""
    settled = (attitude_error < cfg.settle_angle) & (rate < cfg.settle_rate) & (
        energy < cfg.settle_energy)
    return cfg.settle_bonus * settled


def termination_term(cfg: RewardConfig, terminated: np.ndarray) -> np.ndarray:
    """``-termination_penalty`` on a terminating step (structural limit, divergence), else 0."""
    return -cfg.termination_penalty * terminated


def propellant_term(cfg: RewardConfig, used: np.ndarray) -> np.ndarray:
    """``-propellant_weight * m_step / propellant_scale``: the propellant used in the step
    [kg] (B,) over the scale [kg] (thrusters only; the env computes it with this function)."""
    return -cfg.propellant_weight * np.asarray(used) / cfg.propellant_scale


def reward_terms_reference(cfg: RewardConfig, r: RewardInputs) -> dict[str, np.ndarray]:
    """The six terms of :data:`REWARD_TERMS` (each (B,)) by the formulas above; the reward is
    their sum in that order.  The readable reference of the compiled kernel (a test oracle)."""
    return {"pointing": pointing_term(cfg, r.err),
            "vibration": vibration_term(cfg, r.energy, r.strain),
            "effort": effort_term(cfg, r.torque_frac),
            "action_rate": action_rate_term(cfg, r.action, r.prev_action),
            "settle": settle_term(cfg, r.err, r.rate, r.energy),
            "termination": termination_term(cfg, r.terminated)}


# --------------------------------------------------------------------------- the compiled form
def _rows(a, n: int | None = None) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    return a if n is None else a.reshape(-1, n)


def elastic_energy(model, eta: np.ndarray, eta_dot: np.ndarray) -> np.ndarray:
    """Modal elastic energy [J] per row (B,), ``1/2 eta_dot^T Mee eta_dot + 1/2 eta^T K eta``
    (the quantity of :meth:`HybridModel.modal_energy`); ``eta``, ``eta_dot`` (B, N)."""
    N = model.n_elastic
    eta, ed = _rows(eta, N), _rows(eta_dot, N)
    out = np.empty(eta.shape[0])
    step_kernels.modal_energy(eta, ed, _rows(model.inv.Mee), _rows(model.inv.K), out)
    return out


def reward_terms(cfg: RewardConfig, r: RewardInputs) -> dict[str, np.ndarray]:
    """The named terms (each (B,)) as the env's step computes them (the compiled kernel)."""
    strain = _rows(r.strain)
    B = strain.shape[0]
    terms = np.empty((step_kernels.N_TERMS, B))
    step_kernels.reward_rows(
        step_kernels.reward_params(cfg, strain.shape[1]), _rows(r.err), _rows(r.rate),
        _rows(r.energy), strain, _rows(r.torque_frac, 3), np.ones(3), _rows(r.action, 3),
        _rows(r.prev_action, 3), np.ascontiguousarray(r.terminated, dtype=np.bool_), terms,
        np.empty(B))
    return dict(zip(REWARD_TERMS, terms, strict=True))
