"""Classical baseline controllers designed from the linearised hybrid model.

``make_baseline(name, env)`` with ``name`` in ``zero``, ``pd``, ``lqr``, ``lqg``, ``shaped``,
``mpc`` (and the privileged ``oracle``); each has the stable-baselines3 ``predict(obs, state,
episode_start, deterministic)`` signature.
"""

from .baselines import (
    LQGController,
    LQRController,
    PDController,
    ShapedSlewController,
    ZeroController,
    shaper_impulses,
)
from .controller import Controller
from .design import DesignModel, design_model, dlqr, first_flexible_mode, kalman_gain
from .mpc import MPCController
from .registry import BASELINES, make_baseline

__all__ = ["BASELINES", "Controller", "LQGController", "LQRController", "MPCController",
           "PDController", "ShapedSlewController", "ZeroController", "make_baseline",
           "shaper_impulses", "DesignModel", "design_model", "dlqr", "first_flexible_mode",
           "kalman_gain"]
