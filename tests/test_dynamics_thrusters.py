"""Thrusters (docs/physics.md § 2.6, Eq. 21): parameters, the impulse–momentum balance of a
pulse, the modal excitation of a pulse at an appendage station against the mode shapes, and the
exact integration of an on-time inside a control step (no averaging)."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from flexsat_gym.dynamics import HybridModel, Thruster, default_spacecraft, rcs_thrusters
from flexsat_gym.dynamics import equations as eq
from flexsat_gym.dynamics.modes import cantilever_shapes
from flexsat_gym.dynamics.params import Spacecraft


@pytest.fixture(scope="module")
def model():
    return HybridModel(default_spacecraft(thrusters=True))


def names(model):
    return [th.name for th in model.spacecraft.thrusters]


def impulse_integrals(model, x0, levels, t_on):
    """Integrate the state together with the inertial impulse int C F dt and its moment about
    the inertial origin int (R + C (r + u)) x C F dt of the firing thrusters (DOP853, tight)."""
    ta = model.thruster_arrays
    nx = model.nx

    def f(_t, y):
        x = y[:nx]
        C = model.body_to_inertial(x)
        u = np.einsum("iaj,j->ia", ta.phi, x[model.sl_eta])
        Fb = levels[:, None] * ta.force
        Fi = Fb @ C.T
        pts = x[model.sl_R] + (ta.r + u) @ C.T
        return np.concatenate([model.rhs(x, thrust=levels), Fi.sum(0), np.cross(pts, Fi).sum(0)])

    sol = solve_ivp(f, (0.0, t_on), np.concatenate([x0, np.zeros(6)]), method="DOP853",
                    rtol=1e-13, atol=1e-15)
    y = sol.y[:, -1]
    return y[:nx], y[nx:nx + 3], y[nx + 3:]


def test_pulse_changes_momenta_by_the_impulse(model):
    """One 20 ms pulse of a hub thruster and a wing-tip thruster from rest: the total linear
    and angular momentum (inertial, hub + beams) change by the impulse and its moment, to 1e-10
    relative; to first order these are F t and r x F t (the rotation during the pulse, ~1e-7 rad,
    is the difference)."""
    n = names(model)
    levels = np.zeros(model.n_thrusters)
    levels[[n.index("hub_+z_a"), n.index("tip_wing_+x_+z")]] = 1.0
    x0 = model.state()
    t_on = 0.02
    x1, P_int, L_int = impulse_integrals(model, x0, levels, t_on)
    dP = model.linear_momentum(x1) - model.linear_momentum(x0)
    dL = model.angular_momentum(x1) - model.angular_momentum(x0)
    assert np.linalg.norm(dP - P_int) <= 1e-10 * np.linalg.norm(P_int)
    assert np.linalg.norm(dL - L_int) <= 1e-10 * np.linalg.norm(L_int)
    ta = model.thruster_arrays
    Ft = (levels[:, None] * ta.force * t_on)
    assert np.linalg.norm(dP - Ft.sum(0)) <= 1e-6 * np.linalg.norm(Ft.sum(0))
    rF = np.cross(ta.r, Ft).sum(0)
    assert np.linalg.norm(dL - rF) <= 1e-6 * np.linalg.norm(rF)
    # translation is in the state: afterwards the mass centre drifts at dP / m
    x2 = model.simulate(x1, [0.0, 2.0], method="reference")[-1]

    def centre(x):
        c, _, _ = eq.mass_properties(model.inv, x[model.sl_eta])
        return x[model.sl_R] + model.body_to_inertial(x) @ c / model.inv.mass

    drift = centre(x2) - centre(x1)
    np.testing.assert_allclose(drift, 2.0 * dP / model.inv.mass, rtol=0,
                               atol=1e-8 * np.linalg.norm(drift))


def test_env_step_of_a_pulse_matches_the_reference(model):
    """``step(thrust_on_time=...)`` fires inside the step and stops: its state after the step
    agrees with the reference integrator (restarted at the switch-offs) to 1e-5 of the state's
    change over the step (measured: 1.5e-6, from ETDRK4's fourth-order error in the coupled
    rates), and spreading the same impulse over the whole step (averaging) is 10^4 times further
    off (measured: 3e5)."""
    n = names(model)
    ton = np.zeros(model.n_thrusters)
    ton[n.index("hub_+x_a")], ton[n.index("tip_wing_-x_-z")] = 0.02, 0.035
    x0 = model.state(omega=(0.01, -0.02, 0.03))
    xs = model.step(x0, thrust_on_time=ton)
    xr = model.simulate(x0, [0.0, model.dt], method="reference", thrust_on_time=ton)[-1]
    scale = np.abs(xr - x0).max()
    err = np.abs(xs - xr).max()
    F, M, Q = model.thrust_loads(x0[None], ton[None] / model.dt, np.zeros((1, 3)), np.zeros((1, 3)))
    xa = model.integrator().step(x0, M, F, None, Q)
    assert err <= 1e-5 * scale
    assert np.abs(xa - xr).max() > 1e4 * err


def test_pulse_at_a_station_excites_the_modes_by_the_mode_shape():
    """A thruster at a mid-span station: its modal forces are the cantilever mode shapes there
    times the thrust along each bending direction (Eq. 21c), its torque uses the deformed lever,
    and the derivative with it firing is the readable equations' with those loads."""
    sc = default_spacecraft()
    mid = Thruster(direction=(0.0, 0.6, 0.8), thrust=0.2, appendage="wing_-x", station=6.3, name="mid")
    model = HybridModel(Spacecraft(sc.hub, sc.appendages, thrusters=(mid,)))
    wing = model.spacecraft.appendages[1]
    x = model.state(omega=(0.0, 0.02, 0.0), eta=np.linspace(-1e-3, 1e-3, model.n_elastic))
    F, M, Q = model.thrust_loads(x[None], np.ones((1, 1)), np.zeros((1, 3)), np.zeros((1, 3)))
    shape = cantilever_shapes(wing.n_modes, wing.length, np.array([6.3]))[0][0]
    f = 0.2 * np.array([0.0, 0.6, 0.8])
    o, nm = model.inv.offsets[1], wing.n_modes
    want = np.zeros(model.n_elastic)
    want[o:o + nm] = shape * (wing.bending_axis @ f)
    want[o + nm:o + 2 * nm] = shape * (wing.second_bending_axis @ f)
    np.testing.assert_allclose(Q[0], want, rtol=0, atol=1e-12)
    assert np.ptp(want[o:o + nm]) > 0.05    # the modes differ there: a wrong station would show
    u = model.deflection(x, 1, [6.3])[0]
    lever = wing.root + 6.3 * wing.axis + u[0] * wing.bending_axis + u[1] * wing.second_bending_axis
    np.testing.assert_allclose(M[0], np.cross(lever, f), rtol=0, atol=1e-12)
    np.testing.assert_allclose(F[0], f, rtol=0, atol=1e-15)
    readable = eq.state_rate(model, x, torque=M[0], force=F[0], Q=Q[0])
    np.testing.assert_allclose(model.rhs(x, thrust=[1.0]), readable, rtol=0, atol=1e-10)


