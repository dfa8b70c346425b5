"""Speed and accuracy benchmark of the physics core (prints; no assertions).

    python -m flexsat_gym.dynamics.speed [--modes 4] [--dt 0.05] [--batch 1024] [--repeat 5]
                                         [--wheels]

For the default spacecraft it prints: control steps per second for one state and per env in a
batch, RHS evaluations per second, and the error of the env's integrator ("rk4", ETDRK4, one
step per control step) against the reference integrator (DOP853, rtol 1e-11) for a 20 s
three-axis bang-bang slew: hub attitude error [rad] and tip-deflection error as a fraction of
the tip deflection's RMS.  Plain RK4 is measured alongside at the smallest stable sub-step.
Timings are the median of ``--repeat`` runs on this machine, wall time and CPU time of the
process (all threads; on a shared machine the CPU figure is the steadier one); batches of
``kernels.PARALLEL_MIN_BATCH`` or more run on all of numba's threads, and once more on one.
``--wheels`` instead times, side by side in one run, the control step of the default spacecraft
driven by a body torque and of the same spacecraft with the four pyramid reaction wheels driven
by wheel torques (one state, and a batch), interleaved repeat by repeat, and prints the ratios;
then (unless ``--skip-accuracy``) the relative drift of the total angular momentum over
``--duration`` s with the wheels commanded at random within their limits, with the env's
integrator (wheels driven and idle) and with the reference one.
"""

from __future__ import annotations

import argparse
import os
import platform
import time


def _limit_threads() -> None:
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")


def _median_time(fn, n_inner: int, repeat: int) -> tuple[float, float]:
    """Median wall time and median CPU time of the process (all threads) per call [s]."""
    import numpy as np

    fn()
    ts, cs = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n_inner):
            fn()
        ts.append((time.perf_counter() - t0) / n_inner)
        cs.append((time.process_time() - c0) / n_inner)
    return float(np.median(ts)), float(np.median(cs))


def slew_torque(T: float, amplitude=(0.5, 0.5, 1.0)):
    """Three-axis bang-bang torque [N m]: +a for t < T/2, -a after (zero-order hold)."""
    import numpy as np

    a = np.asarray(amplitude, dtype=float)
    return lambda t, x: a if t < T / 2 else -a


def integrator_error(model, duration: float = 20.0, dt: float = 0.05, method: str = "rk4",
                     substeps: int = 1, reference=None):
    """Errors of ``method`` against the reference for the bang-bang slew.

    Returns a dict: ``attitude_error_rad`` (max over time of the rotation angle between the two
    attitudes), ``tip_error_m`` (max abs, appendage 0, both directions), ``tip_rms_m`` and
    ``tip_error_rel_rms`` (their ratio), plus the reference trajectory for reuse."""
    import numpy as np

    from .rotations import quat_multiply, quat_to_rotvec

    t = np.arange(0.0, duration + 0.5 * dt, dt)
    tq = slew_torque(duration)
    x0 = model.state()
    if reference is None:
        reference = model.simulate(x0, t, torque=tq, method="reference", dt=dt)
    xs = model.simulate(x0, t, torque=tq, method=method, dt=dt, substeps=substeps)
    qa, qb = model.quaternion(xs), model.quaternion(reference)
    qa_inv = qa * np.array([1.0, -1.0, -1.0, -1.0])
    ang = np.linalg.norm(quat_to_rotvec(quat_multiply(qa_inv, qb)), axis=-1)
    ta, tb = model.tip_deflection(xs, 0), model.tip_deflection(reference, 0)
    err = float(np.abs(ta - tb).max())
    rms = float(np.sqrt(np.mean(tb ** 2)))
    return {"attitude_error_rad": float(ang.max()), "tip_error_m": err, "tip_rms_m": rms,
            "tip_error_rel_rms": err / rms, "reference": reference}


class _Parser(argparse.ArgumentParser):
    """Bad arguments are a ValueError (one line), not a usage block and an exit."""

    def error(self, message: str):
        raise ValueError(" ".join(message.split()))


