"""The physics figures the README and docs/physics.md publish: the drift bounds (momentum drift
5e-14, energy drift 1e-10 in torque-free tumbling) hold as published, and are not loose bounds
a wrong model would also pass (each within 3x of what is measured); Kane–Ryan–Banerjee spin-up tip peak 0.57 m with
stiffening, > 6 km without.  The published numbers are read from the docs, so a changed doc and
a changed model cannot drift apart silently."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from conftest import general_spacecraft
from test_dynamics_conservation import rel_drift, tumbling_state
from test_dynamics_oracles import _spin_up

from flexsat_gym.dynamics import HybridModel

ROOT = Path(__file__).resolve().parents[1]


def _published(pattern: str) -> float:
    """The first number matching ``pattern`` (one group) in README.md or a page under docs/."""
    for f in (ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))):
        m = re.search(pattern, f.read_text(encoding="utf-8"))
        if m:
            return float(m.group(1))
    raise AssertionError(f"published figure {pattern!r} not found in README.md or docs/*.md")


@pytest.fixture(scope="module")
def tumbling():
    out = {}
    for stiffening in (True, False):
        model = HybridModel(general_spacecraft(), geometric_stiffening=stiffening)
        x0 = tumbling_state(model, np.random.default_rng(12345))   # the conftest rng
        xs = model.simulate(x0, np.linspace(0.0, 6.0, 13), method="reference", dt=0.5)
        out[stiffening] = (model, xs)
    return out


def test_momentum_drift_is_the_published_one(tumbling):
    pub = _published(r"momentum drift ≤ ([0-9.]+e-?[0-9]+)")
    assert pub == pytest.approx(5e-14, rel=0.5)
    drifts = [rel_drift(f(xs)) for model, xs in tumbling.values()   # 2.3e-14 .. 4.4e-14
              for f in (model.linear_momentum, model.angular_momentum)]
    assert max(drifts) <= pub and max(drifts) > pub / 3


def test_energy_drift_without_stiffening_is_the_published_one(tumbling):
    pub = _published(r"energy \(no stiffening\) ≤ ([0-9.]+e-?[0-9]+)")
    model, xs = tumbling[False]
    E = model.energy(xs)
    drift = np.abs(E - E[0]).max() / E[0]              # measured 4.8e-11
    assert pub / 3 < drift <= pub


def test_kane_tip_peak_is_the_published_one():
    pub = _published(r"tip peak ([0-9.]+) m with stiffening")
    model, t, xs = _spin_up(True)
    peak = np.abs(model.tip_deflection(xs, 0)[:, 0]).max()   # measured 0.5744 m
    assert abs(peak - pub) < 0.01, (peak, pub)               # the published rounding (2 digits)


def test_kane_without_stiffening_is_the_published_one():
    pub_km = _published(r"> ([0-9.]+) km without")
    model, t, xs = _spin_up(False)
    peak = np.abs(model.tip_deflection(xs, 0)[:, 0]).max()   # measured 6309 m
    assert pub_km * 1e3 < peak < 10 * pub_km * 1e3, peak
