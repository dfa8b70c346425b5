"""The algorithms of ``flexsat train``: a table of name -> ``module:class``, resolved when a
class is needed (stable-baselines3 and sb3-contrib are the ``train`` extra).

``ars`` is :class:`flexsat_gym.agents.ars.PairedARS` (sb3-contrib's ARS with paired, batched
episodes); ``recurrent_ppo`` and ``tqc`` come from sb3-contrib, the others from
stable-baselines3."""

from __future__ import annotations

import importlib

from .errors import AgentsError, suggest

__all__ = ["ALGORITHMS", "ALGOS", "ALGO_ALIASES", "CONTRIB_ALGOS", "check_algo", "algo_class"]

#: algorithm name -> ``module:class`` of its implementation
ALGORITHMS = {
    "ppo": "stable_baselines3:PPO",
    "sac": "stable_baselines3:SAC",
    "td3": "stable_baselines3:TD3",
    "recurrent_ppo": "sb3_contrib:RecurrentPPO",
    "tqc": "sb3_contrib:TQC",
    "ars": "flexsat_gym.agents.ars:PairedARS",
}
#: the algorithm names, in the order the help lists them
ALGOS = tuple(ALGORITHMS)
#: the algorithms that need sb3-contrib
CONTRIB_ALGOS = ("recurrent_ppo", "tqc", "ars")
#: rl-baselines3-zoo's names for the same algorithms
ALGO_ALIASES = {"ppo_lstm": "recurrent_ppo"}


def check_algo(algo: str) -> str:
    """The algorithm's name (aliases resolved); AgentsError with a suggestion otherwise."""
    a = str(algo).lower()
    a = ALGO_ALIASES.get(a, a)
    if a not in ALGORITHMS:
        raise AgentsError(suggest(str(algo), ALGOS, "algorithm"))
    return a


def algo_class(algo: str):
    """The class implementing ``algo`` (imports the train extra)."""
    if algo in CONTRIB_ALGOS:
        try:
            importlib.import_module("sb3_contrib")
        except ImportError:
            raise AgentsError(f"--algo {algo}: needs sb3-contrib (pip install 'flexsat-gym[train]')") from None
    module, name = ALGORITHMS[algo].split(":")
    return getattr(importlib.import_module(module), name)