#: the range of each numeric argument: (low, high), both included
LIMITS = {"modes": (1, 12), "dt": (1e-4, 1.0), "batch": (1, 65_536), "repeat": (1, 1000),
          "duration": (0.1, 3600.0)}


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The benchmark's arguments; ValueError ``"argument --NAME: ..."`` for a bad one (a
    number that is not finite or outside :data:`LIMITS` included)."""
    p = _Parser(prog="python -m flexsat_gym.dynamics.speed", description=__doc__,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--modes", type=int, default=4, help="assumed modes per bending direction (default 4)")
    p.add_argument("--dt", type=float, default=0.05, help="control step [s] (default 0.05)")
    p.add_argument("--batch", type=int, default=1024, help="batch size for the batched timings (default 1024)")
    p.add_argument("--repeat", type=int, default=5, help="timing repeats; the median is printed (default 5)")
    p.add_argument("--duration", type=float, default=20.0, help="slew duration for the accuracy check [s]")
    p.add_argument("--skip-accuracy", action="store_true", help="timings only")
    p.add_argument("--wheels", action="store_true",
                   help="time the step with four reaction wheels against the torque step, and stop")
    args = p.parse_args(argv)
    for name, (lo, hi) in LIMITS.items():
        v = getattr(args, name)
        if not lo <= v <= hi:      # NaN fails too
            raise ValueError(f"argument --{name}: expected a number in [{lo:g}, {hi:g}], found {v}")
    return args


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark (ValueError for bad arguments, before anything runs)."""
    args = parse_args(argv)
    _limit_threads()
    import numpy as np  # after the thread limits (they count where numpy is not loaded yet)

    from . import HybridModel, default_spacecraft

    if args.wheels:
        _print_wheel_rows(args)
        if not args.skip_accuracy:
            _print_wheel_conservation(args)
        return 0
    model = HybridModel(default_spacecraft(n_modes=args.modes), dt=args.dt)
    print(f"flexsat_gym physics benchmark — {platform.processor() or platform.machine()}, "
          f"python {platform.python_version()}, numpy {np.__version__}")
    print(f"default spacecraft: {len(model.spacecraft.appendages)} appendages, {args.modes} modes per "
          f"direction, N = {model.n_elastic}, nx = {model.nx}; control step {args.dt} s")
    print(f"top free-free frequency {model.natural_frequencies().max():.1f} rad/s "
          f"(classical RK4 stability limit dt ≈ {2.785 / model.natural_frequencies().max():.4f} s)")
    rows, nsub = _timing_rows(model, args)
    print()
    print(f"{'what':<52} {'per call':>12} {'per state':>12} {'states/s':>12} {'CPU per state':>14}")
    for name, (t, c), n in rows:
        print(f"{name:<52} {t*1e6:>9.1f} µs {t/n*1e6:>9.2f} µs {n/t:>12,.0f} {c/n*1e6:>11.2f} µs")
    if not args.skip_accuracy:
        _print_accuracy(model, args, nsub)
    return 0


def _timing_rows(model, args: argparse.Namespace):
    """[(what, (wall, CPU) per call [s], states per call)] of the timed calls, and the classic
    RK4 sub-steps used."""
    import numba
    import numpy as np

    from .integrators import classic_rk4_step

    rng = np.random.default_rng(0)
    x1 = model.state(omega=(0.01, -0.02, 0.03), eta=rng.normal(size=model.n_elastic) * 1e-3)
    tq1 = np.array([0.1, -0.2, 0.3])
    B = args.batch
    XB = np.tile(x1, (B, 1))
    TB = np.tile(tq1, (B, 1))
    model.step(x1, tq1)  # build the integrators (matrix exponentials) outside the timing
    model.step(x1, tq1, method="etd2")
    rows = []
    t_rhs1 = _median_time(lambda: model.rhs(x1, tq1), 2000, args.repeat)
    t_rhsB = _median_time(lambda: model.rhs(XB, TB), 20, args.repeat)
    t_step1 = _median_time(lambda: model.step(x1, tq1), 500, args.repeat)
    t_stepB = _median_time(lambda: model.step(XB, TB), 10, args.repeat)
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    t_stepB1 = _median_time(lambda: model.step(XB, TB), 10, args.repeat)
    numba.set_num_threads(threads)
    t_e1 = _median_time(lambda: model.step(x1, tq1, method="etd2"), 500, args.repeat)
    t_eB = _median_time(lambda: model.step(XB, TB, method="etd2"), 10, args.repeat)
    rows.append(("RHS evaluation, one state", t_rhs1, 1))
    rows.append((f"RHS evaluation, batch {B}", t_rhsB, B))
    rows.append(("control step (rk4 = ETDRK4), one state", t_step1, 1))
    rows.append((f"control step (rk4 = ETDRK4), batch {B}, {threads} threads", t_stepB, B))
    rows.append((f"control step (rk4 = ETDRK4), batch {B}, one core", t_stepB1, B))
    rows.append(("control step (etd2 = ETD2RK), one state", t_e1, 1))
    rows.append((f"control step (etd2 = ETD2RK), batch {B}", t_eB, B))
    nsub = int(np.ceil(args.dt * model.natural_frequencies().max() / 2.0))
    t_c1 = _median_time(lambda: classic_rk4_step(model, x1, tq1, args.dt, nsub), 100, args.repeat)
    rows.append((f"control step (classic RK4, {nsub} sub-steps), one state", t_c1, 1))
    return rows, nsub


