"""No public function of the package that takes a path runs code from the file it reads.

A crafted SB3-style ``model.zip`` holds pickles whose ``__reduce__`` writes a sentinel file (in
its ``data`` JSON as ``:serialized:`` entries, and as its torch ``.pth`` members), next to a
pickled ``vecnormalize.pkl`` of the same kind. Every public callable whose parameters name a
path (found by inspecting the ``flexsat_gym`` modules) is fed it, and the commands that take
models (``evaluate --policy``, ``viz --policy``, ``train --resume``) too: errors are fine, the
sentinel must never appear. A new public path-taking callable fails the test until it is
exercised here or listed as not reading models."""

from __future__ import annotations

import base64
import contextlib
import importlib
import inspect
import io
import json
import pickle
import pkgutil
import re
import warnings
import zipfile
from pathlib import Path

import pytest

import flexsat_gym

ENV_ID = "FlexSat-Vibration-v0"
#: a parameter that names a file to read (or a policy/model given as one)
PATH_NAME = re.compile(r"(^|_)(path|paths|file|filename|spec|zip|resume|rrd|checkpoint)(_|$)")
MODEL_NAME = {"model", "policy", "policies", "model_path"}
NON_PATH_TYPES = {"bool", "int", "float", "np.ndarray"}


class _Payload:
    """Unpickling it writes the sentinel file."""

    def __init__(self, sentinel: Path) -> None:
        self.sentinel = str(sentinel)

    def __reduce__(self):
        return (exec, (f"open({self.sentinel!r}, 'w').write('pwned')",))


def _real_model(folder: Path) -> Path:
    """A small PPO model saved by SB3 itself (the layout every crafted file copies)."""
    import gymnasium as gym

    sb3 = pytest.importorskip("stable_baselines3")
    model = sb3.PPO("MlpPolicy", gym.make(ENV_ID), n_steps=16, batch_size=16, device="cpu")
    folder.mkdir(parents=True, exist_ok=True)
    model.save(folder / "real.zip")
    return folder / "real.zip"


def _torch_payload(sentinel: Path) -> bytes:
    buf = io.BytesIO()
    try:
        import torch

        torch.save({"w": _Payload(sentinel)}, buf)
    except ImportError:
        buf.write(pickle.dumps(_Payload(sentinel)))
    return buf.getvalue()


def _crafted_runs(root: Path, sentinel: Path) -> list[Path]:
    """Run folders holding a ``model.zip`` copied from a real one: (a) every ``:serialized:``
    entry of its ``data`` a payload; (b) its torch members (``policy.pth``,
    ``policy.optimizer.pth``, ``pytorch_variables.pth``) payloads; (c) the real model beside a
    pickled ``vecnormalize.pkl`` payload."""
    real = _real_model(root / "real")
    blob = base64.b64encode(pickle.dumps(_Payload(sentinel))).decode()
    with zipfile.ZipFile(real) as f:
        members = {n: f.read(n) for n in f.namelist()}
    data = json.loads(members["data"])
    evil = {k: ({**v, ":serialized:": blob} if isinstance(v, dict) and ":serialized:" in v else v)
            for k, v in data.items()}
    evil["_last_obs"] = {":type:": "<class 'numpy.ndarray'>", ":serialized:": blob}
    variants = {"data": {**members, "data": json.dumps(evil).encode()},
                "torch": {**members, **{n: _torch_payload(sentinel) for n in members
                                        if n.endswith(".pth")}},
                "normalizer": members}
    out = []
    for name, content in variants.items():
        (root / name).mkdir()
        z = root / name / "model.zip"
        with zipfile.ZipFile(z, "w") as f:
            for n, b in content.items():
                f.writestr(n, b)
        out.append(z)
    (root / "normalizer" / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(sentinel)))
    return out


def _modules():
    for m in pkgutil.walk_packages(flexsat_gym.__path__, "flexsat_gym."):
        if m.name.endswith("__main__"):
            continue
        try:
            yield importlib.import_module(m.name)
        except ImportError:        # an optional extra missing
            continue


