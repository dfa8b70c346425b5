"""Hypothesis-driven fuzzing of actions, reset options and config values: every input gives a
result (finite observation and reward) or a clear ValueError/TypeError naming what was wrong —
never NaN, never an exception from deep inside (counts in docs/reliability.md)."""

from __future__ import annotations

import os
import warnings
from collections import Counter

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from flexsat_gym.envs import FlexSatEnv
from flexsat_gym.envs.core import RESET_OPTIONS

#: examples per test (FLEXSAT_FUZZ_EXAMPLES=1000 for a long run); OUTCOMES counts results and
#: errors per test (printed with ``pytest -s``)
N = int(os.environ.get("FLEXSAT_FUZZ_EXAMPLES", "60"))
OUTCOMES: Counter = Counter()
FUZZ = settings(max_examples=N, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                      HealthCheck.too_slow])

FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=64)
SCALARS = st.one_of(FLOATS, st.integers(-10**30, 10**30), st.booleans(), st.none(), st.text(max_size=5),
                    st.complex_numbers(max_magnitude=10))
DTYPES = st.sampled_from([np.float64, np.float32, np.float16, np.int64, np.int8, np.uint8, np.bool_,
                          np.complex128, "U3", object])
ANY = st.recursive(SCALARS, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                   st.dictionaries(st.text(max_size=4), inner, max_size=3)),
                   max_leaves=8)


def _finite_step(env, action=(0.0, 0.0, 0.0)):
    obs, r, term, trunc, info = env.step(action)
    assert np.all(np.isfinite(obs)) and np.isfinite(r), (obs, r, info.get("reason_detail"))
    assert all(np.isfinite(v) for v in info["reward_terms"].values())
    return obs, r, term, info


@pytest.fixture(scope="module", autouse=True)
def _report():
    yield
    print("\nfuzz outcomes:", dict(sorted(OUTCOMES.items())))


def _count(test: str, exc: BaseException | None = None) -> None:
    OUTCOMES[f"{test}: {'result' if exc is None else type(exc).__name__}"] += 1


@pytest.fixture(scope="module")
def env():
    e = FlexSatEnv(task="disturbance")
    e.reset(seed=0)
    return e


def _clear(exc: BaseException, *words: str) -> None:
    """A clear error: ValueError/TypeError, one readable message naming one of ``words``."""
    assert isinstance(exc, (ValueError, TypeError)), repr(exc)
    msg = str(exc)
    assert msg and any(w in msg for w in words), msg


@FUZZ
@given(action=st.one_of(
    hnp.arrays(DTYPES, hnp.array_shapes(min_dims=0, max_dims=3, max_side=4)),
    st.lists(SCALARS, max_size=5), ANY,
    hnp.arrays(np.float64, 3, elements=st.floats(-1e308, 1e308, allow_nan=False)),
))
def test_fuzz_actions(env, action):
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            obs, r, term, info = _finite_step(env, action)
    except Exception as exc:  # noqa: BLE001  (the assertion is on its type and message)
        if isinstance(exc, AssertionError):
            raise
        _clear(exc, "action")
        _count("actions", exc)
    else:
        _count("actions")
        a = np.asarray(action)
        assert a.dtype.kind in "iuf" and a.shape == (3,) and np.all(np.isfinite(a.astype(float)))
        np.testing.assert_array_equal(env.core.prev_action[0], np.clip(a.astype(float), -1, 1))
        if term or env.core.steps[0] > 400:
            env.reset(seed=0)


STATE_NUMBERS = st.floats(-1e6, 1e6, allow_nan=False) | st.sampled_from([0.0, 1e300, -1e300, np.nan, np.inf])


@FUZZ
@given(options=st.one_of(
    st.dictionaries(st.sampled_from([*RESET_OPTIONS, "bogus"]), ANY, max_size=3),
    st.fixed_dictionaries({"state": st.lists(STATE_NUMBERS, min_size=44, max_size=46)}),
    st.fixed_dictionaries({"target": st.lists(STATE_NUMBERS, min_size=3, max_size=5)}),
    st.fixed_dictionaries({"physics": st.dictionaries(
        st.sampled_from(["bending_stiffness_scale", "mass_per_length_scale", "hub_inertia_scale",
                         "damping_ratio", "nope"]), SCALARS | st.floats(1e-6, 1e6), max_size=3)}),
    ANY,
))
def test_fuzz_reset_options(env, options):
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            obs, info = env.reset(seed=1, options=options)
            assert np.all(np.isfinite(obs))
            for _ in range(3):
                _, _, term, info = _finite_step(env)
                if term:
                    assert info["reason"] in ("integrator_unstable", "structural_limit"), info["reason"]
                    break
    except Exception as exc:  # noqa: BLE001
        if isinstance(exc, AssertionError):
            raise
        _clear(exc, "options", "state", "target", "physics")
        _count("reset options", exc)
    else:
        _count("reset options")
    env.reset(seed=0)


NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                    st.sampled_from([0, -1, 1e-300, 1e300, 1e-12, 1e12]), SCALARS,
                    st.lists(st.floats(-1e3, 1e3), max_size=4))
FIELDS = {
    "dt": NUMBERS, "geometric_stiffening": SCALARS, "integrator": SCALARS | st.sampled_from(["rk4", "etd2"]),
    "actuator": st.dictionaries(st.sampled_from(["max_torque", "lag_time_constant", "rate_limit", "delay_steps",
                                                 "saturation", "bogus"]), NUMBERS, max_size=3),
    "sensors": st.dictionaries(st.sampled_from(["noise", "gyro_noise_std", "rate_scale", "obs_clip",
                                                "strain_stations", "sensors", "include_true_state"]),
                               NUMBERS | st.lists(st.sampled_from(["gyro", "strain", "x"]), max_size=3),
                               max_size=3),
    "reward": st.dictionaries(st.sampled_from(["pointing_weight", "energy_scale", "max_strain", "vibration",
                                               "settle_bonus", "termination_penalty"]), NUMBERS, max_size=3),
    "spacecraft": st.fixed_dictionaries({"hub": st.dictionaries(st.sampled_from(["mass", "inertia", "radius"]),
                                                                 NUMBERS, max_size=2)}),
    "task": st.sampled_from(["vibration", "slew", "disturbance", "nope"]) | st.fixed_dictionaries(
        {"kind": st.just("slew"), "angle_range_deg": NUMBERS}),
    "randomization": st.dictionaries(st.sampled_from(["enabled", "pool_size", "hub_inertia_scale"]), NUMBERS,
                                     max_size=2),
}


@settings(max_examples=N, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kwargs=st.fixed_dictionaries({}, optional=FIELDS))
def test_fuzz_config_values(kwargs):
    task = kwargs.pop("task", "slew")
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            env = FlexSatEnv(task=task, **kwargs)
            obs, _ = env.reset(seed=0)
            assert np.all(np.isfinite(obs))
            for _ in range(3):
                if _finite_step(env)[2]:
                    break
    except Exception as exc:  # noqa: BLE001
        if isinstance(exc, AssertionError):
            raise
        assert isinstance(exc, (ValueError, TypeError)), repr(exc)
        msg = str(exc)
        assert msg and ("expected" in msg or "unknown" in msg or "conflicts" in msg), msg
        _count("config", exc)
    else:
        _count("config")


POS = st.floats(1e-6, 1e6)
EXTREMES = {
    "dt": st.floats(1e-3, 1.0),
    "geometric_stiffening": st.booleans(),
    "integrator": st.sampled_from(["rk4", "etd2"]),
    "actuator": st.fixed_dictionaries({}, optional={
        "max_torque": POS, "lag_time_constant": st.floats(0, 100), "rate_limit": POS,
        "delay_steps": st.integers(0, 20), "saturation": POS}),
    "sensors": st.fixed_dictionaries({}, optional={
        "noise": st.booleans(), "gyro_noise_std": st.floats(0, 1e3), "rate_scale": POS, "obs_clip": POS,
        "strain_stations": st.lists(st.floats(0, 1), min_size=1, max_size=4), "include_true_state": st.booleans()}),
    "reward": st.fixed_dictionaries({}, optional={
        "pointing_weight": st.floats(0, 1e6), "energy_scale": POS, "max_strain": st.floats(1e-9, 1e3),
        "vibration": st.sampled_from(["modal_energy", "strain"]), "settle_bonus": st.floats(0, 1e3)}),
    "spacecraft": st.fixed_dictionaries({"hub": st.fixed_dictionaries({}, optional={
        "mass": POS, "inertia": st.floats(1e-6, 1e6).map(lambda v: [v, v, v]), "radius": st.floats(0, 10)})}),
}


@settings(max_examples=max(N // 2, 10), deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(kwargs=st.fixed_dictionaries({}, optional=EXTREMES), task=st.sampled_from(["vibration", "slew", "disturbance"]),
       actions=st.lists(hnp.arrays(np.float64, 3, elements=st.floats(-5, 5)), min_size=1, max_size=5))
def test_fuzz_valid_extreme_configs(kwargs, task, actions):
    """Valid but extreme settings (tiny or huge masses, inertias, steps, torques): the env
    builds and steps with finite observations and rewards, or ends the episode with a reason."""
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            env = FlexSatEnv(task=task, **kwargs)
            obs, _ = env.reset(seed=0)
            assert np.all(np.isfinite(obs))
            for a in actions:
                _, _, term, info = _finite_step(env, a)
                if term:
                    assert info["reason"] in ("integrator_unstable", "structural_limit"), info["reason"]
                    break
    except Exception as exc:  # noqa: BLE001
        if isinstance(exc, AssertionError):
            raise
        assert isinstance(exc, (ValueError, TypeError)), repr(exc)
        assert "expected" in str(exc), str(exc)
        _count("extreme config", exc)
    else:
        _count("extreme config")