def _print_wheel_rows(args: argparse.Namespace) -> None:
    """The torque step and the reaction-wheel step timed side by side (repeats interleaved, so
    both see the same machine load), with their ratios."""
    import numpy as np

    from . import HybridModel, default_spacecraft

    plain = HybridModel(default_spacecraft(n_modes=args.modes), dt=args.dt)
    wheels = HybridModel(default_spacecraft(n_modes=args.modes, wheels=True), dt=args.dt)
    rng = np.random.default_rng(0)
    eta = rng.normal(size=plain.n_elastic) * 1e-3
    x_p = plain.state(omega=(0.01, -0.02, 0.03), eta=eta)
    x_w = wheels.state(omega=(0.01, -0.02, 0.03), eta=eta, wheel_speed=[100.0, -50.0, 30.0, 0.0])
    tq, wt = np.array([0.1, -0.2, 0.3]), np.array([0.1, -0.05, 0.02, 0.2])
    B = args.batch
    cases = {
        "one state": (lambda: plain.step(x_p, tq), lambda: wheels.step(x_w, wheel_torque=wt), 500, 1),
        f"batch {B}": (lambda: plain.step(np.tile(x_p, (B, 1)), np.tile(tq, (B, 1))),
                       lambda: wheels.step(np.tile(x_w, (B, 1)), wheel_torque=np.tile(wt, (B, 1))), 10, B),
    }
    print(f"control step (rk4 = ETDRK4), default spacecraft (N = {plain.n_elastic}): torque-driven vs "
          f"four reaction wheels driven (nx {plain.nx} vs {wheels.nx}); median of {args.repeat} "
          f"interleaved repeats")
    print(f"{'what':<14} {'torque':>12} {'wheels':>12} {'ratio (wall)':>13} {'ratio (CPU)':>12} "
          f"{'throughput drop':>16}")
    for name, (fp, fw, n, states) in cases.items():
        tp, tw = [], []
        for _ in range(args.repeat):
            tp.append(_median_time(fp, n, 1))
            tw.append(_median_time(fw, n, 1))
        (wp, cp), (ww, cw) = np.median(tp, axis=0), np.median(tw, axis=0)
        print(f"{name:<14} {wp / states * 1e6:>9.2f} µs {ww / states * 1e6:>9.2f} µs {ww / wp:>13.3f} "
              f"{cw / cp:>12.3f} {100 * (1 - wp / ww):>15.1f} %")


def _print_wheel_conservation(args: argparse.Namespace) -> None:
    """Relative drift of the total angular momentum (hub + beams + wheels) of the default
    spacecraft with its pyramid wheels, torque-free, beams initially at rest, wheels commanded
    at random."""
    import numpy as np

    from . import HybridModel, default_spacecraft

    model = HybridModel(default_spacecraft(n_modes=args.modes, wheels=True), dt=args.dt)
    rng = np.random.default_rng(1)
    x0 = model.state(omega=(0.02, -0.03, 0.05), wheel_speed=[100.0, -50.0, 20.0, 0.0])   # beams at rest
    t = np.arange(0.0, args.duration + 0.5 * args.dt, args.dt)
    cmds = rng.uniform(-1, 1, size=(len(t), model.n_wheels)) * model.wheel_arrays.max_torque

    def drift(method, driven):
        wt = (lambda tk, x: cmds[int(round(tk / args.dt))]) if driven else None
        H = model.angular_momentum(model.simulate(x0, t, method=method, wheel_torque=wt))
        return np.abs(H - H[0]).max() / np.linalg.norm(H[0])

    print()
    print(f"total angular momentum, {args.duration:g} s torque-free, wheels commanded at random "
          f"within their limits, relative drift:")
    idle, driven = drift("rk4", False), drift("rk4", True)
    print(f"  rk4 (ETDRK4, {args.dt:g} s): wheels idle {idle:.2e}, driven {driven:.2e} "
          f"(driven / (2 idle + 1e-9) = {driven / (2 * idle + 1e-9):.3f})")
    print(f"  reference (DOP853, rtol 1e-11), driven: {drift('reference', True):.2e}")


def _print_accuracy(model, args: argparse.Namespace, nsub: int) -> None:
    print()
    print(f"integrator vs reference (DOP853, rtol 1e-11), {args.duration:g} s three-axis bang-bang slew:")
    ref = None
    for method, sub in (("rk4", 1), ("etd2", 1), ("classic-rk4", nsub)):
        r = integrator_error(model, args.duration, args.dt, method, sub, reference=ref)
        ref = r["reference"]
        print(f"  {method:<12} x{sub:<2}  attitude error {r['attitude_error_rad']:.2e} rad   "
              f"tip error {r['tip_error_m']:.2e} m = {100*r['tip_error_rel_rms']:.3f} % of tip RMS "
              f"({r['tip_rms_m']:.2e} m)")


if __name__ == "__main__":
    try:
        raise SystemExit(main())
    except ValueError as exc:
        raise SystemExit(f"python -m flexsat_gym.dynamics.speed: error: {exc}") from None