def _takes_a_path(obj) -> bool:
    try:
        sig = inspect.signature(obj)
    except (TypeError, ValueError):
        return False
    for p in sig.parameters.values():
        ann = str(p.annotation) if p.annotation is not inspect.Parameter.empty else ""
        if ann in NON_PATH_TYPES:
            continue
        if PATH_NAME.search(p.name):
            return True
        if p.name in MODEL_NAME and ("str" in ann or "Path" in ann or ann == "Any"):
            return True
    return False


def path_taking_callables() -> set[str]:
    """``module.name`` of every public function or class of the package taking a path."""
    found = set()
    for mod in _modules():
        for name, obj in vars(mod).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != mod.__name__:
                continue
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and _takes_a_path(obj):
                found.add(f"{mod.__name__}.{name}")
    return found


#: path-taking callables that never read a model or a pickle (why)
NOT_READING_MODELS = {
    "flexsat_gym.agents.progress.stop_requested": "reads a JSON progress file",
    "flexsat_gym.agents.progress.training_callback": "writes a JSON progress file",
    "flexsat_gym.agents.outputs.write_json": "writes JSON",
    "flexsat_gym.agents.statistics.performance_profile": "writes a PNG of results rows",
    "flexsat_gym.agents.policies.save_normalizer": "writes an .npz",
    "flexsat_gym.agents.policies.TrainedPolicy": "takes a loaded model object",
    "flexsat_gym.agents.policies.check_spaces": "takes a loaded policy object",
    "flexsat_gym.agents.evaluate.rollout": "takes a policy object",
    "flexsat_gym.agents.ars.PairedARS": "takes a policy object",
    "flexsat_gym.envs.episodes.policy_name": "takes a policy object",
    "flexsat_gym.envs.episodes.run_episode": "takes a policy object",
    "flexsat_gym.viz.rollout.record_rollouts": "takes a policy object",
    "flexsat_gym.viz.recorder.RecorderOptions": "a policy name and an output path",
    "flexsat_gym.viz.wrapper.EpisodeRecordingOptions": "a policy name",
    "flexsat_gym.viz.render_mode.RerunRenderMode": "writes a recording",
    "flexsat_gym.viz.rerun_sdk.viewer_command": "builds a command line",
    "flexsat_gym.viz.browser.capture": "hands an .rrd to rerun's web viewer in a browser",
    "flexsat_gym.util.files.check_writable": "creates a temporary file to test a folder",
    "flexsat_gym.util.files.check_overwrite": "reads the first bytes of a file",
    "flexsat_gym.envs.env.FlexSatEnv": "rerun_path: a recording written",
    "flexsat_gym.agents.evaluate.EvalSpec": "holds the spec; evaluate() is exercised",
    "flexsat_gym.agents.train.TrainSpec": "holds the spec; train() is exercised",
    "flexsat_gym.agents.train.make_callbacks": "writes logs into a run folder",
    "flexsat_gym.agents.main_job.main_job": "writes its run folder; loads only the models it trains",
    "flexsat_gym.agents.train.save_model": "writes a model and its statistics",
    "flexsat_gym.agents.wrappers.AgentIO": "takes a policy object",
    "flexsat_gym.util.files.atomic_write_bytes": "writes a file",
    "flexsat_gym.util.files.atomic_write_json": "writes a file",
    "flexsat_gym.util.files.atomic_write_text": "writes a file",
    "flexsat_gym.util.run_folder.is_run_folder": "looks for the marker file",
    "flexsat_gym.util.run_folder.run_folder_of": "looks for the marker file",
    "flexsat_gym.util.yaml_io.YamlDoc": "holds a YAML file's data",
    "flexsat_gym.util.yaml_io.YamlFileError": "an exception",
    "flexsat_gym.util.yaml_io.line_of": "looks up a line number",
}


