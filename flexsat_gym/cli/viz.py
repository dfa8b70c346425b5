"""``flexsat viz`` and ``flexsat replay`` (rerun-sdk, the ``viz`` extra, and gymnasium are imported
inside the commands)."""

from __future__ import annotations

import argparse
import sys

from flexsat_gym.viz.recorder import DEFAULT_EXAGGERATION

VIZ_HELP = "run a policy or baseline on a FlexSat env and record it with rerun"
VIZ_DESCRIPTION = """\
Run a policy on a FlexSat environment and record every step with rerun: a 3-D view of the
spacecraft (the appendages as panels, deformed with the deflection exaggerated per episode so
that its peak shows at 10-15 % of the wing length, coloured on the env's fixed strain scale;
the torque; the target attitude as an orange ghost) beside tabs of time series (body rates,
attitude error, strain, tip deflection, torque, each reward term), all on the sim_time
timeline.

By default the recording is written to a file (works headless); open it with
`flexsat replay FILE.rrd`, or `flexsat replay FILE.rrd --web` for a browser. With --spawn a
viewer is started and shown live (needs a display).

examples:
  flexsat viz FlexSat-Vibration-v0 --policy zero --out vibration.rrd
  flexsat viz FlexSat-Slew-v0 --policy pd --episodes 3 --seed 1 --out slew.rrd
  flexsat viz FlexSat-Slew-v0 --policy runs/ppo_slew.zip --spawn
"""

REPLAY_HELP = "open a recording (.rrd) in the rerun viewer"
REPLAY_DESCRIPTION = """\
Open a recording written by `flexsat viz` (or the recording wrapper, or render_mode="rerun") in
a new rerun viewer of the installed rerun-sdk (its own window, even when another viewer runs).

  --web     serve the bundled web viewer on 127.0.0.1 instead and print the URL to open in a
            browser (works on a machine without a display; Ctrl-C stops it)
  --info    print what the file holds (no viewer, works headless)
  --verify  check that the installed rerun loads it

examples:
  flexsat replay slew.rrd
  flexsat replay slew.rrd --web --web-port 9090
"""


def _positive_int(s: str) -> int:
    v = int(s)
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, found {s}")
    return v


def _exaggeration(s: str) -> float | str:
    if s.strip().lower() == "auto":
        return "auto"
    try:
        v = float(s)
    except ValueError:
        v = float("nan")
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"expected 'auto' or a number >= 0, found {s}")
    return v


def _not_blank(what: str):
    """An argparse type: the string, unless it is empty or blank (never read as "none")."""
    def not_blank(s: str) -> str:
        if not s.strip():
            raise argparse.ArgumentTypeError(f"expected {what}, found {s!r}")
        return s
    return not_blank


def _port(s: str) -> int:
    v = int(s)
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"expected a TCP port 1..65535, found {s}")
    return v


def add_commands(subparsers) -> None:
    """Add ``viz`` and ``replay`` to the ``flexsat`` sub-command parsers."""
    fmt = argparse.RawDescriptionHelpFormatter
    v = subparsers.add_parser("viz", help=VIZ_HELP, description=VIZ_DESCRIPTION,
                              formatter_class=fmt)
    v.add_argument("env_id", metavar="ENV_ID",
                   help="environment id, e.g. FlexSat-Vibration-v0, FlexSat-Slew-v0, "
                        "FlexSat-Disturbance-v0")
    from flexsat_gym.agents.policy_names import BASELINE_POLICIES  # the control registry's names

    v.add_argument("--policy", default="zero", metavar="|".join(["PATH", *BASELINE_POLICIES]),
                   type=_not_blank("a model file or a policy name"),
                   help="a saved Stable-Baselines3 model (.zip), 'zero' (no torque), or a "
                        f"baseline controller: {', '.join(b for b in BASELINE_POLICIES if b != 'zero')} "
                        "(default: zero)")
    v.add_argument("--algo", default=None, metavar="NAME",
                   help="SB3 algorithm of a saved model (PPO, SAC, TD3, A2C, DDPG; default: "
                        "read from the file)")
    v.add_argument("--episodes", type=_positive_int, default=1, metavar="N",
                   help="episodes to run, laid end to end on sim_time (default 1)")
    v.add_argument("--seed", type=int, default=0, metavar="S",
                   help="reset seed of the first episode; episode i uses S + i (default 0)")
    v.add_argument("--out", default=None, metavar="FILE.rrd", type=_not_blank("a file name"),
                   help="write the recording here (default without --spawn: "
                        "flexsat_<ENV_ID>_<policy>_seed<S>.rrd)")
    v.add_argument("--force", action="store_true",
                   help="replace an existing recording (only a rerun .rrd file is ever replaced; "
                        "without --force an existing file is an error)")
    v.add_argument("--spawn", action="store_true",
                   help="start a rerun viewer and stream to it live (needs a display: without "
                        "one it stops at once and says what to do); with --out also writes the "
                        "file")
    v.add_argument("--exaggeration", type=_exaggeration, default=DEFAULT_EXAGGERATION,
                   metavar="auto|X",
                   help="factor on elastic deflections in the 3-D view; 'auto' (default) "
                        "chooses it per episode so that the peak tip deflection shows at 10-15 %% "
                        "of the wing length (stated in the view title)")
    v.add_argument("--max-steps", type=_positive_int, default=None, metavar="N",
                   help="stop an episode after N steps (default: the env's own limit)")
    v.add_argument("--stochastic", action="store_true",
                   help="sample actions from a stochastic policy (default: deterministic)")
    v.set_defaults(func=_cmd_viz)

    r = subparsers.add_parser("replay", help=REPLAY_HELP, description=REPLAY_DESCRIPTION,
                              formatter_class=fmt)
    r.add_argument("file", metavar="FILE.rrd", type=_not_blank("a file name"),
                   help="the recording to open")
    r.add_argument("--info", action="store_true",
                   help="print the recording's properties, entities and time span; no viewer")
    r.add_argument("--verify", action="store_true",
                   help="check that the installed rerun can load the file (rerun rrd verify); "
                        "no viewer")
    r.add_argument("--web", action="store_true",
                   help="serve the web viewer on 127.0.0.1 and print its URL (no display needed)")
    r.add_argument("--web-port", type=_port, default=None, metavar="PORT",
                   help="HTTP port of the web viewer with --web (default: a free port)")
    r.set_defaults(func=_cmd_replay)


