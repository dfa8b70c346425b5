"""The names of the classical baselines and of the privileged policies, read from the registry of
:mod:`flexsat_gym.control` (``make_baseline`` builds them)."""

from __future__ import annotations

from flexsat_gym.control import BASELINES
from flexsat_gym.control.oracle import PRIVILEGED

__all__ = ["BASELINE_POLICIES", "PRIVILEGED_POLICIES", "TRUE_STATE_BASELINES",
           "NON_PRIVILEGED_CLASSICAL"]

#: the non-privileged baselines (zero, pd, lqr, lqg, shaped, mpc)
BASELINE_POLICIES = tuple(BASELINES)
#: privileged reference policies (flexsat_gym.control.oracle): the 100 of the normalised score,
#: never ranked as controllers
PRIVILEGED_POLICIES = tuple(PRIVILEGED)
#: baselines that read the true state rather than the env's sensors (full-state LQR)
TRUE_STATE_BASELINES = ("lqr",)
#: classical controllers that use only the env's sensors (the headroom is measured against them)
NON_PRIVILEGED_CLASSICAL = tuple(b for b in BASELINE_POLICIES
                                 if b != "zero" and b not in TRUE_STATE_BASELINES)