@pytest.fixture(scope="module")
def crafted(tmp_path_factory):
    root = tmp_path_factory.mktemp("crafted")
    sentinel = root / "SENTINEL"
    runs = _crafted_runs(root, sentinel)
    # the payloads are live: unpickling one writes the sentinel
    pickle.loads((root / "normalizer" / "vecnormalize.pkl").read_bytes())
    assert sentinel.exists()
    sentinel.unlink()
    return runs, sentinel


def _env():
    import gymnasium as gym

    return gym.make(ENV_ID)


def _venv():
    import gymnasium as gym

    return gym.vector.SyncVectorEnv([lambda: gym.make(ENV_ID)])


def _exercises(z: Path, tmp: Path) -> dict:
    """``module.name`` -> a call feeding it the crafted model (or its folder / pickle)."""
    from flexsat_gym.agents import benchmark, evaluate, hyperparams, policies, train
    from flexsat_gym.cli import main
    from flexsat_gym.envs import config
    from flexsat_gym.util import resources, yaml_io
    from flexsat_gym.viz import readback, screenshots, web

    pkl = z.with_name("vecnormalize.pkl")
    return {
        "flexsat_gym.agents.policies.load_model":
            lambda: policies.load_model(z, "ppo", env=_env()),
        "flexsat_gym.agents.policies.load_trained":
            lambda: policies.load_trained(z, "ppo", env=_env()),
        "flexsat_gym.agents.policies.resolve_policy":
            lambda: [policies.resolve_policy(s, _env(), algo=a) for s in (str(z), str(z.parent))
                     for a in (None, "ppo")],
        "flexsat_gym.agents.policies.model_algo": lambda: policies.model_algo(z),
        "flexsat_gym.agents.policies.model_file": lambda: policies.model_file(z.parent),
        "flexsat_gym.agents.policies.run_config": lambda: policies.run_config(z),
        "flexsat_gym.agents.policies.normalizer_path": lambda: policies.normalizer_path(z),
        "flexsat_gym.agents.policies.load_normalizer": lambda: policies.load_normalizer(pkl),
        "flexsat_gym.agents.policies.is_model_path": lambda: policies.is_model_path(str(z)),
        "flexsat_gym.agents.evaluate.evaluate":
            lambda: evaluate.evaluate(evaluate.EvalSpec(ENV_ID, str(z), episodes=1, out=tmp / "ev",
                                                        plots=False, algo="ppo")),
        "flexsat_gym.agents.evaluate.record":
            lambda: evaluate.record(ENV_ID, str(z), 1, 0, tmp / "r.rrd", algo="ppo",
                                    progress=False),
        "flexsat_gym.agents.evaluate.plot_timeseries": lambda: None,   # writes a plot
        "flexsat_gym.agents.train.train":
            lambda: train.train(train.TrainSpec(ENV_ID, "ppo", 64, 0, tmp / "tr", resume=str(z),
                                                progress=False, quiet=True)),
        "flexsat_gym.agents.train.make_training":
            lambda: train.make_training(train.TrainSpec(ENV_ID, "ppo", 64, 0, tmp / "mt", resume=str(z)),
                                        {"n_envs": 2, "n_steps": 32, "batch_size": 32}, tmp, z),
        "flexsat_gym.agents.train.run_hyperparams":
            lambda: train.run_hyperparams(train.TrainSpec(ENV_ID, "ppo", 64, 0, tmp / "rh", hyperparams_file=z),
                                          ENV_ID, "ppo"),
        "flexsat_gym.agents.hyperparams.read_config": lambda: hyperparams.read_config(z),
        "flexsat_gym.agents.hyperparams.hyperparams_file": lambda: hyperparams.hyperparams_file("ppo", z),
        "flexsat_gym.agents.hyperparams.resolve_hyperparams":
            lambda: hyperparams.resolve_hyperparams("ppo", ENV_ID, z),
        "flexsat_gym.agents.benchmark.load_benchmark_config": lambda: benchmark.load_benchmark_config(z),
        "flexsat_gym.envs.config.read_yaml": lambda: config.read_yaml(z),
        "flexsat_gym.agents.policies.model_run_folder": lambda: policies.model_run_folder(z),
        "flexsat_gym.agents.policies.run_config_file": lambda: policies.run_config_file(z),
        "flexsat_gym.agents.policies.expected_normalizer": lambda: policies.expected_normalizer(z),
        "flexsat_gym.agents.policies.missing_normalizer":
            lambda: policies.missing_normalizer(z, {"hyperparams": {"normalize": True}}),
        "flexsat_gym.util.yaml_io.read_text": lambda: yaml_io.read_text(z),
        "flexsat_gym.util.yaml_io.read_yaml_file": lambda: yaml_io.read_yaml_file(z),
        "flexsat_gym.util.resources.config_path": lambda: resources.config_path(z),
        "flexsat_gym.viz.readback.read_rrd": lambda: readback.read_rrd(z),
        "flexsat_gym.viz.readback.RrdContents": lambda: None,   # read_rrd's result
        "flexsat_gym.viz.web.WebViewer": lambda: web.WebViewer(z),
        "flexsat_gym.viz.screenshots.record_task": lambda: None,     # records, reads no file
        "flexsat_gym.viz.screenshots.check_outputs": lambda: screenshots.check_outputs(
            ["slew"], z.parent, True),
        "cli: flexsat evaluate --policy": lambda: main(
            ["evaluate", ENV_ID, "--policy", str(z), "--algo", "ppo", "--episodes", "1", "--out",
             str(tmp / "cev")]),
        "cli: flexsat viz --policy": lambda: main(
            ["viz", ENV_ID, "--policy", str(z), "--algo", "ppo", "--max-steps", "2", "--out",
             str(tmp / "v.rrd")]),
        "cli: flexsat train --resume": lambda: main(
            ["train", ENV_ID, "--algo", "ppo", "--timesteps", "64", "--resume", str(z),
             "--out", str(tmp / "ctr")]),
    }


