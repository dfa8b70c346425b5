"""RerunRecorder against the model directly: record, read back with rerun's reader, compare."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("rerun")

import rerun as rr  # noqa: E402

from flexsat_gym.dynamics import HybridModel, default_spacecraft  # noqa: E402
from flexsat_gym.envs import scene  # noqa: E402
from flexsat_gym.viz import RerunRecorder, appendage_centerline, read_rrd  # noqa: E402

DURATION = 2.0
SHORT = 6          # samples of the second episode


def _torque(tk, x):
    return np.array([0.1, 0.0, 1.0 if tk < DURATION / 2 else -1.0])


@pytest.fixture(scope="module")
def model():
    return HybridModel(default_spacecraft())


@pytest.fixture(scope="module")
def trajectory(model):
    t = np.arange(0.0, DURATION + 0.5 * model.dt, model.dt)
    xs = model.simulate(model.state(), t, torque=_torque, method="rk4")
    return t, xs


TARGET = np.array([np.cos(0.05), 0.0, 0.0, np.sin(0.05)])   # 0.1 rad about z


@pytest.fixture(scope="module")
def recording(model, trajectory, tmp_path_factory):
    t, xs = trajectory
    path = tmp_path_factory.mktemp("rrd") / "episode.rrd"
    rec = RerunRecorder(model, env_id="FlexSat-Test-v0", task="slew", seed=7, policy="bang-bang",
                        path=path, exaggeration=250.0)
    rec.log_static()
    rec.start_episode(seed=7)
    for tk, x in zip(t, xs, strict=True):
        rec.log_step(tk, x, _torque(tk, x), observation=x[model.sl_omega],
                     reward_terms={"pointing": -float(tk), "effort": 0.5},
                     target_quaternion=TARGET,
                     extras={"yaw_rate2": float(x[model.sl_omega][2] ** 2)})
    rec.end_episode()
    # flushed at episode end: the file already holds the whole episode before close()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")   # no footer yet ("legacy format" warning)
        before_close = read_rrd(path)
    for tk, x in zip(t[:SHORT], xs[:SHORT], strict=True):   # a second, short episode
        rec.log_step(tk, x, _torque(tk, x))
    rec.close()
    return rec, path, before_close


def test_entity_paths(recording):
    rec, path, _ = recording
    data = read_rrd(path)
    apps = rec.appendage_paths
    assert apps == ["wing_px", "wing_-x"] and rec.appendage_names == ["wing_+x", "wing_-x"]
    expected = {
        "/world", "/world/inertial_axes", "/world/spacecraft", "/world/spacecraft/hub",
        "/world/spacecraft/body_axes", "/world/spacecraft/torque", "/world/target",
        "/world/target/ghost/hub", "/world/target/ghost/panels", "/world/target/ghost/label",
        "/world/strain_legend/bar", "/world/strain_legend/stops",
        "/plots/body_rates", "/plots/attitude_error",
        "/plots/pointing_error", "/plots/torque", "/plots/reward/pointing", "/plots/reward/effort",
        "/plots/extras/yaw_rate2", "/observation", "/events", "/__properties/flexsat",
    }
    for n in apps:
        expected |= {f"/world/spacecraft/appendages/{n}/{p}"
                     for p in ("undeformed", "deformed", "panel", "tip")}
        expected |= {f"/plots/strain/{n}", f"/plots/tip_deflection/{n}"}
    assert expected <= data.entity_paths, expected - data.entity_paths
    assert ("/world/spacecraft/hub", "Cylinders3D:radii") in data.static
    assert data.static[("/world/spacecraft/hub", "Cylinders3D:radii")] == [1.0]
    assert data.n_blueprints >= 1          # re-sent when plots were added
    assert data.application_id == "flexsat_gym"
    # labels once: static, not on every frame
    assert data.static[("/world/spacecraft/appendages/wing_px/tip", "Points3D:labels")] == \
        ["wing_+x"]
    assert data.static[("/world/target/ghost/label", "Points3D:labels")] == ["target"]
    labelled = [e for (e, c) in data.temporal if c.endswith(":labels")]
    assert labelled == [], labelled
    # one naming helper: the root-strain series are the gauges at station 0
    assert data.static[("/plots/strain/wing_px", "SeriesLines:names")] == \
        ["wing_+x@0L/e2", "wing_+x@0L/e3"]


def test_metadata(recording):
    _, path, _ = recording
    data = read_rrd(path)
    p = data.properties
    assert p["env_id"] == "FlexSat-Test-v0" and p["task"] == "slew"
    assert p["seed"] == 7 and p["policy"] == "bang-bang" and p["exaggeration"] == 250.0
    assert p["exaggeration_mode"] == "fixed" and p["strain_limit_microstrain"] == 200.0
    assert data.recording_name == "FlexSat-Test-v0 · slew · seed 7 · policy bang-bang"
    t, text = data.column("/events", "TextLog:text")
    msgs = [m[0] for m in text]
    assert msgs[0] == "episode 0 start (seed 7)"
    assert msgs[1].startswith("episode 0 end: 40 steps (41 samples), 2.000 s, deflection ×250")
    assert msgs[2] == "episode 1 start"
    assert msgs[3].startswith(f"episode 1 end: {SHORT - 1} steps ({SHORT} samples)")


def test_time_samples_and_episode_layout(recording, trajectory, model):
    _, path, before = recording
    t, _ = trajectory
    data = read_rrd(path)
    ts, _ = data.column("/plots/body_rates", "Scalars:scalars")
    n = len(t)
    assert len(ts) == n + SHORT
    np.testing.assert_allclose(ts[:n], t, atol=1e-9)
    # the second episode starts one control step after the first ended
    np.testing.assert_allclose(ts[n:], t[-1] + model.dt + t[:SHORT], atol=1e-9)
    steps, _ = data.column("/plots/body_rates", "Scalars:scalars", timeline="step")
    np.testing.assert_array_equal(steps, np.arange(n + SHORT))
    # flushed at the end of episode 0, before close
    tb, _ = before.column("/plots/body_rates", "Scalars:scalars")
    assert len(tb) == n
    for ent in ("/world/spacecraft", "/plots/torque", "/world/target",
                "/plots/reward/pointing"):
        comp = sorted(data.components(ent) - {"SeriesLines:names", "SeriesLines:colors"})[0]
        assert len(data.column(ent, comp)[0]) in (n, n + SHORT), ent


def test_values_match_trajectory(recording, trajectory, model):
    rec, path, _ = recording
    t, xs = trajectory
    n = len(t)
    data = read_rrd(path)
    _, w = data.column("/plots/body_rates", "Scalars:scalars")
    np.testing.assert_allclose(w[:n], np.degrees(xs[:, model.sl_omega]), rtol=1e-12, atol=1e-12)
    _, q = data.column("/world/spacecraft", "Transform3D:quaternion")
    q = q.reshape(-1, 4)[:n]                          # stored xyzw, float32
    qm = model.quaternion(xs)
    np.testing.assert_allclose(q, qm[:, [1, 2, 3, 0]], atol=2e-7)
    _, tau = data.column("/plots/torque", "Scalars:scalars")
    np.testing.assert_allclose(tau[:n], [_torque(tk, x) for tk, x in zip(t, xs, strict=True)])
    for k, name in enumerate(rec.appendage_paths):
        _, tip = data.column(f"/plots/tip_deflection/{name}", "Scalars:scalars")
        np.testing.assert_allclose(tip[:n], model.tip_deflection(xs, k) * 1e3, rtol=1e-10,
                                   atol=1e-12)
        _, eps = data.column(f"/plots/strain/{name}", "Scalars:scalars")
        np.testing.assert_allclose(eps[:n], model.strain(xs, k, [0.0])[:, 0, :] * 1e6,
                                   rtol=1e-10, atol=1e-12)
        _, strips = data.column(f"/world/spacecraft/appendages/{name}/deformed",
                                "LineStrips3D:strips")
        i = n - 1                                     # last sample of episode 0
        segs = np.asarray(strips[i], dtype=float)     # (n_seg, 2, 3), float32 in the file
        pts, _ = appendage_centerline(model, xs[i], k, np.linspace(0, 10.0, 21), 250.0)
        np.testing.assert_allclose(segs[:, 0], pts[:-1], atol=5e-6)
        np.testing.assert_allclose(segs[:, 1], pts[1:], atol=5e-6)
        # the exaggerated tip really moved (mm deflection x 250 is visible)
        assert np.abs(pts[-1] - (model.spacecraft.appendages[k].root
                                 + 10.0 * model.spacecraft.appendages[k].axis)).max() > 0.05
    _, err = data.column("/plots/attitude_error", "Scalars:scalars")
    q0 = qm[0]
    expect0 = np.degrees(2 * np.arccos(abs(q0 @ TARGET)))
    assert err[0, 0] == pytest.approx(expect0, abs=1e-9)          # 0.1 rad = 5.73 deg
    _, r = data.column("/plots/reward/pointing", "Scalars:scalars")
    np.testing.assert_allclose(r[:, 0], -t, atol=1e-12)
    _, obs = data.column("/observation", "Scalars:scalars")
    np.testing.assert_allclose(obs, xs[:, model.sl_omega], atol=1e-15)


def test_rrd_opens_with_rerun_reader(recording):
    """The file written is a complete rrd of the installed rerun (footer, lazy store)."""
    _, path, _ = recording
    reader = rr.chunk.RrdReader(path)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    store = reader.store()
    assert len(store) > 0


def test_recorder_validation_and_closed(model, tmp_path):
    with pytest.raises(ValueError, match="exaggeration"):
        RerunRecorder(model, path=tmp_path / "a.rrd", exaggeration=-1.0)
    rec = RerunRecorder(model, path=tmp_path / "b.rrd")
    with pytest.raises(ValueError, match="expected a state of 45 numbers"):
        rec.log_step(0.0, np.zeros(7), None)
    rec.close()
    rec.close()   # idempotent
    with pytest.raises(RuntimeError, match="closed"):
        rec.log_step(0.0, model.state(), None)
    assert read_rrd(tmp_path / "b.rrd").n_blueprints == 1


def test_recorder_options_object_or_keywords(model, tmp_path):
    from flexsat_gym.viz import RecorderOptions

    opts = RecorderOptions(env_id="FlexSat-Test-v0", seed=5, policy="p", path=tmp_path / "o.rrd",
                           exaggeration=30.0, boresight=(0.0, 0.0, 2.0))
    with RerunRecorder(model, opts) as rec:
        rec.log_step(0.0, model.state(), None)
    assert rec.options is opts and rec.fixed_exaggeration == 30.0
    np.testing.assert_allclose(rec.boresight, [0.0, 0.0, 1.0], atol=0)
    p = read_rrd(tmp_path / "o.rrd").properties
    assert (p["env_id"], p["seed"], p["policy"], p["exaggeration"]) == ("FlexSat-Test-v0", 5,
                                                                         "p", 30.0)
    with pytest.raises(TypeError, match="not both"):
        RerunRecorder(model, opts, seed=1)
    with pytest.raises(ValueError, match="n_stations: expected an integer >= 2"):
        RecorderOptions(n_stations=1)
    with pytest.raises(ValueError, match="boresight: expected a non-zero 3-vector"):
        RecorderOptions(boresight=(0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="strain_limit: expected a positive number"):
        RecorderOptions(strain_limit=0.0)
    with pytest.raises(TypeError):
        RerunRecorder(model, no_such_option=1)


def test_default_path_is_a_file_in_cwd(model, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with RerunRecorder(model, env_id="FlexSat-Vibration-v0") as rec:   # no step: no file
        rec.log_static()
        rec.start_episode(seed=1)
    assert list(tmp_path.iterdir()) == []
    with RerunRecorder(model, env_id="FlexSat-Vibration-v0") as rec:
        rec.log_static()                          # buffered until the file opens
        rec.start_episode(seed=2)
        assert list(tmp_path.iterdir()) == []
        rec.log_step(0.0, model.state(), np.zeros(3))
    assert rec.path.parent == type(rec.path)(".")
    assert rec.path.name.startswith("flexsat_FlexSat-Vibration-v0_")
    assert (tmp_path / rec.path).stat().st_size > 0
    data = read_rrd(tmp_path / rec.path)          # the static part logged before the file opened
    assert ("/world/spacecraft/hub", "Cylinders3D:radii") in data.static
    assert data.n_blueprints == 1 and len(data.column("/events", "TextLog:text")[0]) == 2


def test_auto_exaggeration_shows_the_peak_at_10_to_15_percent(model, trajectory, tmp_path):
    """exaggeration='auto': per episode, from the episode's own peak tip deflection; stated in
    the properties and the episode log; the logged panels use it."""
    t, xs = trajectory
    path = tmp_path / "auto.rrd"
    with RerunRecorder(model, env_id="FlexSat-Test-v0", path=path) as rec:
        for tk, x in zip(t, xs, strict=True):
            rec.log_step(tk, x, _torque(tk, x))
        rec.end_episode()
        for tk, x in zip(t[:SHORT], xs[:SHORT] * 0.0 + xs[0], strict=True):   # no flex at all
            rec.log_step(tk, x, None)
    a0, a1 = rec.exaggerations
    L = 10.0
    peak = max(np.linalg.norm(model.tip_deflection(xs, k), axis=-1).max() for k in range(2))
    assert 0.10 <= a0 * peak / L <= 0.15
    assert a1 == 1.0                               # the rest state: nothing to exaggerate
    data = read_rrd(path)
    assert data.properties["exaggeration"] == [a0, a1]
    assert data.properties["exaggeration_mode"] == "auto"
    _, text = data.column("/events", "TextLog:text")
    assert f"deflection ×{a0:g}" in text[1][0]
    # the panel of the logged sample with the largest tip deflection: its tip at 10-15 % of L
    _, verts = data.column("/world/spacecraft/appendages/wing_px/panel", "Mesh3D:vertex_positions")
    a = model.spacecraft.appendages[0]
    tip_end = a.root + a.length * a.axis
    drawn = [np.linalg.norm(0.5 * (np.asarray(v[-2]) + np.asarray(v[-1])) - tip_end)
             for v in verts[:len(t)]]
    assert 0.10 * L * 0.9 <= max(drawn) <= 0.15 * L * 1.001
    # colours from the fixed scale of the strain limit (no running peak)
    _, cols = data.column("/world/spacecraft/appendages/wing_px/panel", "Mesh3D:vertex_colors")
    i = len(t) - 1
    _, _, mag = scene.panel_mesh(model, xs[i], 0, np.linspace(0, 10.0, 21), a0)
    rgba = np.asarray(cols[i], dtype=np.uint32)
    expect = scene.strain_colors(mag, 2e-4).astype(np.uint32)
    packed = (expect[:, 0] << 24) | (expect[:, 1] << 16) | (expect[:, 2] << 8) | 255
    np.testing.assert_array_equal(rgba.reshape(-1), packed)


def test_spawn_without_a_display_fails_at_once(model, monkeypatch):
    import time

    from flexsat_gym.viz import NoDisplayError

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    t0 = time.monotonic()
    with pytest.raises(NoDisplayError, match=r"--out FILE\.rrd.*--web"):
        RerunRecorder(model, spawn=True)
    assert time.monotonic() - t0 < 2.0


def test_reaction_wheels_are_drawn_and_plotted(tmp_path):
    """A spacecraft with the four pyramid wheels: ``plots/wheel_speed`` holds the speeds of
    Eq. (W1), and each wheel's spoke turns by the trapezoidal integral of its speed slowed down
    ``WHEEL_SPIN_SLOWDOWN`` times, about its own spin axis, from zero at the episode start."""
    m = HybridModel(default_spacecraft(wheels=True))
    x0 = m.state()
    x0[m.sl_wheels] = m.wheel_arrays.inertia * np.array([300.0, -200.0, 100.0, 0.0])   # [rad/s]
    t = np.arange(0.0, 1.0 + 0.5 * m.dt, m.dt)
    xs = m.simulate(x0, t, wheel_torque=np.array([0.2, -0.1, 0.0, 0.05]))
    path = tmp_path / "wheels.rrd"
    rec = RerunRecorder(m, path=path, exaggeration=1.0)
    for tk, x in zip(t, xs, strict=True):
        rec.log_step(tk, x)
    rec.close()
    data = read_rrd(path)
    assert rec.wheel_paths == ["rw1", "rw2", "rw3", "rw4"]
    _, om = data.column("/plots/wheel_speed", "Scalars:scalars")
    speeds = m.wheel_speeds(xs)
    np.testing.assert_allclose(om, speeds, rtol=1e-12, atol=1e-9)
    assert np.abs(speeds[-1] - speeds[0]).max() > 1.0            # the motors changed the speeds
    angle = np.sum(0.5 * (speeds[1:] + speeds[:-1]) * np.diff(t)[:, None], axis=0)
    np.testing.assert_allclose(rec.wheel_angle, angle, rtol=1e-12)
    centres, radius = scene.wheel_layout(m.spacecraft)
    _, strips = data.column("/world/spacecraft/wheels/rw1", "LineStrips3D:strips")
    spoke = np.asarray(strips[-1][1], dtype=float)
    _, want = scene.wheel_drawing(m.wheel_arrays.axes[0], centres[0], radius,
                                  angle[0] / scene.WHEEL_SPIN_SLOWDOWN)
    np.testing.assert_allclose(spoke, want, atol=1e-6)
    _, first = scene.wheel_drawing(m.wheel_arrays.axes[0], centres[0], radius, 0.0)
    assert np.abs(np.asarray(strips[0][1], dtype=float) - first).max() < 1e-6
    assert np.abs(spoke - first).max() > 0.01          # it turned visibly
