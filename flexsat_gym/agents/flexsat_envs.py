"""The FlexSat env ids the agents accept (:func:`check_env_id`, with suggestions) and their native
vector env (:func:`make_vec`)."""

from __future__ import annotations

import gymnasium as gym

import flexsat_gym  # noqa: F401  (registers the ids)

from .errors import AgentsError, suggest

__all__ = ["flexsat_env_ids", "check_env_id", "make_vec"]


def flexsat_env_ids() -> list[str]:
    """The registered FlexSat env ids, sorted."""
    return sorted(k for k in gym.registry if k.startswith("FlexSat-"))


def check_env_id(env_id: str) -> str:
    """``env_id`` if it is a FlexSat env id; AgentsError with a suggestion otherwise."""
    ids = flexsat_env_ids()
    if env_id in ids:
        return env_id
    if env_id in gym.registry:
        raise AgentsError(f"env id {env_id!r} is registered but is not a FlexSat env; the agents "
                          f"scripts drive FlexSat envs: {', '.join(ids)}")
    raise AgentsError(suggest(env_id, ids, "env id"))


def make_vec(env_id: str, n: int, env_kwargs: dict | None = None):
    """``gym.make_vec(env_id, n, vectorization_mode="vector_entry_point", **env_kwargs)``: the
    native batched vector env; invalid settings are an AgentsError."""
    try:
        return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                            **(env_kwargs or {}))
    except ValueError as exc:
        raise AgentsError(f"{env_id}: invalid env settings: {exc}") from None
