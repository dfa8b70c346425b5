"""The two layouts of the env's ``info``: ``info_format="nested"`` (default) or ``"flat"``.

``"nested"`` keeps the reward terms in ``info["reward_terms"]`` (a dict), the episode's model
parameters in ``info["physics"]`` (after a reset) and the end-of-episode reason as a string in
``info["reason"]`` (with ``info["reason_detail"]`` where there is one).

``"flat"`` has the same content with every value numeric and no nested dict, the layout
gymnasium's MuJoCo envs use (``reward_forward``, ``reward_ctrl`` in hopper_v5) and the one
TorchRL's automatic info reader for batched gym envs can type (``GymEnv(id, num_envs=N)``: it
cannot register nested dicts or strings):

* the same keys after every reset and every step (TorchRL swaps the last info of an ended
  episode into its rollout key by key);
* ``reward_<term>`` for each reward term (they still sum to the reward);
* ``physics_<field>`` for each model parameter of the episode, after every reset and step;
* ``reason_code``: the index of the reason in :data:`TERMINATION_REASONS` (0: none);
* left out: ``reason_detail`` (a sentence) and ``fastest_rate`` (a step-only divergence
  diagnostic): read them in the nested layout.
"""

from __future__ import annotations

import numpy as np

__all__ = ["INFO_FORMATS", "TERMINATION_REASONS", "check_info_format", "flat_info"]

#: accepted values of the ``info_format`` keyword of the single and the vector env
INFO_FORMATS = ("nested", "flat")

#: ``info["reason"]`` values; ``info["reason_code"]`` (flat layout) is the index in this tuple
TERMINATION_REASONS = ("", "structural_limit", "integrator_unstable")

_PREFIX = {"reward_terms": "reward_", "physics": "physics_"}


def check_info_format(value) -> str:
    if value not in INFO_FORMATS:
        raise ValueError(f"info_format: expected one of {', '.join(map(repr, INFO_FORMATS))}, "
                         f"found {value!r}")
    return value


def reason_codes(reason: np.ndarray) -> np.ndarray:
    """``TERMINATION_REASONS`` index of each reason in an object array of strings."""
    codes = np.zeros(len(reason), dtype=np.int64)
    for c, name in enumerate(TERMINATION_REASONS[1:], start=1):
        codes[reason == name] = c
    unknown = (codes == 0) & (reason != "")
    if unknown.any():
        raise ValueError(f"no reason code for {reason[unknown][0]!r}: add it to "
                         f"TERMINATION_REASONS")
    return codes


def flat_info(info: dict, physics: dict) -> dict:
    """The flat layout of a batched info of the core (nested layout, without ``physics``) and
    the batch's model parameters ``physics`` (each a (B,) array)."""
    out = {}
    for k, v in info.items():
        if k == "reward_terms":
            out.update({"reward_" + n: t for n, t in v.items()})
        elif k == "reason":
            out["reason_code"] = reason_codes(v)
        elif k not in ("reason_detail", "fastest_rate"):
            out[k] = v
    out.update({"physics_" + n: p for n, p in physics.items()})
    return out
