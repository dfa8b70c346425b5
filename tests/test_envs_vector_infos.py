"""The native vector env's infos are those of ``SyncVectorEnv`` over the single env, key by key
(values, dtypes, shapes, ``_key`` masks), in every autoreset mode; gymnasium's vector wrappers
run on it (issue 10, failures 1 and 2)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import flexsat_gym  # noqa: F401
from flexsat_gym.envs import FlexSatVectorEnv

N, MAX_STEPS, STEPS = 3, 4, 11
#: a strain limit the random torques exceed within a few steps: terminations (with a
#: ``reason_detail``) mix with truncations
KW = {"reward": {"max_strain": 2e-6}}


def assert_infos_equal(a: dict, b: dict, where: str = "info") -> None:
    """Same keys, types, shapes, dtypes and values (floats to 1e-9 relative)."""
    assert set(a) == set(b), f"{where}: keys differ: {sorted(set(a) ^ set(b))}"
    for k in a:
        x, y = a[k], b[k]
        at = f"{where}[{k!r}]"
        if isinstance(y, dict):
            assert isinstance(x, dict), at
            assert_infos_equal(x, y, at)
            continue
        assert type(x) is type(y), f"{at}: {type(x)} != {type(y)}"
        assert x.shape == y.shape and x.dtype == y.dtype, \
            f"{at}: {x.shape} {x.dtype} != {y.shape} {y.dtype}"
        if x.dtype == object:
            for u, v in zip(x, y, strict=True):
                if isinstance(v, np.ndarray):
                    np.testing.assert_allclose(u, v, rtol=1e-6, atol=1e-7, err_msg=at)
                else:
                    assert u == v, f"{at}: {u!r} != {v!r}"
        else:
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-12, err_msg=at)


def _pair(mode: AutoresetMode, env_id="FlexSat-Vibration-v0", **kw):
    native = gym.make_vec(env_id, num_envs=N, vectorization_mode="vector_entry_point",
                          autoreset_mode=mode, max_episode_steps=MAX_STEPS,
                          **kw)
    sync = SyncVectorEnv([lambda: gym.make(env_id, max_episode_steps=MAX_STEPS, **kw)
                          for _ in range(N)], autoreset_mode=mode)
    return native, sync


@pytest.mark.parametrize("info_format", ["nested", "flat"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP,
                                  AutoresetMode.DISABLED])
def test_infos_equal_sync_vector_env_key_by_key(mode, info_format):
    native, sync = _pair(mode, info_format=info_format, **KW)
    assert native.unwrapped.autoreset_mode == mode == native.metadata["autoreset_mode"]
    o1, i1 = native.reset(seed=5)
    o2, i2 = sync.reset(seed=5)
    assert_infos_equal(i1, i2, "reset")
    np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-7)
    acts = np.random.default_rng(1).uniform(-1, 1, (STEPS, N, 3)).astype(np.float32)
    seen = set()
    for t, a in enumerate(acts):
        r1, r2 = native.step(a), sync.step(a)
        for x, y in zip(r1[:4], r2[:4], strict=True):
            np.testing.assert_allclose(x, y, rtol=1e-6, atol=1e-7)
        assert_infos_equal(r1[4], r2[4], f"step {t}")
        seen |= set(r1[4]) | {f"final_info/{k}" for k in r1[4].get("final_info", {})}
        done = r1[2] | r1[3]
        if mode == AutoresetMode.DISABLED and done.any():
            with pytest.raises(RuntimeError, match="reset_mask"):
                native.step(a)
            o1, i1 = native.reset(options={"reset_mask": done})
            o2, i2 = sync.reset(options={"reset_mask": done.copy()})
            assert_infos_equal(i1, i2, f"masked reset {t}")
            np.testing.assert_allclose(o1, o2, rtol=1e-6, atol=1e-7)
    # the rollout exercised terminations with details, truncations and resets inside steps
    final = "final_info/" if mode == AutoresetMode.SAME_STEP else ""
    flat = info_format == "flat"
    assert final + ("reason_code" if flat else "reason_detail") in seen
    if mode != AutoresetMode.DISABLED:
        assert ("physics_hub_inertia_scale" if flat else "physics") in seen
    if mode == AutoresetMode.SAME_STEP:
        assert "final_info" in seen and "final_obs" in seen


def test_final_info_is_one_batched_dict():
    native, _ = _pair(AutoresetMode.SAME_STEP, "FlexSat-Slew-v0")
    native.reset(seed=0)
    for _ in range(MAX_STEPS):
        *_, info = native.step(np.zeros((N, 3), np.float32))
    fi = info["final_info"]
    assert info["_final_info"].all() and isinstance(fi, dict)
    assert fi["reward_terms"]["pointing"].shape == (N,) and fi["reward_terms"]["_pointing"].all()
    assert info["physics"]["hub_inertia_scale"].tolist() == [1.0] * N


def test_reset_mask_resets_only_the_masked_envs():
    venv = FlexSatVectorEnv(num_envs=N, task="slew", autoreset_mode="disabled")
    obs, _ = venv.reset(seed=0)
    for _ in range(3):
        obs, *_ = venv.step(np.full((N, 3), 0.5, np.float32))
    x = venv.state
    mask = np.array([False, True, False])
    obs2, info = venv.reset(seed=10, options={"reset_mask": mask})
    np.testing.assert_array_equal(obs2[[0, 2]], obs[[0, 2]])
    np.testing.assert_array_equal(venv.state[[0, 2]], x[[0, 2]])
    assert info["_state"].tolist() == [False, True, False]
    single = gym.make("FlexSat-Slew-v0")
    sobs, _ = single.reset(seed=11)
    np.testing.assert_allclose(obs2[1], sobs, rtol=1e-6, atol=1e-7)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.zeros(N, dtype=bool)})
    with pytest.raises(ValueError, match="autoreset_mode"):
        FlexSatVectorEnv(num_envs=1, autoreset_mode="sometimes")


def test_gymnasium_vector_wrappers_run_on_it():
    from gymnasium.wrappers.vector import DictInfoToList, NormalizeObservation, RecordEpisodeStatistics

    venv = gym.make_vec("FlexSat-Slew-v0", num_envs=N, vectorization_mode="vector_entry_point",
                        max_episode_steps=MAX_STEPS)
    env = DictInfoToList(RecordEpisodeStatistics(NormalizeObservation(venv)))
    obs, infos = env.reset(seed=0)
    assert isinstance(infos, list) and len(infos) == N and "physics" in infos[0]
    assert set(infos[0]["physics"]) >= {"hub_inertia_scale", "damping_ratio"}
    episodes = []
    for _ in range(MAX_STEPS):
        obs, r, te, tr, infos = env.step(np.zeros((N, 3), np.float32))
        episodes += [i["episode"] for i in infos if "episode" in i]
    assert len(episodes) == N and all(int(e["l"]) == MAX_STEPS for e in episodes)
    assert all(np.isfinite(float(e["r"])) and float(e["r"]) < 0 for e in episodes)
    assert isinstance(infos[0]["reward_terms"]["pointing"], float)