def test_a_batch_member_does_not_depend_on_the_others(model):
    """Cutting the step at another member's switch-off would change a state's rounding: each
    member of a batch comes out bit for bit as stepped alone."""
    rng = np.random.default_rng(3)
    ton = rng.choice([0.0, 0.01, 0.02, 0.05], size=(4, model.n_thrusters))
    X = np.stack([model.state(omega=rng.normal(size=3) * 0.01) for _ in range(4)])
    batch = model.step(X, thrust_on_time=ton)
    for i in range(4):
        np.testing.assert_array_equal(batch[i], model.step(X[i], thrust_on_time=ton[i]))


def test_the_default_set_gives_pure_couples(model):
    """Each hub couple of :func:`rcs_thrusters` gives 1 N m about its axis and no net force."""
    ta = model.thruster_arrays
    n = names(model)
    for k, ax in enumerate("xyz"):
        for sign in "+-":
            idx = [n.index(f"hub_{sign}{ax}_a"), n.index(f"hub_{sign}{ax}_b")]
            F = ta.force[idx].sum(0)
            M = np.cross(ta.r[idx], ta.force[idx]).sum(0)
            want = np.zeros(3)
            want[k] = 1.0 if sign == "+" else -1.0
            np.testing.assert_allclose(F, 0.0, atol=1e-15)
            np.testing.assert_allclose(M, want, atol=1e-15)


@pytest.mark.parametrize("kwargs, field", [
    ({"direction": (0, 0, 0), "thrust": 1.0}, "Thruster.direction"),
    ({"direction": (1, 0, 0), "thrust": -1.0}, "Thruster.thrust"),
    ({"direction": (1, 0, 0), "thrust": 1.0, "min_on_time": -0.01}, "Thruster.min_on_time"),
    ({"direction": (1, 0, 0), "thrust": 1.0, "isp": 0.0}, "Thruster.isp"),
    ({"direction": (1, 0, 0), "thrust": 1.0, "name": ""}, "Thruster.name"),
])
def test_bad_thruster_fields_are_named(kwargs, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        Thruster(**kwargs)


def test_bad_thruster_sets_are_named():
    sc = default_spacecraft()
    off = Thruster(direction=(0, 0, 1), thrust=0.1, appendage="wing_+x", station=10.5)
    with pytest.raises(ValueError, match=r"thrusters\[0\]\.station.*\[0, 10\.0\]"):
        Spacecraft(sc.hub, sc.appendages, thrusters=(off,))
    nowhere = Thruster(direction=(0, 0, 1), thrust=0.1, appendage="mast")
    with pytest.raises(ValueError, match=r"thrusters\[0\]\.appendage.*'mast'"):
        Spacecraft(sc.hub, sc.appendages, thrusters=(nowhere,))
    twice = rcs_thrusters()[:2] + rcs_thrusters()[:1]
    with pytest.raises(ValueError, match=r"thrusters\[2\]\.name.*unique"):
        Spacecraft(sc.hub, sc.appendages, thrusters=twice)


def test_bad_on_times_are_named(model):
    with pytest.raises(ValueError, match=r"thrust_on_time: expected on-times in \[0, 0\.05\]"):
        model.step(model.state(), thrust_on_time=np.full(model.n_thrusters, 0.06))
    with pytest.raises(ValueError, match=r"thrust_on_time: expected shape \(16,\)"):
        model.step(model.state(), thrust_on_time=np.zeros(3))
    with pytest.raises(ValueError, match="thrust: expected firing levels in"):
        model.rhs(model.state(), thrust=np.full(model.n_thrusters, 2.0))
    bare = HybridModel(default_spacecraft())
    with pytest.raises(ValueError, match="no thrusters"):
        bare.step(bare.state(), thrust_on_time=np.zeros(16))
