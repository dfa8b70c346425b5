"""Reference trajectories of every registered id, for the bit-for-bit check of a refactor
(tests/test_envs_golden.py). ``python tests/golden.py`` rewrites tests/data/golden_trajectories.npz;
do that only when a change of behaviour is intended, and say so in CHANGELOG.
``python tests/golden.py --add ID [ID ...]`` adds the references of newly registered ids and
leaves every stored entry as it is."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

import flexsat_gym  # noqa: F401  (registers the ids)

PATH = Path(__file__).resolve().parent / "data" / "golden_trajectories.npz"
STEPS, N_VEC, SEED = 40, 3, 7


def flexsat_ids() -> list[str]:
    return sorted(i for i in gym.registry if i.startswith("FlexSat-"))


def actions(space) -> np.ndarray:
    """The same action sequence for every id of an action space: uniform in [-1, 1] from a fixed
    Generator (the body-torque ids share one; a reaction-wheel id has one entry per wheel), and
    for a ``MultiBinary`` space (on/off thrusters; batched, an integer ``Box``) the signs of those
    numbers as 0/1."""
    u = np.random.default_rng(12345).uniform(-1.0, 1.0, (STEPS, *space.shape))
    if isinstance(space, gym.spaces.MultiBinary) or np.issubdtype(space.dtype, np.integer):
        return (u > 0.0).astype(np.int8)
    return u.astype(np.float32)


def single(env_id: str) -> dict[str, np.ndarray]:
    env = gym.make(env_id)
    obs, _ = env.reset(seed=SEED)
    out = {"obs": [obs], "reward": [], "terminated": []}
    for a in actions(env.action_space):
        obs, r, term, trunc, _ = env.step(a)
        out["obs"].append(obs)
        out["reward"].append(r)
        out["terminated"].append(term)
        if term or trunc:
            break
    env.close()
    return {k: np.asarray(v) for k, v in out.items()}


def vector(env_id: str) -> dict[str, np.ndarray]:
    env = gym.make_vec(env_id, num_envs=N_VEC, vectorization_mode="vector_entry_point")
    obs, _ = env.reset(seed=SEED)
    out = {"obs": [obs], "reward": [], "terminated": []}
    for a in actions(env.action_space):
        obs, r, term, _, _ = env.step(a)
        out["obs"].append(obs)
        out["reward"].append(r)
        out["terminated"].append(term)
    env.close()
    return {k: np.asarray(v) for k, v in out.items()}


def record() -> dict[str, np.ndarray]:
    data = {}
    for env_id in flexsat_ids():
        for kind, fn in (("single", single), ("vector", vector)):
            for k, v in fn(env_id).items():
                data[f"{env_id}/{kind}/{k}"] = v
    return data


def add(env_ids: list[str]) -> dict[str, np.ndarray]:
    """The stored references plus those of ``env_ids`` (ids not stored yet)."""
    data = dict(np.load(PATH))
    for env_id in env_ids:
        if any(k.startswith(f"{env_id}/") for k in data):
            raise SystemExit(f"error: {env_id} is stored already (rewrite all to change it)")
        for kind, fn in (("single", single), ("vector", vector)):
            for k, v in fn(env_id).items():
                data[f"{env_id}/{kind}/{k}"] = v
    return data


if __name__ == "__main__":
    import sys

    PATH.parent.mkdir(exist_ok=True)
    ids = sys.argv[2:] if sys.argv[1:2] == ["--add"] else None
    np.savez_compressed(PATH, **(record() if ids is None else add(ids)))
    print(f"wrote {PATH}")
