"""`flexsat benchmark --backend ray`: every training run and evaluation a Ray task on a local
Ray, the same run folders and results as the local backend, and resumption (issue 10, 8)."""

from __future__ import annotations

import json

import pytest
from _need import need

pytestmark = pytest.mark.integration

CONFIG = ("agents:\n  ppo: {algo: ppo, eval_every: 128}\nseeds: [0, 1]\n"
          "tasks:\n  FlexSat-Vibration-v0:\n    timesteps: {ppo: 128}\n    baselines: [pd]\n"
          "eval: {episodes: 1, seed: 5}\ntrain: {eval_episodes: 1, checkpoint_every: 0}\n"
          "hyperparams: {ppo: {n_envs: 2, n_steps: 64, batch_size: 64, n_epochs: 1}}\njobs: 1\n")


def _results(out):
    res = json.loads((out / "results.json").read_text())
    return {(r["policy"], r["seed"]): r["metrics"]["mean_return"] for r in res["results"]}


def test_benchmark_on_ray_equals_the_local_backend(tmp_path, capsys, monkeypatch):
    ray = need("ray", 'pip install "flexsat-gym[ray]"')
    from flexsat_gym.cli import main

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    cfg = tmp_path / "bench.yaml"
    cfg.write_text(CONFIG)
    local, onray = tmp_path / "local", tmp_path / "ray"
    assert main(["benchmark", "--config", str(cfg), "--out", str(local)]) == 0
    try:
        assert main(["benchmark", "--config", str(cfg), "--out", str(onray), "--backend", "ray"]) \
            == 0, capsys.readouterr().err
        printed = capsys.readouterr().out
        assert "ray: 2/2 training runs done" in printed and "ray: 2/2 evaluations done" in printed
        names = sorted(p.name for p in (onray / "runs").iterdir())
        assert names == sorted(p.name for p in (local / "runs").iterdir()) == \
            ["vibration_ppo_s0", "vibration_ppo_s1"]
        for n in names:
            assert (onray / "runs" / n / "model.zip").exists()
            assert (onray / "eval" / n / "metrics.json").exists()
        # same seeds, same code: the same results (training is deterministic on the CPU)
        a, b = _results(local), _results(onray)
        assert a.keys() == b.keys() == {("ppo", 0), ("ppo", 1), ("pd", None), ("oracle", None)}
        for k in a:
            assert b[k] == pytest.approx(a[k], rel=1e-6), k
        # resumption: the completed runs are reused, not trained again
        stamp = {n: (onray / "runs" / n / "model.zip").stat().st_mtime_ns for n in names}
        assert main(["benchmark", "--config", str(cfg), "--out", str(onray), "--backend", "ray"]) \
            == 0
        runs = [json.loads((onray / "runs" / n / "run.json").read_text()) for n in names]
        assert all(r["status"] == "completed" for r in runs)
        assert stamp == {n: (onray / "runs" / n / "model.zip").stat().st_mtime_ns for n in names}
        assert _results(onray) == b
    finally:
        ray.shutdown()
    assert main(["benchmark", "--config", str(cfg), "--out", str(local), "--address", "x"]) == 2
