"""Thrusters in the rerun recordings (FlexSat-ThrusterVibration-v0): a marker per thruster that
moves with the drawn wing, a plume on the samples whose step fired it (cleared after), and the
propellant plot; an env without thrusters records none of it. Read back with rerun's reader."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rerun")
gym = pytest.importorskip("gymnasium")
import flexsat_gym  # noqa: E402,F401  (registers the env ids)
from flexsat_gym.envs import scene  # noqa: E402
from flexsat_gym.envs.naming import entity_name  # noqa: E402
from flexsat_gym.viz import RecordEpisodes, RecordSubEnv, read_rrd  # noqa: E402

ID = "FlexSat-ThrusterVibration-v0"
STEPS = 8
#: env step (1-based) -> the thrusters commanded on in it (0: hub_+x_a, 13: tip_wing_+x_-z)
FIRE = {2: [0], 4: [13], 5: [13]}
TIP = 13
BASE = "/world/spacecraft/thrusters"


def _action(k: int) -> np.ndarray:
    a = np.zeros(16, np.int8)
    a[FIRE.get(k, [])] = 1
    return a


def _keep(info) -> dict:
    return {"state": np.array(info["state"], dtype=float), "on": np.array(info["thruster_on_time"], dtype=float),
            "propellant": float(info["propellant_used"]), "time": float(info["time"])}


@pytest.fixture(scope="module", params=["auto", 20.0], ids=["auto", "fixed"])
def recorded(request, tmp_path_factory):
    """One episode of STEPS steps with the FIRE commands, recorded by the wrapper with the
    exaggeration chosen per episode (the geometry logged at the episode's end) or fixed (logged
    live): ``(contents, model, [kept info of the reset and each step], exaggeration)``."""
    folder = tmp_path_factory.mktemp("thr")
    env = RecordEpisodes(gym.make(ID, max_episode_steps=STEPS), folder, episodes=[0],
                         exaggeration=request.param)
    _, info = env.reset(seed=3)
    infos = [_keep(info)]
    for k in range(1, STEPS + 1):
        _, _, term, trunc, info = env.step(_action(k))
        infos.append(_keep(info))
    assert trunc and not term
    model = env.unwrapped.model
    env.close()
    data = read_rrd(env.recorded_paths[0])
    a = data.properties["exaggeration"]
    assert a == (20.0 if request.param == 20.0 else a) and a >= 1.0
    return data, model, infos, float(a)


def _plume_at(data, entity: str, step: int):
    """What the viewer shows of a plume entity at ``step`` (latest at): ``("plume", strips,
    logged at)``, ``("clear", None, logged at)`` or ``(None, None, None)``."""
    rows = [(tl["step"], "plume", v) for tl, v in data.temporal.get((entity, "LineStrips3D:strips"), [])]
    rows += [(tl["step"], "clear", None) for tl, v in data.temporal.get((entity, "Clear:is_recursive"), [])]
    steps = [r[0] for r in rows]
    assert len(steps) == len(set(steps)), f"{entity}: a plume and a Clear on one step"
    rows = [r for r in rows if r[0] <= step]
    if not rows:
        return None, None, None
    s, kind, v = max(rows, key=lambda r: r[0])
    return kind, v, s


def test_the_env_fired_what_was_commanded(recorded):
    """The premise of the other tests: the commanded thrusters fired (20 ms pulses) in exactly
    the steps of FIRE, nothing else."""
    _, model, infos, _ = recorded
    for k, inf in enumerate(infos):
        want = np.zeros(16)
        want[FIRE.get(k, [])] = 0.02
        np.testing.assert_allclose(inf["on"], want, rtol=0, atol=1e-12)


def test_a_plume_shows_on_the_firing_sample_and_is_cleared_after(recorded):
    data, model, infos, _ = recorded
    names = [th.name for th in model.spacecraft.thrusters]
    assert (names[0], names[TIP]) == ("hub_+x_a", "tip_wing_+x_-z")
    p0, p13 = f"{BASE}/hub_px_a/plume", f"{BASE}/tip_wing_px_-z/plume"
    assert _plume_at(data, p0, 1)[0] is None
    kind, _, at = _plume_at(data, p0, 2)
    assert (kind, at) == ("plume", 2)
    assert _plume_at(data, p0, 3)[:3:2] == ("clear", 3)           # cleared on step 3, not later
    assert [_plume_at(data, p13, s)[0] for s in range(STEPS + 1)] == \
        [None] * 4 + ["plume", "plume"] + ["clear"] * 3
    assert _plume_at(data, p13, 5)[2] == 5                        # drawn again on step 5
    for j, th in enumerate(model.spacecraft.thrusters):           # every thruster, every step
        fired = [k for k, inf in enumerate(infos) if inf["on"][j] > 0]
        ent = f"{BASE}/{entity_name(th.name, '')}/plume"
        if not fired:
            assert ent not in data.entity_paths, ent
        for s in range(STEPS + 1):
            kind, _, at = _plume_at(data, ent, s)
            want = "plume" if s in fired else ("clear" if fired and min(fired) < s else None)
            assert kind == want, (ent, s, kind)
            if want == "plume":
                assert at == s, (ent, s, at)
    _, clears = data.column(p0, "Clear:is_recursive", timeline="step")
    assert len(clears) == 1                                       # one Clear, when it stopped


def test_the_plume_is_the_scene_cone_at_the_moving_thruster(recorded):
    """Step 2: hub_+x_a's plume is scene.thruster_plume at its hub point, opposite to its force
    (+z), 2.5 m (capped); step 4: the tip thruster's plume starts at its marker and points
    along +z (its force is -z), 1 m long."""
    data, model, infos, a = recorded
    ths = model.spacecraft.thrusters
    _, strips, _ = _plume_at(data, f"{BASE}/hub_px_a/plume", 2)
    want = scene.thruster_plume(ths[0].position, ths[0].direction, ths[0].thrust)
    assert len(strips) == len(want)
    for got, w in zip(strips, want, strict=True):
        np.testing.assert_allclose(np.asarray(got), w, rtol=0, atol=1e-6)
    axis = np.asarray(strips[0])
    np.testing.assert_allclose(axis[1] - axis[0], [0.0, 0.0, -2.5], atol=1e-6)
    _, strips, _ = _plume_at(data, f"{BASE}/tip_wing_px_-z/plume", 4)
    axis = np.asarray(strips[0])
    tip = scene.thruster_points(model, infos[4]["state"], a)[TIP]
    np.testing.assert_allclose(axis[0], tip, rtol=0, atol=1e-5)
    np.testing.assert_allclose(axis[1] - axis[0], [0.0, 0.0, 1.0], atol=1e-6)


def test_the_tip_thruster_marker_moves_with_the_drawn_wing(recorded):
    """The marker of tip_wing_+x_-z is ``r + a phi eta`` (scene.thruster_points) at each sample,
    sits on the drawn tip of wing_+x, and moves visibly; the hub markers are static at their
    points."""
    data, model, infos, a = recorded
    t, pos = data.column(f"{BASE}/tip_wing_px_-z", "Points3D:positions")
    np.testing.assert_allclose(t, [inf["time"] for inf in infos], atol=1e-9)
    pos = pos.reshape(len(infos), 3)
    xs = np.stack([inf["state"] for inf in infos])
    want = scene.thruster_points(model, xs, a)[:, TIP]
    np.testing.assert_allclose(pos, want, rtol=0, atol=1e-5)
    _, tip = data.column("/world/spacecraft/appendages/wing_px/tip", "Points3D:positions")
    np.testing.assert_allclose(pos, tip.reshape(-1, 3), rtol=0, atol=1e-5)
    r = model.thruster_arrays.r[TIP]
    moved = np.linalg.norm(pos - r, axis=1)
    assert moved.min() > 0.05                                   # off the undeformed point
    assert np.ptp(pos[:, 1:], axis=0).max() > 1e-3              # and moving with the beam
    for th in model.spacecraft.thrusters[:12]:
        ent = f"{BASE}/{entity_name(th.name, '')}"
        assert (ent, "Points3D:positions") not in data.temporal
        np.testing.assert_allclose(data.static[(ent, "Points3D:positions")], [th.position], atol=0)


def test_the_propellant_plot_is_info_propellant_used_in_grams(recorded):
    data, _, infos, _ = recorded
    t, g = data.column("/plots/propellant", "Scalars:scalars")
    np.testing.assert_allclose(t, [inf["time"] for inf in infos], atol=1e-9)
    kg = np.array([inf["propellant"] for inf in infos])
    np.testing.assert_allclose(g.reshape(-1), kg * 1e3, rtol=1e-9, atol=0)
    assert np.count_nonzero(np.diff(kg) > 0) == 3 and kg[-1] > 0   # steps 2, 4, 5 used some
    assert "[g]" in data.static[("/plots/propellant", "SeriesLines:names")][0]
    assert not any(e.startswith("/plots/extras/thruster") or e.startswith("/plots/extras/propellant")
                   for e in data.entity_paths)


def test_a_vector_sub_env_records_the_plumes_and_the_propellant(tmp_path):
    venv = gym.make_vec(ID, num_envs=2, vectorization_mode="vector_entry_point", max_episode_steps=4)
    venv = RecordSubEnv(venv, tmp_path, index=1, every=1, name_prefix="vec", exaggeration=10.0)
    _, info = venv.reset(seed=5)
    used = [float(info["propellant_used"][1])]
    for k in range(1, 4):
        _, _, _, _, info = venv.step(np.stack([_action(k), _action(k + 1)]))
        used.append(float(info["propellant_used"][1]))
    venv.close()
    data = read_rrd(venv.recorded_paths[0])
    _, g = data.column("/plots/propellant", "Scalars:scalars")
    np.testing.assert_allclose(g.reshape(-1), np.array(used) * 1e3, rtol=1e-9, atol=0)
    assert used[-1] > 0
    assert _plume_at(data, f"{BASE}/hub_px_a/plume", 1)[:3:2] == ("plume", 1)   # its step 2
    assert _plume_at(data, f"{BASE}/hub_px_a/plume", 2)[0] == "clear"


def test_an_env_without_thrusters_records_no_thruster_entities(tmp_path):
    env = RecordEpisodes(gym.make("FlexSat-Vibration-v0", max_episode_steps=4), tmp_path, episodes=[0])
    _, info = env.reset(seed=0)
    assert "thruster_on_time" not in info and "propellant_used" not in info
    for _ in range(4):
        env.step(np.array([0.3, -0.2, 0.5], np.float32))
    env.close()
    data = read_rrd(env.recorded_paths[0])
    assert "/plots/body_rates" in data.entity_paths and "/world/spacecraft/torque" in data.entity_paths
    assert [e for e in data.entity_paths if "thruster" in e or "propellant" in e or "plume" in e] == []


def test_scene_plume_and_points():
    """scene.thruster_plume: the axis from the nozzle opposite to the force, 10 m/N capped at
    2.5 m, a closed rim at the 15 degree half-angle, edges from the apex; thruster_points: hub
    points stay, wing points follow ``a phi eta``."""
    p, d = np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.6, 0.8])
    axis, rim, *edges = scene.thruster_plume(p, d, 0.1, n=6)
    np.testing.assert_allclose(axis, [p, p - 1.0 * d], atol=1e-12)
    assert rim.shape == (7, 3) and len(edges) == 6
    np.testing.assert_allclose(rim[0], rim[-1], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(rim - axis[1], axis=1), math.tan(math.radians(15.0)), rtol=1e-12)
    np.testing.assert_allclose((rim - axis[1]) @ d, 0.0, atol=1e-12)
    for e, q in zip(edges, rim[:-1], strict=True):
        np.testing.assert_allclose(e, [p, q], atol=1e-12)
    long_axis = scene.thruster_plume(p, d, 0.5)[0]
    assert np.linalg.norm(long_axis[1] - long_axis[0]) == pytest.approx(scene.PLUME_MAX_LENGTH, rel=1e-12)
    np.testing.assert_allclose(scene.plume_length([0.05, 0.2, 1.0]), [0.5, 2.0, 2.5], rtol=1e-12)
    env = gym.make(ID)
    _, info = env.reset(seed=1)
    m, x = env.unwrapped.model, info["state"]
    pts1, pts5 = scene.thruster_points(m, x, 1.0), scene.thruster_points(m, x, 5.0)
    ta = m.thruster_arrays
    np.testing.assert_array_equal(pts5[:12], ta.r[:12])
    disp = np.einsum("iaj,j->ia", ta.phi, x[m.sl_eta])
    np.testing.assert_allclose(pts5[12:] - ta.r[12:], 5.0 * disp[12:], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(pts1[12:] - ta.r[12:], disp[12:], rtol=1e-12, atol=1e-15)
    assert np.abs(disp[12:]).max() > 1e-3
