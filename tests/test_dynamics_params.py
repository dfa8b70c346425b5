"""Bad parameters give ValueError naming the field, what was expected and what was found."""

import numpy as np
import pytest

from flexsat_gym.dynamics import Appendage, Hub, HybridModel, Spacecraft

GOOD = dict(length=10.0, mass_per_length=1.2, bending_stiffness=(14000.0, 14000.0))


@pytest.mark.parametrize("kw,pattern", [
    (dict(length=-1.0), r"Appendage\.length: expected a positive finite number \[m\], found -1\.0"),
    (dict(length=0.0), r"Appendage\.length: expected a positive"),
    (dict(mass_per_length=0.0), r"Appendage\.mass_per_length: expected a positive .*found 0\.0"),
    (dict(mass_per_length=lambda s: 1.0 - 0.2 * s),
     r"Appendage\.mass_per_length: expected a callable returning positive"),
    (dict(bending_stiffness=(14000.0, -1.0)), r"Appendage\.bending_stiffness\[1\]: expected a positive .*found -1\.0"),
    (dict(bending_stiffness=14000.0), r"Appendage\.bending_stiffness: expected a pair \(EI2, EI3\)"),
    (dict(axis=(0, 0, 0)), r"Appendage\.axis: expected a non-zero direction vector, found \(0, 0, 0\)"),
    (dict(axis=(1, 0)), r"Appendage\.axis: expected 3 finite numbers"),
    (dict(bending_axis=(1, 1, 0)), r"Appendage\.bending_axis: expected a direction orthogonal to axis"),
    (dict(n_modes=0), r"Appendage\.n_modes: expected an integer >= 1, found 0"),
    (dict(n_modes=2.5), r"Appendage\.n_modes: expected an integer >= 1, found 2\.5"),
    (dict(damping_ratio=1.5), r"Appendage\.damping_ratio: expected 0 <= zeta < 1, found 1\.5"),
    (dict(tip_mass=-2.0), r"Appendage\.tip_mass: expected a non-negative finite number \[kg\], found -2\.0"),
    (dict(root=(np.nan, 0, 0)), r"Appendage\.root: expected 3 finite numbers \[m\]"),
])
def test_bad_appendage(kw, pattern):
    with pytest.raises(ValueError, match=pattern):
        Appendage(**{**GOOD, **kw})


@pytest.mark.parametrize("kw,pattern", [
    (dict(mass=-5.0), r"Hub\.mass: expected a positive finite number \[kg\], found -5\.0"),
    (dict(inertia=[[1, 2, 0], [0, 1, 0], [0, 0, 1]]), r"Hub\.inertia: expected a symmetric positive definite 3x3"),
    (dict(inertia=[[1, 0, 0], [0, -1, 0], [0, 0, 1]]), r"Hub\.inertia: expected a symmetric positive definite 3x3"),
    (dict(inertia=[[1, 0], [0, 1]]), r"Hub\.inertia: expected a symmetric positive definite 3x3"),
    (dict(radius=-0.1), r"Hub\.radius: expected a non-negative"),
])
def test_bad_hub(kw, pattern):
    with pytest.raises(ValueError, match=pattern):
        Hub(**{**dict(mass=10.0, inertia=np.eye(3), radius=0.5), **kw})


def test_bad_model_arguments():
    craft = Spacecraft(Hub(mass=10.0, inertia=np.eye(3)), [Appendage(**GOOD)])
    with pytest.raises(ValueError, match=r"HybridModel\.attitude: expected 'quaternion' or 'angles', found 'euler'"):
        HybridModel(craft, attitude="euler")
    with pytest.raises(ValueError, match=r"HybridModel\.dt: expected a positive time step"):
        HybridModel(craft, dt=0.0)
    with pytest.raises(ValueError, match=r"Spacecraft\.appendages\[0\]: expected an Appendage"):
        Spacecraft(Hub(mass=10.0, inertia=np.eye(3)), ["beam"])
    with pytest.raises(ValueError, match=r"HybridModel\.spacecraft: expected a Spacecraft"):
        HybridModel("craft")
    m = HybridModel(craft)
    with pytest.raises(ValueError, match=r"HybridModel\.state eta: expected 8 finite numbers"):
        m.state(eta=np.zeros(3))
    with pytest.raises(ValueError, match=r"appendage: expected an index in \[0, 1\), found 3"):
        m.tip_deflection(m.state(), appendage=3)
    with pytest.raises(ValueError, match=r"force_stations\[0\]: expected s in \[0, 10.0\] m, found 12.0"):
        HybridModel(craft, force_stations=((0, 12.0),))


def test_hub_accepts_principal_moments_and_symmetrises():
    h = Hub(mass=10.0, inertia=[1.0, 2.0, 3.0])
    np.testing.assert_array_equal(h.inertia, np.diag([1.0, 2.0, 3.0]))