def test_discovery_finds_the_loaders():
    found = path_taking_callables()
    for must in ("flexsat_gym.agents.policies.load_model", "flexsat_gym.agents.policies.load_trained",
                 "flexsat_gym.agents.policies.resolve_policy", "flexsat_gym.viz.readback.read_rrd"):
        assert must in found, must


@pytest.mark.parametrize("variant", [0, 1, 2], ids=["data-pickles", "torch-pickles",
                                                    "vecnormalize-pickle"])
def test_no_path_taking_callable_unpickles(crafted, variant, tmp_path, capsys):
    runs, sentinel = crafted
    z = runs[variant]
    calls = _exercises(z, tmp_path)
    found = path_taking_callables()
    unclassified = sorted(found - set(calls) - set(NOT_READING_MODELS))
    assert not unclassified, ("public path-taking callables neither exercised here nor listed "
                              f"in NOT_READING_MODELS: {unclassified}")
    ran = []
    for name, call in calls.items():
        if not name.startswith("cli:") and name not in found:
            continue            # gone or renamed: nothing to exercise
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                call()
            except TypeError as exc:   # a call this test got wrong would exercise nothing
                assert not re.search(r"argument|positional|keyword", str(exc)), (name, exc)
            except BaseException:   # noqa: B036  (refusing the crafted file is the point)
                pass
        ran.append(name)
        assert not sentinel.exists(), f"{name} ran code from the crafted model"
    assert any(n.startswith("cli:") for n in ran) and len(ran) >= 10


def test_the_crafted_model_runs_its_code_when_trusted(crafted):
    """The check can fail: SB3's own loader (``trust_pickle=True``, the explicit opt-in)
    unpickles the crafted ``data`` entries and writes the sentinel."""
    from flexsat_gym.agents import policies

    runs, sentinel = crafted
    with warnings.catch_warnings(), contextlib.suppress(Exception):
        warnings.simplefilter("ignore")
        policies.load_model(runs[0], "ppo", env=_env(), trust_pickle=True)
    assert sentinel.exists()
    sentinel.unlink()
