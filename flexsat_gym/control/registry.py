"""The one registry of controllers by name: :func:`make_baseline` and :data:`BASELINES` (the
classical baselines and ``mpc``), plus the privileged ``oracle`` (built by name, never listed
among the baselines)."""

from __future__ import annotations

import difflib

from .allocation import WheelAllocatedController
from .baselines import (
    LQGController,
    LQRController,
    PDController,
    ShapedSlewController,
    ZeroController,
)
from .controller import Controller, base_env
from .modulation import ThrusterModulatedController
from .mpc import MPCController
from .oracle import PRIVILEGED, make_oracle

__all__ = ["BASELINES", "make_baseline"]

#: name -> controller class of every non-privileged baseline (the names every command accepts)
BASELINES = {"zero": ZeroController, "pd": PDController, "lqr": LQRController,
             "lqg": LQGController, "shaped": ShapedSlewController, "mpc": MPCController}


def make_baseline(name: str, env, **kwargs) -> Controller:
    """A baseline controller for ``env`` (single or vector FlexSat env) by name; ``kwargs``: the
    controller's options (e.g. ``mpc_horizon``, ``mpc_replan_every`` for ``mpc``).  On an env
    with ``actuator.kind: reaction_wheels`` the baseline's body torque is allocated to the wheels
    (:class:`flexsat_gym.control.allocation.WheelAllocatedController`; keywords ``null_gain``,
    ``null_share`` go to its allocation), except ``mpc``'s, which plans the wheels' torques
    itself (:mod:`flexsat_gym.control.mpc`).  On an env with ``actuator.kind: thrusters`` every
    baseline's body torque (``mpc``'s too: its torque box is the hub thrusters' duty-cycle
    relaxation) is allocated to thruster duty cycles and, with on/off commands, PWPF-modulated
    (:class:`flexsat_gym.control.modulation.ThrusterModulatedController`; keywords
    ``appendage_weight``, ``modulator``, ``propellant_ref``)."""
    if name in PRIVILEGED:   # flexsat_gym.control.oracle; never ranked as a controller
        return make_oracle(env, **kwargs)
    if name not in BASELINES:
        hint = difflib.get_close_matches(name, [*BASELINES, *PRIVILEGED], n=1)
        extra = f"; did you mean {hint[0]!r}?" if hint else ""
        raise ValueError(f"baseline: expected one of {sorted(BASELINES)}, found {name!r}{extra}")
    kind = getattr(base_env(env).config.actuator, "kind", "torque")
    if kind == "thrusters":
        opts = {k: kwargs.pop(k) for k in ("appendage_weight", "modulator", "propellant_ref")
                if k in kwargs}
        if name == "mpc":    # it plans the thrusters' duty cycles itself, on the env
            return ThrusterModulatedController(env, lambda view: MPCController(env, **kwargs), **opts)
        return ThrusterModulatedController(env, lambda view: BASELINES[name](view, **kwargs), **opts)
    if kind == "reaction_wheels" and name != "mpc":
        # the baseline computes body torque; the allocation maps it to wheel commands
        opts = {k: kwargs.pop(k) for k in ("null_gain", "null_share") if k in kwargs}
        return WheelAllocatedController(env, lambda view: BASELINES[name](view, **kwargs), **opts)
    return BASELINES[name](env, **kwargs)