def _no_display(command: str) -> bool:
    """True (after the one error line) when no viewer window can be shown here."""
    from flexsat_gym.viz.rerun_sdk import NoDisplayError, check_display

    try:
        check_display()
    except NoDisplayError as exc:
        print(f"flexsat {command}: error: {exc}", file=sys.stderr)
        return True
    return False


def _cmd_viz(args: argparse.Namespace) -> int:
    from flexsat_gym.viz.rerun_sdk import RerunNotInstalledError, require_rerun

    if args.spawn and _no_display("viz"):   # first: before the env is made or a policy loaded
        return 2
    try:
        require_rerun()
    except RerunNotInstalledError as exc:
        print(f"flexsat viz: {exc}", file=sys.stderr)
        return 2
    from pathlib import Path

    from flexsat_gym.util.files import RERUN_RECORDING, check_overwrite, check_writable

    out = _default_out(args)
    existed = out is not None and Path(out).exists()
    try:
        if out is not None:
            check_writable(out, "--out", directory_ok=False)
            check_overwrite(out, "--out", args.force, RERUN_RECORDING)
        res = _record(args, out)
    except (ValueError, ImportError, RuntimeError, OSError) as exc:   # rerun raises RuntimeError
        if out is not None and not existed and Path(out).is_file():
            Path(out).unlink()   # no half-written recording
        print(f"flexsat viz: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    rets = ", ".join(f"{r:.4g}" for r in res["returns"])
    print(f"flexsat viz: {args.env_id}, policy {res['policy']}, {len(res['returns'])} "
          f"episode(s), steps {res['lengths']}, returns [{rets}]")
    if res["path"] is not None:
        print(f"  recording: {res['path']}  (open it: flexsat replay {res['path']})")
    return 0


def _default_out(args: argparse.Namespace) -> str | None:
    """``--out``, or without it and without ``--spawn``
    ``flexsat_<ENV_ID>_<policy>_seed<S>.rrd``."""
    if args.out is not None or args.spawn:
        return args.out
    from pathlib import Path

    from flexsat_gym.agents.policy_names import BASELINE_POLICIES, PRIVILEGED_POLICIES
    from flexsat_gym.envs.naming import entity_name

    names = (*BASELINE_POLICIES, *PRIVILEGED_POLICIES)
    pol = args.policy if args.policy in names else Path(args.policy).stem
    return f"flexsat_{entity_name(args.env_id, 'env')}_{entity_name(pol, 'policy')}" \
           f"_seed{args.seed}.rrd"


def _record(args: argparse.Namespace, out: str | None) -> dict:
    """Make the env, resolve ``--policy`` on it and record the episodes
    (:func:`flexsat_gym.viz.record_rollouts`)."""
    from flexsat_gym.agents.policies import resolve_policy
    from flexsat_gym.viz.rollout import RolloutOptions, make_env, record_rollouts

    env = make_env(args.env_id)
    try:
        policy, name = resolve_policy(args.policy, env, algo=args.algo)
        opts = RolloutOptions(episodes=args.episodes, seed=args.seed, out=out, spawn=args.spawn,
                              exaggeration=args.exaggeration, max_steps=args.max_steps,
                              deterministic=not args.stochastic, progress=True)
        return record_rollouts(env, policy, opts, name=name)
    finally:
        env.close()


def _cmd_replay(args: argparse.Namespace) -> int:
    from pathlib import Path

    from flexsat_gym.viz.rerun_sdk import RerunNotInstalledError, require_rerun

    path = Path(args.file)
    problem = _rrd_problem(path)
    if problem is not None:
        print(f"flexsat replay: {problem}", file=sys.stderr)
        return 2
    try:
        rr, _ = require_rerun()
    except RerunNotInstalledError as exc:
        print(f"flexsat replay: {exc}", file=sys.stderr)
        return 2
    if args.info:
        return _print_info(path)
    if args.verify:
        return _verify(path, rr.__version__)
    if args.web:
        return _serve_web(path, args.web_port, rr.__version__)
    return _open_viewer(path, rr.__version__)


def _rrd_problem(path) -> str | None:
    """Why ``path`` is no rerun recording that can be opened (missing, unreadable, another
    format), or None."""
    if not path.is_file():
        return f"no such file: {path}"
    try:
        with open(path, "rb") as f:
            head = f.read(4)
    except OSError as exc:
        return f"error: {path}: cannot be read ({exc.strerror})"
    if not head.startswith(b"RRF"):   # rerun's file header (FourCC "RRF2")
        what = "empty" if not head else f"not a rerun recording (header {head!r}, expected b'RRF2')"
        return f"error: {path}: {what}"
    return None


def _print_info(path) -> int:
    """``flexsat replay --info``: the recording's properties, entities and time span."""
    import warnings

    from flexsat_gym.viz.readback import read_rrd

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            data = read_rrd(path)
        except (RuntimeError, ValueError, OSError) as exc:   # truncated or corrupt
            print(f"flexsat replay: error: {path}: cannot be read as a recording "
                  f"({' '.join(str(exc).split())})", file=sys.stderr)
            return 2
    t, _ = data.column("/plots/body_rates", "Scalars:scalars")
    print(f"{path}: application {data.application_id}, recording {data.recording_id}")
    print(f"  name: {data.recording_name}")
    for k, val in sorted(data.properties.items()):
        print(f"  {k}: {val}")
    span = f"{t[0]:.3f} .. {t[-1]:.3f} s" if len(t) else "empty"
    print(f"  sim_time: {len(t)} samples, {span}")
    print(f"  entities: {len([e for e in data.entity_paths if 'properties' not in e])}")
    return 0


def _serve_web(path, port: int | None, version: str) -> int:
    """``flexsat replay --web``: serve the web viewer until Ctrl-C, SIGTERM or SIGHUP (from
    the start on: whenever one arrives, the server is stopped)."""
    from flexsat_gym.viz.web import StopSignal, WebViewer, stop_on_signals

    web = WebViewer(path, web_port=port)
    try:
        with stop_on_signals():
            try:
                web.start()
            except RuntimeError as exc:
                print(f"flexsat replay: error: {exc}", file=sys.stderr)
                return 2
            print(f"flexsat replay: serving {path} with the web viewer of rerun {version}")
            print(f"  open {web.url}")
            print("  (listening on 127.0.0.1 only; Ctrl-C, SIGTERM or SIGHUP stops it)",
                  flush=True)
            return web.wait()
    except KeyboardInterrupt:
        return 0
    except StopSignal as stop:
        return 128 + stop.signum
    finally:
        web.stop()


def _open_viewer(path, version: str) -> int:
    """``flexsat replay``: a new native rerun viewer of its own, where there is a display."""
    import subprocess

    from flexsat_gym.viz.rerun_sdk import viewer_command

    if _no_display("replay"):
        return 2
    cmd = viewer_command(path)
    print(f"flexsat replay: opening {path} in a new rerun {version} viewer", file=sys.stderr)
    return subprocess.call(cmd)


def _verify(path, version: str) -> int:
    """``rerun rrd verify`` (which exits 0 even when verification fails): 0 only when it says
    at least one file verified and reports no error; else one line and exit status 2."""
    import re
    import subprocess

    r = subprocess.run([sys.executable, "-m", "rerun_cli", "rrd", "verify", str(path)],
                       capture_output=True, text=True)
    text = re.sub(r"\x1b\[[0-9;]*m", "", r.stdout + "\n" + r.stderr)
    ok = r.returncode == 0 and re.search(r"Error|ERROR", text) is None and \
        re.search(r"\b[1-9]\d* files? verified without error", text) is not None
    if ok:
        print(f"flexsat replay: {path}: verified with rerun {version}")
        return 0
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    why = next((ln for ln in lines if re.search(r"Error|ERROR", ln)), lines[-1] if lines else "no output")
    print(f"flexsat replay: error: {path}: verification failed ({why[:300]})", file=sys.stderr)
    return 2
