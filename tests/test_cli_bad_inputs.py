"""The sweep of bad command-line inputs: every one is exactly one line on stderr, naming the
field, exit status 2, never a traceback (docs/reliability.md).  The invocations are
:data:`BAD` (hyperparameters, YAML nesting, env ids, benchmark arguments, empty values) plus,
by reference, the parameter lists of tests/test_cli_errors.py (:func:`_earlier`).  Beside the
sweep: the examples of every command's help parse (arguments and hyperparameters), the
hyperparameter and run-config checks as a Python API, the ``flexsat envs`` table, and the
``ray.init`` arguments of the Ray backend (with a stand-in ``ray`` module)."""

from __future__ import annotations

import argparse
import re
import shlex
import sys
import types

import pytest
import test_cli_errors

from flexsat_gym.cli import build_parser, main

DEEP = "a: " + "[" * 5000 + "]" * 5000          # a RecursionError in PyYAML's composer before
TRAIN = ["train", "FlexSat-Vibration-v0", "--algo", "ppo", "--timesteps", "64", "--no-progress",
         "--out", "{tmp}/o"]
EVALUATE = ["evaluate", "FlexSat-Vibration-v0", "--policy", "zero", "--episodes", "1", "--no-plots",
            "--out", "{tmp}/o"]

#: (argv, a word the one line must contain); "{tmp}" is the test's folder, "{deep}" a file of DEEP
BAD = [
    # hyperparameters: values checked for type and range before anything is built
    (TRAIN + ["--hyperparams", "n_steps:0"], "n_steps"),
    (TRAIN + ["--hyperparams", "batch_size:0"], "batch_size"),
    (TRAIN + ["--hyperparams", "batch_size:1"], "batch_size"),
    (TRAIN + ["--hyperparams", "policy:CnnPolicy"], "policy"),
    (TRAIN + ["--hyperparams", "net_arch:[-1]"], "net_arch"),
    (TRAIN + ["--hyperparams", "policy_kwargs:{net_arch: [-1]}"], "net_arch"),
    (TRAIN + ["--hyperparams", "normalize:{bogus: 1}"], "normalize"),
    (TRAIN + ["--hyperparams", "normalize:{norm_obs: false, norm_reward: true}"], "norm_obs"),
    (TRAIN + ["--hyperparams", "env_kwargs:[1]"], "env_kwargs"),
    (TRAIN + ["--hyperparams", "n_envs:true"], "n_envs"),
    (TRAIN + ["--hyperparams", "learning_rate:{a: 1}"], "learning_rate"),
    (TRAIN + ["--hyperparams", "learning_rate:-1e-3"], "learning_rate"),
    (TRAIN + ["--hyperparams", "gamma:1.5"], "gamma"),
    (TRAIN + ["--hyperparams", "residual:[1]"], "residual"),
    (TRAIN + ["--hyperparams", "n_steps:1", "n_envs:1"], "n_steps"),
    # YAML nested 5000 deep, in every way YAML comes in
    (TRAIN + ["--hyperparams", "learning_rate:" + "[" * 5000 + "]" * 5000], "nested deeper"),
    (TRAIN + ["--hyperparams-file", "{deep}"], "nested deeper"),
    (EVALUATE + ["--env-config", "{deep}"], "nested deeper"),
    (["envs", "FlexSat-Vibration-v0", "--config", "{deep}"], "nested deeper"),
    (["benchmark", "--config", "{deep}", "--out", "{tmp}/b"], "nested deeper"),
    # not a FlexSat id
    (["envs", "CartPole-v1"], "FlexSat-Vibration-v0"),
    # the speed benchmarks: every numeric argument finite and in range, checked before anything runs
    (["bench", "--physics-args", "--repeat 1e309"], "--repeat"),
    (["bench", "--physics-args", "--repeat 0"], "--repeat"),
    (["bench", "--physics-args", "--dt nan"], "--dt"),
    (["bench", "--physics-args", "--modes 0"], "--modes"),
    (["bench", "--physics-args", "--batch -4"], "--batch"),
    (["bench", "--physics-args", "--duration inf"], "--duration"),
    (["bench", "--part", "physics", "--env-args", "--seconds -1"], "--seconds"),
    (["bench", "--env-args", "--seconds -1"], "--seconds"),
    (["bench", "--env-args", "--seconds nan"], "--seconds"),
    (["bench", "--env-args", "--sizes 64 0"], "--sizes"),
    (["bench", "--env-args", "--rounds 0"], "--rounds"),
    (["bench", "--env-args", "--ppo-steps -5"], "--ppo-steps"),
    (["bench", "--env-args=--nope"], "--nope"),
    (["bench", "--physics-args", "'--repeat"], "--physics-args"),
    # an empty value is an error, never silently ignored
    (EVALUATE + ["--rerun", ""], "--rerun"),
    (EVALUATE + ["--env-config", ""], "--env-config"),
    (TRAIN + ["--hyperparams-file", ""], "--hyperparams-file"),
    (TRAIN + ["--resume", ""], "--resume"),
    (TRAIN + ["--hyperparams", ""], "--hyperparams"),
    (["run", "--out", ""], "--out"),
    (["benchmark", "--config", "", "--out", "{tmp}/b"], "--config"),
    (["envs", ""], "id"),
    # a device or another file where a YAML file or a model is expected: refused by type, and a
    # file's contents are never echoed ("{secret}" holds a token, "{zero_sc}" names /dev/zero)
    (TRAIN + ["--hyperparams-file", "/dev/zero"], "not a regular file"),
    (["envs", "FlexSat-Vibration-v0", "--config", "/dev/zero"], "not a regular file"),
    (["benchmark", "--config", "/dev/zero", "--out", "{tmp}/b"], "not a regular file"),
    (EVALUATE + ["--env-config", "/dev/zero"], "not a regular file"),
    (EVALUATE + ["--env-config", "{zero_sc}"], "not a regular file"),
    (EVALUATE + ["--env-config", "{secret_sc}"], "secret.txt"),
    (["envs", "FlexSat-Vibration-v0", "--config", "{secret_sc}"], "secret.txt"),
    (EVALUATE[:3] + ["/dev/zero"] + EVALUATE[4:], "/dev/zero"),
    (["viz", "FlexSat-Vibration-v0", "--policy", "{secret}", "--episodes", "1", "--out", "{tmp}/v.rrd"],
     "not a Stable-Baselines3 model file"),
]

