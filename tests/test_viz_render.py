"""rgb_array frames: the recorder's scene (exaggeration rule, strain colours), 480 x 480, time /
scale / exaggeration drawn on the frame, gymnasium's RecordVideo."""

from __future__ import annotations

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")
import flexsat_gym  # noqa: E402,F401
from flexsat_gym.envs import scene  # noqa: E402
from flexsat_gym.envs.render import DEFAULT_SIZE, FrameRenderer, render_rgb  # noqa: E402


def _frames(env_id, n, seed=0, **kw):
    env = gym.make(env_id, render_mode="rgb_array", **kw)
    env.reset(seed=seed)
    out = [env.render()]
    for _ in range(n):
        env.step(np.zeros(3, np.float32))
        out.append(env.render())
    return env, out


def test_default_size_and_text_on_the_frame():
    env, frames = _frames("FlexSat-Vibration-v0", 3)
    assert DEFAULT_SIZE == 480
    assert all(f.shape == (480, 480, 3) and f.dtype == np.uint8 for f in frames)
    top_left = [f[:40, :240] for f in frames]
    assert (top_left[0] != top_left[0][0, -1]).any()            # text is drawn there
    assert (top_left[0] != top_left[1]).any()                     # the time changes it
    fr = env.unwrapped._frames
    L = 10.0
    x0 = env.unwrapped.core.x[0]
    # the recorder's rule, on the episode's predicted peak (chosen at the first frame)
    m = env.unwrapped.model
    env.reset(seed=0)
    x0 = env.unwrapped.core.x[0]
    env.render()
    want = scene.exaggeration_for(scene.predicted_peak_tip(m, x0, env.unwrapped.max_torque), L)
    assert fr.exaggeration == want
    # the exaggeration is written on the frame: another factor, another text
    a = render_rgb(m, x0, [1, 0, 0, 0], deflection_scale=want)
    b = render_rgb(m, x0, [1, 0, 0, 0], deflection_scale=2 * want)
    assert (a[20:40, :240] != b[20:40, :240]).any()


def test_same_exaggeration_as_the_rerun_recording(tmp_path):
    """Vibration: the recorder (peak over the episode) and rgb_array (predicted at reset) agree."""
    pytest.importorskip("rerun")
    from flexsat_gym.control import make_baseline
    from flexsat_gym.viz import read_rrd, record_rollouts

    env, _ = _frames("FlexSat-Vibration-v0", 0)
    rec_env = gym.make("FlexSat-Vibration-v0")
    res = record_rollouts(rec_env, make_baseline("zero", rec_env), seed=0,
                          out=tmp_path / "v.rrd", max_steps=40)
    rec_env.close()
    assert res["lengths"] == [40] and res["policy"] == "zero"
    assert read_rrd(tmp_path / "v.rrd").properties["exaggeration"] == \
        env.unwrapped._frames.exaggeration


def test_panel_colours_are_the_strain_scale():
    """Every coloured panel pixel lies on the env's strain colour map (the one rerun uses)."""
    env, frames = _frames("FlexSat-Vibration-v0", 2)
    img = frames[-1][60:400].reshape(-1, 3).astype(float)
    cmap = scene.strain_colors(2e-4 * 10.0 ** np.linspace(-3.5, 0.5, 2000), 2e-4).astype(float)
    bg = np.array([246, 246, 248])
    hub = np.array([200, 170, 90])
    ghost = np.array([255, 150, 40])
    outline = np.floor(hub * 0.6)
    keep = [np.abs(img - c).max(axis=1) > 3 for c in (bg, hub, ghost, outline)]
    px = img[np.logical_and.reduce(keep)]
    px = px[(px.max(axis=1) - px.min(axis=1)) > 60]       # saturated: panel pixels
    assert len(px) > 500
    d = np.min(np.abs(px[:, None, :] - cmap[None, ::10, :]).max(axis=2), axis=1)
    assert np.percentile(d, 99) <= 12                      # triangle colours: vertex means


def test_exaggeration_is_chosen_again_after_a_reset():
    from flexsat_gym.dynamics import HybridModel, default_spacecraft

    m = HybridModel(default_spacecraft())
    r = FrameRenderer(size=128)
    x_big = m.state(eta=np.r_[0.05, np.zeros(m.n_elastic - 1)])
    r.render(m, x_big, [1, 0, 0, 0], t=0.0)
    a_big = r.exaggeration
    r.render(m, m.state(), [1, 0, 0, 0], t=0.05)
    assert r.exaggeration == a_big                          # fixed within the episode
    r.render(m, m.state(), [1, 0, 0, 0], t=0.0)             # time went back: a reset
    assert r.exaggeration > a_big
    with pytest.raises(ValueError, match="render size"):
        FrameRenderer(size=8)


def test_record_video(tmp_path):
    pytest.importorskip("moviepy")
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(gym.make("FlexSat-Slew-v0", render_mode="rgb_array", max_episode_steps=8),
                      str(tmp_path / "videos"), episode_trigger=lambda e: True,
                      disable_logger=True)
    env.reset(seed=0)
    done = False
    while not done:
        *_, term, trunc, _ = env.step(env.action_space.sample())
        done = term or trunc
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
