"""The compiled hot path (flexsat_gym.dynamics.kernels) against the readable equations
(flexsat_gym.dynamics.equations): derivative and control steps, one state and batches (serial and
parallel drivers), every model option; divergence detection on the compiled path."""

import numpy as np
import pytest
from conftest import general_spacecraft

from flexsat_gym.dynamics import HybridModel, SimulationDivergedError, default_spacecraft, kernels
from flexsat_gym.dynamics import equations as eq


def _states(model, rng, B, scale=1.0):
    N = model.n_elastic
    X = np.stack([model.state(omega=rng.normal(size=3) * 0.5 * scale, V=rng.normal(size=3) * scale,
                              attitude=rng.normal(size=4 if model.attitude == "quaternion" else 3) * 0.5,
                              eta=rng.normal(size=N) * 0.2 * scale, eta_dot=rng.normal(size=N) * 0.3 * scale)
                  for _ in range(B)])
    if model.attitude == "quaternion":
        X[:, model.sl_att] *= 1.0 + 0.01 * rng.normal(size=(B, 1))   # stage values are not unit
    return X


def _rel(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("stiff", [True, False])
@pytest.mark.parametrize("attitude", ["quaternion", "angles"])
def test_compiled_rhs_equals_readable_equations(stiff, attitude, rng):
    """Irregular craft (skewed roots/axes, taper, tip mass, full hub inertia, damping): the
    compiled derivative equals the generic-invariant formulation to rounding."""
    model = HybridModel(general_spacecraft(damping=0.02), geometric_stiffening=stiff,
                        attitude=attitude, force_stations=((0, 4.0), (1, 5.0)))
    X = _states(model, rng, 9)
    T, F = rng.normal(size=(9, 3)), rng.normal(size=(9, 3))
    pf = rng.normal(size=(9, 2, 3))
    Fp, Mp, Q = eq.point_force_resultants(model._fs_phi, model._fs_r, X[:, model.sl_eta], pf)
    ref = eq.state_rate(model, X, T + Mp, F + Fp, Q)
    assert _rel(model.rhs(X, T, F, point_forces=pf), ref) < 1e-12          # a batch
    assert _rel(model.rhs(X[4], T[4], F[4], point_forces=pf[4]), ref[4]) < 1e-12   # one state


@pytest.mark.parametrize("method", ["rk4", "etd2"])
@pytest.mark.parametrize("craft", ["general", "default"])
def test_compiled_step_equals_readable_step(method, craft, rng):
    sc = general_spacecraft(damping=0.01) if craft == "general" else default_spacecraft()
    model = HybridModel(sc)
    integ = model.integrator(0.05, method)
    X = _states(model, rng, 6)
    T = rng.normal(size=(6, 3))
    ref = eq.exponential_step(lambda y: eq.state_rate(model, y, T), integ.matrices, X, method)
    ref[:, model.sl_att] /= np.linalg.norm(ref[:, model.sl_att], axis=1, keepdims=True)
    assert _rel(model.step(X, T, method=method), ref) < 1e-12
    one = model.step(X[2], T[2], method=method)
    assert one.shape == (model.nx,) and _rel(one, ref[2]) < 1e-12


@pytest.mark.parametrize("B", [kernels.PARALLEL_MIN_BATCH, kernels.PARALLEL_MIN_BATCH + 3 * kernels.BLOCK + 5])
def test_block_and_parallel_paths_equal_one_by_one(B, rng):
    """A batch stepped in blocks of BLOCK states on all cores (one padded block; several blocks
    and a padded last one) gives, state by state and bit for bit, what the
    single-state call (a block of one) gives: no result depends on the place of a state in its
    block nor on the block size."""
    model = HybridModel(general_spacecraft(damping=0.01))
    X = _states(model, rng, B)
    T = rng.normal(size=(B, 3))
    for fn in (model.rhs, model.step, lambda x, u: model.step(x, u, method="etd2")):
        whole = fn(X, T)
        single = np.stack([fn(X[i], T[i]) for i in range(B)])
        np.testing.assert_array_equal(whole, single)


def test_rigid_body_without_appendages_runs_compiled():
    J = np.diag([10.0, 20.0, 30.0])
    from flexsat_gym.dynamics import Hub, Spacecraft

    model = HybridModel(Spacecraft(Hub(mass=5.0, inertia=J, radius=0.3), []))
    w = np.array([0.1, 0.2, 0.3])
    x = model.step(model.state(omega=w), [0.0, 0.0, 0.0])
    # torque-free: |H| = |J omega| conserved by the step to the integrator's accuracy
    np.testing.assert_allclose(np.linalg.norm(J @ x[model.sl_omega]), np.linalg.norm(J @ w), rtol=1e-7)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_divergence_in_a_parallel_batch_names_time_member_and_component():
    """A non-finite value in one member of a large (parallel) batch propagates through the
    compiled step and is reported with the time, that member and the component."""
    model = HybridModel(general_spacecraft())
    B = kernels.PARALLEL_MIN_BATCH + kernels.BLOCK + 10   # member 70 in the second block
    X = np.tile(model.state(), (B, 1))
    X[70, model.sl_eta.start + 7] = np.inf
    out = model.step(X)
    assert not np.isfinite(out[70]).all() and np.isfinite(np.delete(out, 70, axis=0)).all()
    X[70, model.sl_eta.start + 7] = 0.0
    tq = np.zeros((B, 3))

    def torque(t, x):
        u = tq.copy()
        if t > 0.09:
            u[70, 1] = 1e300
        return u

    with pytest.raises(SimulationDivergedError,
                       match=r"t = 0\.15 s in batch member 70: V_x, .*omega_x .*diverged"):
        model.simulate(X, np.arange(0, 0.5, 0.05), torque=torque)


def test_import_compiles_nothing_and_the_first_step_compiles_or_loads_once():
    """Kernels are compiled lazily: after ``import flexsat_gym`` no kernel has a compiled
    signature; using an env adds exactly one serial one (loaded from the disk cache when warm),
    and the parallel driver stays uncompiled until a batch of PARALLEL_MIN_BATCH is stepped."""
    import subprocess
    import sys

    code = (
        "import gymnasium as gym, flexsat_gym\n"
        "from flexsat_gym.dynamics import kernels\n"
        "print(len(kernels.run.signatures), len(kernels.run_parallel.signatures))\n"
        "env = gym.make('FlexSat-Vibration-v0'); env.reset(seed=0)\n"
        "for _ in range(3): env.step(env.action_space.sample())\n"
        "print(len(kernels.run.signatures), len(kernels.run_parallel.signatures))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["0", "0", "1", "0"]


def test_parallel_driver_survives_fork_and_concurrent_threads():
    """A process that has stepped a parallel batch can fork a child that steps one again
    (GNU OpenMP, numba's default layer on Linux without TBB, kills such a child), and two threads
    may step parallel batches at once (the workqueue layer aborts on concurrent launches unless
    they are serialised).  Fresh interpreter, so the layer is chosen here, not by earlier tests."""
    import subprocess
    import sys

    code = (
        "import multiprocessing as mp, threading, numpy as np, numba\n"
        "from flexsat_gym.dynamics import HybridModel, default_spacecraft, kernels\n"
        "m = HybridModel(default_spacecraft())\n"
        "X = np.repeat(m.state(omega=[0.01, 0.02, 0.03])[None], kernels.PARALLEL_MIN_BATCH, 0)\n"
        "ref = m.step(X, np.full((len(X), 3), 0.1), dt=0.05, method='rk4')\n"
        "def child(q):\n"
        "    q.put(m.step(X, np.full((len(X), 3), 0.1), dt=0.05, method='rk4'))\n"
        "q = mp.get_context('fork').Queue(); p = mp.get_context('fork').Process(target=child, args=(q,))\n"
        "p.start(); got = q.get(timeout=120); p.join(timeout=60)\n"
        "res = []\n"
        "ts = [threading.Thread(target=lambda: [res.append(m.step(X, np.full((len(X), 3), 0.1), dt=0.05,"
        " method='rk4')) for _ in range(20)]) for _ in range(2)]\n"
        "[t.start() for t in ts]; [t.join() for t in ts]\n"
        "print(p.exitcode, np.array_equal(got, ref), len(res), all(np.array_equal(r, ref) for r in res),"
        " numba.threading_layer())\n"
    )
    env = {k: v for k, v in __import__("os").environ.items() if k != "NUMBA_THREADING_LAYER"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    exitcode, same, n, all_same, layer = out.stdout.split()
    assert (exitcode, same, n, all_same) == ("0", "True", "40", "True"), out.stdout
    assert layer in ("tbb", "workqueue"), layer


def test_threads_stepping_one_model_state_by_state_get_their_own_results(rng):
    """The kernels release the GIL and the state-by-state driver keeps its work arrays per
    thread: two threads stepping one model at once get, bit for bit, what each gets alone
    (shared work arrays would mix the two trajectories)."""
    import threading

    model = HybridModel(default_spacecraft())
    xs = [model.state(omega=rng.normal(size=3) * 0.1, eta=rng.normal(size=model.n_elastic) * 1e-2)
          for _ in range(2)]

    def trajectory(x, out, i):
        for _ in range(300):
            x = model.step(x, [0.1, -0.05, 0.02])
        out[i] = x

    alone = [None, None]
    for i in range(2):
        trajectory(xs[i], alone, i)
    together = [None, None]
    ts = [threading.Thread(target=trajectory, args=(xs[i], together, i)) for i in range(2)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    for a, b in zip(alone, together, strict=True):
        np.testing.assert_array_equal(a, b)