#: the files the sweep's placeholders name, written into the test's folder
FILES = {"deep": ("deep.yaml", DEEP), "secret": ("secret.txt", "SECRET_TOKEN=abc123\n"),
         "secret_sc": ("secret_sc.yaml", "spacecraft: {secret}\n"),
         "zero_sc": ("zero_sc.yaml", "spacecraft: /dev/zero\n")}


def _earlier() -> list:
    """The (argv, word) parameter lists of tests/test_cli_errors.py, read from its marks."""
    out = []
    for fn in (test_cli_errors.test_other_bad_inputs, test_cli_errors.test_argument_errors_are_one_line_too):
        for mark in fn.pytestmark:
            if mark.name == "parametrize" and mark.args[0] == "argv, word":
                out += list(mark.args[1])
    return out


EARLIER = _earlier()


def _fill(text: str, names: dict) -> str:
    """``text`` with each ``{name}`` placeholder replaced (other braces, as in YAML, kept)."""
    for key, value in names.items():
        text = text.replace("{" + key + "}", value)
    return text


def _run(argv) -> int:
    try:
        return main(argv)
    except SystemExit as exc:     # argument errors leave through argparse
        return exc.code


def _one_line(capsys, rc, word) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2, (rc, err[-2000:])
    assert len(lines) == 1, err[-2000:]
    assert "Traceback" not in err and "error" in lines[0], err[-2000:]
    assert word in lines[0], (word, lines[0])
    return lines[0]


