"""The flexsat command line: help texts and the physics/bench sub-commands run."""

import subprocess
import sys

import pytest

from flexsat_gym.cli import main


def test_help_lists_the_sub_commands(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for cmd in ("run", "physics", "bench", "envs", "viz", "replay"):
        assert cmd in out


def test_physics_prints_a_summary(capsys):
    assert main(["physics", "--duration", "1.0"]) == 0
    out = capsys.readouterr().out
    assert "16 elastic coordinates, 20 steps of 0.05 s" in out
    assert "free-free frequencies [Hz]: 0.615, 1.323" in out


def test_bench_physics_table_runs():
    out = subprocess.run([sys.executable, "-m", "flexsat_gym.cli", "bench", "--part", "physics",
                          "--physics-args", "--repeat 1 --batch 8 --skip-accuracy"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "control step (rk4 = ETDRK4), batch 8" in out.stdout
    assert "states/s" in out.stdout
