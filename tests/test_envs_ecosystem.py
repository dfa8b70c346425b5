"""Fitting gymnasium's conventions: unknown keywords are a TypeError (TorchRL probes for one),
``check_env`` passes with and without the ``viz`` extra (issue 10, failures 2 and 5)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import gymnasium as gym
import pytest

import flexsat_gym  # noqa: F401
from flexsat_gym.envs import ConfigError, FlexSatVectorEnv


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
