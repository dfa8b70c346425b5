"""The viz code against the real FlexSat envs: wrapper, vector sub-env, CLI, render_mode."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rerun")
gym = pytest.importorskip("gymnasium")
import flexsat_gym  # noqa: E402,F401  (registers the env ids, once the envs exist)

if "FlexSat-Vibration-v0" not in gym.envs.registry:
    pytest.skip("the FlexSat envs are not registered (flexsat_gym.envs missing)",
                allow_module_level=True)

from flexsat_gym.viz import RecordEpisodes, RecordSubEnv, read_rrd  # noqa: E402

ENV = "flexsat_gym:FlexSat-Vibration-v0"
STEPS = 12
ACTION = np.array([0.3, -0.2, 0.5], np.float32)


def _check_against_states(data, model, states, times):
    """Logged time samples and values equal the env's own trajectory."""
    t, w = data.column("/plots/body_rates", "Scalars:scalars")
    assert len(t) == len(states)
    np.testing.assert_allclose(t, times, atol=1e-9)
    xs = np.asarray(states)
    np.testing.assert_allclose(w, np.degrees(xs[:, model.sl_omega]), rtol=1e-12, atol=1e-15)
    for k, name in enumerate(("wing_px", "wing_-x")):
        _, tip = data.column(f"/plots/tip_deflection/{name}", "Scalars:scalars")
        np.testing.assert_allclose(tip, model.tip_deflection(xs, k) * 1e3, rtol=1e-10,
                                   atol=1e-13)
    _, q = data.column("/world/spacecraft", "Transform3D:quaternion")
    np.testing.assert_allclose(q.reshape(-1, 4), model.quaternion(xs)[:, [1, 2, 3, 0]],
                               atol=2e-7)


def test_wrapper_on_the_env(tmp_path):
    env = RecordEpisodes(gym.make(ENV, max_episode_steps=STEPS), tmp_path, episodes=[1],
                         policy="const")
    states = {}
    for ep in range(2):
        _, info = env.reset(seed=20 + ep)
        states[ep] = [info["state"]]
        done = False
        while not done:
            _, _, term, trunc, info = env.step(ACTION)
            states[ep].append(info["state"])
            done = term or trunc
    model = env.unwrapped.model
    env.close()
    assert [p.name for p in env.recorded_paths] == ["FlexSat-Vibration-v0-episode-1.rrd"]
    data = read_rrd(env.recorded_paths[0])
    _check_against_states(data, model, states[1], np.arange(STEPS + 1) * model.dt)
    p = data.properties
    assert (p["env_id"], p["task"], p["seed"], p["policy"]) == \
        ("FlexSat-Vibration-v0", "vibration", 21, "const")
    _, tau = data.column("/plots/torque", "Scalars:scalars")
    np.testing.assert_allclose(tau[0], 0.0)                    # the reset sample
    np.testing.assert_allclose(tau[1:], np.tile(ACTION * env.unwrapped.max_torque, (STEPS, 1)),
                               rtol=1e-6)
    assert {"/observation/gyro", "/observation/strain", "/plots/strain_gauges",
            "/plots/reward/vibration", "/world/target"} <= data.entity_paths
    names = data.static[("/plots/strain_gauges", "SeriesLines:names")]
    assert names[0] == "wing_+x@0L/e2"


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_sub_env_of_the_native_vector_env(tmp_path, mode):
    venv = gym.make_vec(ENV.split(":")[1], num_envs=3, vectorization_mode="vector_entry_point",
                        max_episode_steps=STEPS, autoreset_mode=mode)
    venv = RecordSubEnv(venv, tmp_path, index=2, every=1, name_prefix="vec")
    _, info = venv.reset(seed=5)
    states = [info["state"][2]]
    for _ in range(STEPS):
        _, _, term, trunc, info = venv.step(np.tile(ACTION, (3, 1)))
        if mode == "same_step" and trunc[2]:
            states.append(info["final_info"]["state"][2])
        else:
            states.append(info["state"][2])
    venv.step(np.tile(ACTION, (3, 1)))
    venv.close()
    files = sorted(p.name for p in tmp_path.iterdir())
    assert files == ["vec-episode-0.rrd", "vec-episode-1.rrd"]
    data = read_rrd(tmp_path / "vec-episode-0.rrd")
    assert data.properties["seed"] == 7
    model = venv.unwrapped.core.model_of(2)
    _check_against_states(data, model, states, np.arange(STEPS + 1) * model.dt)


def test_cli_viz_writes_the_recording(tmp_path, capsys):
    from flexsat_gym.cli import main

    out = tmp_path / "vib.rrd"
    assert main(["viz", "FlexSat-Vibration-v0", "--policy", "zero", "--max-steps", "10",
                 "--episodes", "2", "--seed", "3", "--out", str(out)]) == 0
    assert "recording:" in capsys.readouterr().out
    data = read_rrd(out)
    t, _ = data.column("/plots/body_rates", "Scalars:scalars")
    assert len(t) == 2 * 11
    p = data.properties
    assert (p["env_id"], p["seed"], p["policy"]) == ("FlexSat-Vibration-v0", 3, "zero")
    assert main(["viz", "FlexSat-Vibration-v0", "--policy", "nonsense", "--out",
                 str(tmp_path / "x.rrd")]) == 2
    assert "expected one of: zero" in capsys.readouterr().err


def test_render_mode_rerun_writes_a_file(tmp_path):
    env = gym.make(ENV, render_mode="rerun", rerun_path=str(tmp_path / "rm.rrd"),
                   max_episode_steps=5)
    env.reset(seed=1)
    for _ in range(5):
        env.step(ACTION)
    env.close()
    data = read_rrd(tmp_path / "rm.rrd")
    assert data.properties["env_id"] == "FlexSat-Vibration-v0"
    assert len(data.column("/plots/body_rates", "Scalars:scalars")[0]) >= 5


def test_saved_sb3_model_as_policy(tmp_path):
    """--policy PATH: the SB3 algorithm is read from the file; the logged actions are the
    model's deterministic actions on the env's observations."""
    sb3 = pytest.importorskip("stable_baselines3")
    from flexsat_gym.agents.policies import resolve_policy
    from flexsat_gym.viz import record_rollouts

    env = gym.make(ENV, max_episode_steps=6)
    model = sb3.SAC("MlpPolicy", env, buffer_size=10, device="cpu",
                    policy_kwargs={"net_arch": [8]}, seed=0)
    model.save(tmp_path / "tiny_sac")
    pol, name = resolve_policy(str(tmp_path / "tiny_sac.zip"), env)
    res = record_rollouts(env, pol, name=name, seed=2, out=tmp_path / "s.rrd")
    assert name == "sac" and res["policy"] == name and res["lengths"] == [6]   # a bare model: its algorithm
    data = read_rrd(tmp_path / "s.rrd")
    _, acts = data.column("/plots/extras/action", "Scalars:scalars")
    obs, _ = env.reset(seed=2)
    expect = []
    for _ in range(6):
        a, _ = model.predict(obs, deterministic=True)
        expect.append(a)
        obs, *_ = env.step(a)
    np.testing.assert_allclose(acts, np.asarray(expect, float), rtol=1e-6, atol=1e-7)
