"""Fitting gymnasium's conventions: unknown keywords are a TypeError (TorchRL probes for one),
``check_env`` passes with and without the ``viz`` extra (issue 10, failures 2 and 5); the flat
info layout that TorchRL's batched info reader can type."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pytest

import flexsat_gym  # noqa: F401
from flexsat_gym.envs import REWARD_TERMS, ConfigError, FlexSatVectorEnv
from flexsat_gym.envs.info_format import TERMINATION_REASONS


@pytest.mark.parametrize("make", [
    lambda **kw: gym.make("FlexSat-Vibration-v0", **kw),
    lambda **kw: gym.make_vec("FlexSat-Vibration-v0", num_envs=2,
                              vectorization_mode="vector_entry_point", **kw),
    lambda **kw: FlexSatVectorEnv(num_envs=2, **kw),
])
def test_unknown_keyword_is_a_type_error(make):
    with pytest.raises(TypeError, match="got an unexpected keyword argument 'frameskip'"):
        make(frameskip=4)
    with pytest.raises(ConfigError, match="noise"):        # a bad value in a known section
        make(sensors={"noise": "loud"})
    with pytest.raises(ConfigError):                      # an unknown key in a known section
        make(sensors={"nosie": False})


def test_check_env_passes_with_the_viz_extra():
    pytest.importorskip("rerun")
    from gymnasium.utils.env_checker import check_env

    env = gym.make("FlexSat-Slew-v0")
    assert env.metadata["render_modes"] == ["rgb_array", "rerun"]
    check_env(env.unwrapped, skip_render_check=False)


def test_check_env_passes_without_the_viz_extra():
    code = textwrap.dedent("""
        import sys, importlib.abc, warnings

        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == "rerun" or name.startswith(("rerun.", "rerun_")):
                    raise ModuleNotFoundError(f"No module named {name!r}", name=name)
                return None

        sys.meta_path.insert(0, Block())
        import importlib.util
        importlib.util.find_spec = lambda name, *a, _f=importlib.util.find_spec: (
            None if name == "rerun" else _f(name, *a))
        import gymnasium as gym, flexsat_gym
        from gymnasium.utils.env_checker import check_env
        env = gym.make("FlexSat-Vibration-v0")
        assert env.metadata["render_modes"] == ["rgb_array"], env.metadata
        check_env(env.unwrapped, skip_render_check=False)
        try:
            gym.make("FlexSat-Vibration-v0", render_mode="rerun").reset()
        except ImportError as exc:
            print("HINT", exc)
        print("OK")
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "OK" in out.stdout and "HINT" in out.stdout and "flexsat-gym[viz]" in out.stdout


def _numbers_only(info: dict) -> bool:
    return all(isinstance(v, (int, float, np.ndarray)) and not isinstance(v, bool)
               and (not isinstance(v, np.ndarray) or v.dtype.kind in "fiu") for v in info.values())


def test_flat_info_has_the_nested_content_as_numbers_with_the_same_keys_every_step():
    """``info_format="flat"``: what TorchRL's batched info reader can type (issue 10)."""
    kw = {"reward": {"max_strain": 2e-6}}          # the random torques end it at the limit
    flat = gym.make("FlexSat-Vibration-v0", info_format="flat", **kw)
    nested = gym.make("FlexSat-Vibration-v0", **kw)
    _, f0 = flat.reset(seed=3)
    _, n0 = nested.reset(seed=3)
    keys = set(f0)
    assert _numbers_only(f0) and {f"physics_{k}" for k in n0["physics"]} <= keys
    assert f0["physics_damping_ratio"] == n0["physics"]["damping_ratio"]
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = rng.uniform(-1, 1, 3).astype(np.float32)
        *fr, fi = flat.step(a)
        *nr, ni = nested.step(a)
        np.testing.assert_array_equal(fr[0], nr[0])
        assert fr[1:3] == nr[1:3] and set(fi) == keys and _numbers_only(fi)
        for k, v in ni["reward_terms"].items():
            assert fi[f"reward_{k}"] == v
        assert sum(fi[f"reward_{k}"] for k in REWARD_TERMS) == pytest.approx(fr[1], abs=1e-12)
        assert TERMINATION_REASONS[fi["reason_code"]] == ni["reason"]
        np.testing.assert_array_equal(fi["state"], ni["state"])
        if fr[2]:
            break
    assert fr[2] and fi["reason_code"] == TERMINATION_REASONS.index("structural_limit")


@pytest.mark.parametrize("make", [
    lambda **kw: gym.make("FlexSat-Vibration-v0", **kw),
    lambda **kw: FlexSatVectorEnv(num_envs=2, **kw),
])
def test_bad_info_format_names_the_field(make):
    with pytest.raises(ValueError, match=r"info_format: expected one of 'nested', 'flat', "
                                         r"found 'flattened'"):
        make(info_format="flattened")