@pytest.mark.parametrize("argv, word", BAD + EARLIER, ids=lambda v: " ".join(v)[:70] if isinstance(v, list) else v)
def test_every_bad_invocation_is_one_line(argv, word, tmp_path, capsys):
    if argv[0] == "train" or argv[:1] == ["benchmark"]:
        pytest.importorskip("stable_baselines3")
    names = {"tmp": str(tmp_path)} | {key: str(tmp_path / name) for key, (name, _) in FILES.items()}
    for name, text in FILES.values():
        (tmp_path / name).write_text(_fill(text, names))
    argv = [_fill(a, names) for a in argv]
    rc = _run(argv)
    line = _one_line(capsys, rc, word)
    assert len(line) < 1200, line       # never a whole file or value echoed
    assert "SECRET_TOKEN" not in line and "abc123" not in line
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(n for n, _ in FILES.values())  # nothing written


def test_the_sweep_count():
    """The number the README's Reliability section states."""
    assert len(BAD) + len(EARLIER) == 59


# --------------------------------------------------------------------------- help examples
def _subparsers(parser) -> dict:
    return next(a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction))


def _examples(text: str) -> list[list[str]]:
    """The ``flexsat ...`` command lines of a help text's examples (continuations joined, the
    explanation after three spaces dropped, ``a && b`` split)."""
    lines = text[text.index("example"):].splitlines()
    out, i = [], 0
    while i < len(lines):
        line = lines[i].strip()
        while line.endswith("\\") and i + 1 < len(lines):
            i += 1
            line = line[:-1] + " " + lines[i].strip()
        i += 1
        if line.startswith("flexsat "):
            for part in re.split(r"\s{3,}", line)[0].split("&&"):
                out.append(shlex.split(part)[1:])
    return out


def _all_examples() -> list[list[str]]:
    p = build_parser()
    texts = [p.format_help(), *(q.format_help() for q in _subparsers(p).values())]
    return [argv for t in texts for argv in _examples(t)]


def test_there_are_examples_of_every_command():
    names = {argv[0] for argv in _all_examples()}
    assert names >= set(_subparsers(build_parser())) - {"replay"} and len(_all_examples()) > 12, names


@pytest.mark.parametrize("argv", _all_examples(), ids=lambda v: " ".join(v)[:70])
def test_every_help_example_parses(argv):
    """Each example parses through argparse, its --hyperparams through the hyperparameter parser
    and checks, and bench's nested arguments through the speed benchmarks' parsers."""
    args = build_parser().parse_args(argv)
    if args.command == "train" and args.hyperparams:
        pytest.importorskip("stable_baselines3")
        from flexsat_gym.agents.hyperparams import parse_overrides, resolve_hyperparams

        hp = parse_overrides(args.hyperparams)
        resolve_hyperparams(args.algo, args.env_id, None, hp)
    if args.command == "bench":
        from flexsat_gym.dynamics import speed as physics_speed
        from flexsat_gym.envs import speed as env_speed

        physics_speed.parse_args(shlex.split(args.physics_args))
        env_speed.parse_args(shlex.split(args.env_args))


def test_the_hyperparams_option_example_parses():
    pytest.importorskip("stable_baselines3")
    from flexsat_gym.agents.hyperparams import parse_overrides, resolve_hyperparams

    action = next(a for a in _subparsers(build_parser())["train"]._actions if "--hyperparams" in a.option_strings)
    example = shlex.split(action.help.split("e.g.", 1)[1])
    hp = parse_overrides(example)
    assert hp["learning_rate"] == 3e-4 and hp["policy_kwargs"] == {"net_arch": [64, 64]}
    resolve_hyperparams("ppo", "FlexSat-Vibration-v0", None, hp)


def test_numbers_as_users_write_them():
    from flexsat_gym.agents.hyperparams import parse_overrides

    hp = parse_overrides(["learning_rate:1e-3", "a:3e4", "b:-2.5E+2", "c:10", "d:'1e3'", "e:{x: [2e1]}",
                          "f:lin_1e-3", "g:.5", "h:true"])
    assert hp == {"learning_rate": 1e-3, "a": 3e4, "b": -250.0, "c": 10, "d": "1e3", "e": {"x": [20.0]},
                  "f": "lin_1e-3", "g": 0.5, "h": True}
    assert type(hp["a"]) is float and type(hp["c"]) is int


