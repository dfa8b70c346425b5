"""The real thing: a Slew recording served by rerun's bundled web viewer (``rerun --serve-web``),
loaded in headless Chromium (software WebGL), screenshot taken; the 3-D view shows the panels
on the strain scale and the orange target ghost, the plots show their series (pixel statistics
of the regions). Needs playwright and Chromium: skipped without them locally, a failure with
FLEXSAT_CI=1."""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

pytestmark = pytest.mark.integration


def _need_browser() -> None:
    from flexsat_gym.viz.browser import find_chromium

    missing = [name for name, ok in (
        ("the playwright package", importlib.util.find_spec("playwright") is not None),
        ("Chromium (apt-get install chromium)", find_chromium() is not None),
        ("rerun-sdk (the viz extra)", importlib.util.find_spec("rerun") is not None)) if not ok]
    if missing:
        msg = "the browser test needs " + ", ".join(missing)
        if os.environ.get("FLEXSAT_CI") == "1":
            pytest.fail(msg)
        pytest.skip(msg)


def _fractions(img, box):
    h, w = img.shape[:2]
    x0, y0, x1, y1 = box
    reg = img[int(y0 * h):int(y1 * h), int(x0 * w):int(x1 * w), :3].astype(int)
    r, g, b = reg[..., 0], reg[..., 1], reg[..., 2]
    return {
        # panels: the low end of the strain scale (Slew strains are far below the limit)
        "panel": float(np.mean((b > 150) & (r < 120) & (b - r > 80))),
        "ghost": float(np.mean((r > 200) & (g > 100) & (g < 190) & (b < 90))),
        "saturated": float(np.mean((reg.max(axis=2) - reg.min(axis=2)) > 80)),
    }


def test_web_viewer_shows_the_3d_view_and_the_plots(tmp_path):
    _need_browser()
    from flexsat_gym.agents.policies import resolve_policy
    from flexsat_gym.viz.browser import Regions, capture, region_stats
    from flexsat_gym.viz.readback import read_rrd
    from flexsat_gym.viz.screenshots import record_task

    rrd = tmp_path / "slew.rrd"
    t = record_task("slew", rrd, resolve_policy, max_steps=400)  # up to the peak: the viewer opens at the end
    assert 10.0 < t < 20.0                     # the PD slew's peak tip deflection (16.15 s)
    props = read_rrd(rrd).properties
    assert 0.10 <= props["exaggeration"] * 1.63e-3 / 10.0 <= 0.15    # peak 1.63 mm, 10 m wing
    img = capture(rrd, tmp_path / "slew.png")
    assert img.shape[:2] == (900, 1600)
    regions = Regions()
    v3, pl = region_stats(img, regions.view3d), region_stats(img, regions.plots)
    f3, fp = _fractions(img, regions.view3d), _fractions(img, regions.plots)
    # measured on a good screenshot: 3-D std 37, panel 6 %, ghost 0.4 %; plots busy 3 %,
    # saturated 1.5 %. An empty view (grid only) has no panel/ghost pixels; empty plots no
    # saturated ones.
    assert v3["std"] > 15 and f3["panel"] > 0.01 and f3["ghost"] > 0.001, (v3, f3)
    assert pl["colors"] > 100 and pl["busy"] > 0.01 and fp["saturated"] > 0.004, (pl, fp)
