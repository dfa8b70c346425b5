"""What the pictures show (flexsat_gym.envs.scene, numpy only): exaggeration, panels, strain
colours, camera; and the one naming helper."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexsat_gym.dynamics import HybridModel, default_spacecraft
from flexsat_gym.envs import scene
from flexsat_gym.envs.naming import appendage_names, entity_name, gauge_label


@pytest.fixture(scope="module")
def model():
    return HybridModel(default_spacecraft())


@settings(max_examples=200, deadline=None)
@given(peak=st.floats(1e-7, 1.2), length=st.floats(0.5, 50.0))
def test_exaggeration_puts_the_peak_at_10_to_15_percent(peak, length):
    a = scene.exaggeration_for(peak, length)
    want = 0.125 * length / peak
    if want <= 1.0:
        assert a == 1.0                               # never shrinks a visible deflection
    elif want >= 1e6:
        assert a == 1e6                               # the cap
    else:
        assert 0.10 - 1e-12 <= a * peak / length <= 0.15 + 1e-12
        m = a / 10.0 ** np.floor(np.log10(a) + 1e-12)
        assert any(abs(m - v) < 1e-9 for v in (1, 1.2, 1.5, 2, 2.5, 3, 4, 5, 6, 8)), a


def test_exaggeration_edge_cases():
    assert scene.exaggeration_for(0.0, 10.0) == 1.0
    assert scene.exaggeration_for(float("nan"), 10.0) == 1.0
    assert scene.exaggeration_for(1e-12, 10.0) == 1e6


def test_panel_mesh_has_the_width_and_bends_both_ways(model):
    rng = np.random.default_rng(0)
    eta = 1e-3 * rng.standard_normal(model.n_elastic)
    x = model.state(eta=eta)
    a = model.spacecraft.appendages[0]
    s = np.linspace(0.0, a.length, 11)
    verts, tri, mag = scene.panel_mesh(model, x, 0, s, 300.0)
    assert verts.shape == (22, 3) and tri.shape == (20, 3) and mag.shape == (22,)
    w = scene.panel_width(a)
    assert w == pytest.approx(2.0)                    # 20 % of 10 m, at most 2 m
    np.testing.assert_allclose(np.linalg.norm(verts[1::2] - verts[0::2], axis=1), w, rtol=1e-12)
    mid = 0.5 * (verts[0::2] + verts[1::2])
    d = model.deflection(x, 0, s)
    expect = a.root + s[:, None] * a.axis + 300.0 * (d[:, :1] * a.bending_axis
                                                     + d[:, 1:] * a.second_bending_axis)
    np.testing.assert_allclose(mid, expect, atol=1e-12)
    assert np.abs(d[:, 0]).max() > 0 and np.abs(d[:, 1]).max() > 0   # both directions used
    assert tri.max() == 21 and tri.min() == 0


def test_strain_scale_is_fixed_by_the_limit():
    lim = 2e-4
    c = scene.strain_colors([lim * 1e-4, lim * 1e-3, lim, 10 * lim], lim)
    np.testing.assert_array_equal(c[0], c[1])         # floor: three decades below the limit
    np.testing.assert_array_equal(c[2], c[3])         # ceiling: the limit
    assert c[2][0] > 200 and c[2][2] < 60 and c[1][2] > 200   # red at the limit, blue far below
    # the same strain, the same colour, whatever else was seen (no running peak)
    np.testing.assert_array_equal(scene.strain_colors([1e-6], lim),
                                  scene.strain_colors(np.array([1e-6, 1e-4])[:1], lim))
    labels = [lab for lab, _ in scene.strain_legend(lim)]
    assert labels == ["0.2 µε", "2 µε", "20 µε", "200 µε limit"]


def test_predicted_peak_of_a_slew_is_twice_the_quasi_static_deflection(model):
    p = scene.predicted_peak_tip(model, model.state(), [1.0, 1.0, 1.0])
    # the default wing under 1 N m: ~0.7 mm quasi-static (rigid acceleration, clamped beam)
    assert 1.0e-3 < p < 2.0e-3
    x0 = model.state(eta=np.r_[0.05, np.zeros(model.n_elastic - 1)])
    assert scene.predicted_peak_tip(model, x0, [0, 0, 0]) == pytest.approx(
        scene.peak_tip_deflection(model, x0), rel=1e-12)


def test_camera_frames_both_tips(model):
    eye, look = scene.camera(model.spacecraft)
    S = scene.span(model.spacecraft)
    assert S == pytest.approx(11.0)
    for a in model.spacecraft.appendages:
        tip = a.root + a.length * a.axis
        v = tip - eye
        ang = np.degrees(np.arccos(v @ (look - eye) / np.linalg.norm(v) / np.linalg.norm(look - eye)))
        # within the half-width of the 3-D view of the default layout (about 35°, measured on a
        # screenshot; the browser test checks the picture itself)
        assert ang < 32.0


def test_one_naming_helper():
    sc = default_spacecraft()
    assert appendage_names(sc) == ["wing_+x", "wing_-x"]
    assert gauge_label("wing_+x", 0.0, "e2") == "wing_+x@0L/e2"
    assert gauge_label("wing_+x", 0.5, "e3") == "wing_+x@0.5L/e3"
    assert entity_name("wing_+x", "a") == "wing_px" and entity_name("", "a") == "a"
    from flexsat_gym.envs.sensors import strain_map

    _, labels = strain_map(HybridModel(sc), (0.0, 0.5))
    assert labels[:4] == ["wing_+x@0L/e2", "wing_+x@0L/e3", "wing_+x@0.5L/e2", "wing_+x@0.5L/e3"]


def test_wheel_drawing_is_a_rim_about_the_axis_and_a_turning_spoke():
    """The rim lies in the plane normal to the spin axis at the radius; the spoke turns
    right-handed about the axis (a quarter turn carries it to axis x spoke)."""
    rng = np.random.default_rng(0)
    for _ in range(5):
        a = rng.normal(size=3)
        a /= np.linalg.norm(a)
        c = rng.normal(size=3)
        rim, s0 = scene.wheel_drawing(a, c, 0.3, 0.0)
        np.testing.assert_allclose(np.linalg.norm(rim - c, axis=1), 0.3, rtol=1e-12)
        np.testing.assert_allclose((rim - c) @ a, 0.0, atol=1e-12)
        np.testing.assert_allclose(rim[0], rim[-1], atol=1e-12)       # closed
        _, s1 = scene.wheel_drawing(a, c, 0.3, np.pi / 2)
        np.testing.assert_allclose(s1[1] - c, np.cross(a, s0[1] - c), atol=1e-12)
    np.testing.assert_array_equal(scene.wheel_colors([0.0, 700.0], [628.3, 628.3]),
                                  [[40, 90, 220], [225, 40, 40]])