# --------------------------------------------------------------------------- Python API
def test_yaml_depth_limit():
    from flexsat_gym.util.yaml_io import MAX_DEPTH, YamlError, load

    assert load("[" * MAX_DEPTH + "]" * MAX_DEPTH)[0] is not None
    for text in (DEEP, "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1),
                 "a: &a " + "[" * 60 + "]" * 60 + "\nb: " + "[" * 60 + "*a" + "]" * 60):   # deeper by an alias
        with pytest.raises(YamlError, match=f"nested deeper than {MAX_DEPTH} levels"):
            load(text)


@pytest.mark.parametrize("run, word", [
    ({"algo": 5}, "algo"),
    ({"algo": "ppo", "hyperparams": {"residual": [1]}}, "residual"),
    ({"algo": "ppo", "hyperparams": {"learning_rate": {"a": 1}}}, "learning_rate"),
    ({"hyperparams": {"residual": [1]}}, "residual"),
    ({"hyperparams": [1]}, "hyperparams"),
    ({"env_id": 3}, "env_id"),
    ([1], "mapping"),
])
def test_check_run_config(run, word):
    pytest.importorskip("stable_baselines3")
    from flexsat_gym.agents.errors import AgentsError
    from flexsat_gym.agents.hyperparams import check_run_config

    with pytest.raises(AgentsError, match=word):
        check_run_config(run, "runs/x/config.yaml")


def test_shipped_hyperparameters_pass_the_checks():
    pytest.importorskip("sb3_contrib")
    from flexsat_gym.agents import main_job
    from flexsat_gym.agents.algorithms import ALGOS
    from flexsat_gym.agents.flexsat_envs import flexsat_env_ids
    from flexsat_gym.agents.hyperparams import check_hyperparams, check_run_config, resolve_hyperparams

    for algo in ALGOS:
        for env_id in flexsat_env_ids():
            hp = resolve_hyperparams(algo, env_id)
            check_run_config({"algo": algo, "env_id": env_id, "hyperparams": {k: v for k, v in hp.items()
                                                                              if not k.startswith("_")}})
    check_hyperparams("ppo", main_job.PPO)
    check_hyperparams("ars", {**main_job.ARS, **main_job.ARS_IO})


def test_envs_table_columns_line_up(capsys):
    from flexsat_gym.envs import ENV_IDS

    assert main(["envs"]) == 0
    rows = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("FlexSat-")]
    assert len(rows) == len(ENV_IDS)
    for col in ("task=", "max_episode_steps=", "reward_threshold="):
        assert len({r.index(col) for r in rows}) == 1, (col, rows)
    assert all(r[r.index("task=") - 2:r.index("task=")] == "  " for r in rows), rows


# --------------------------------------------------------------------------- Ray
class _FakeRay(types.ModuleType):
    """What ray_map uses of ray, recording ray.init's arguments."""

    def __init__(self):
        super().__init__("ray")
        self.calls: list = []

    def is_initialized(self):
        return False

    def init(self, address=None, **kw):
        self.calls.append({"address": address, **kw})

    def remote(self, **opts):
        return lambda fn: types.SimpleNamespace(remote=lambda x: ("ref", fn(x)))

    def wait(self, pending, num_returns=1):
        return pending[:num_returns], pending[num_returns:]

    def get(self, ref):
        return ref[1]

    def cancel(self, ref):
        pass


@pytest.mark.parametrize("address", [None, "HEAD:6379"])
def test_ray_binds_locally_unless_a_cluster_is_named(address, monkeypatch):
    from flexsat_gym.agents import backends

    fake = _FakeRay()
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert backends.ray_map(lambda x: 2 * x, [1, 2, 3], address=address, log=lambda *a: None) == [2, 4, 6]
    (kw,) = fake.calls
    assert kw["address"] == address and kw["include_dashboard"] is False
    if address is None:    # Ray starts here: every service on the loopback interface
        assert kw["_node_ip_address"] == "127.0.0.1" and kw["dashboard_host"] == "127.0.0.1"
        assert "runtime_env" not in kw
    else:                  # a cluster: its addresses are its own; the package travels with the job
        assert "_node_ip_address" not in kw and "py_modules" in kw["runtime_env"]
