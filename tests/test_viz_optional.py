"""flexsat_gym works without rerun; asking for rerun then says how to install it."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from flexsat_gym.dynamics import HybridModel, kane_spacecraft


def test_recorder_without_rerun_gives_install_error(monkeypatch):
    import flexsat_gym.viz as viz

    for mod in [m for m in sys.modules if m == "rerun" or m.startswith("rerun.")]:
        monkeypatch.delitem(sys.modules, mod)
    monkeypatch.setitem(sys.modules, "rerun", None)      # "import rerun" -> ImportError
    monkeypatch.setitem(sys.modules, "rerun.blueprint", None)
    assert not viz.rerun_available()
    with pytest.raises(viz.RerunNotInstalledError, match=r"install flexsat-gym\[viz\]"):
        viz.RerunRecorder(HybridModel(kane_spacecraft()), path="never-written.rrd")
    with pytest.raises(ImportError, match=r"install flexsat-gym\[viz\]"):   # an ImportError
        viz.read_rrd("never-read.rrd")


def test_import_flexsat_gym_without_rerun_installed():
    """In a fresh interpreter where rerun cannot be imported at all: the package, viz and the
    CLI parser import, and the recorder raises the install hint."""
    code = textwrap.dedent("""
        import sys, importlib.abc

        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path=None, target=None):
                if name == "rerun" or name.startswith(("rerun.", "rerun_")):
                    raise ModuleNotFoundError(f"No module named {name!r}", name=name)
                return None

        sys.meta_path.insert(0, Block())
        import flexsat_gym, flexsat_gym.viz, flexsat_gym.cli.viz
        from flexsat_gym.cli import build_parser
        build_parser()
        from flexsat_gym.dynamics import HybridModel, kane_spacecraft
        try:
            flexsat_gym.viz.RerunRecorder(HybridModel(kane_spacecraft()))
        except ImportError as exc:
            print("ERR", exc)
        assert not any(m == "rerun" or m.startswith("rerun.") for m in sys.modules)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert "ERR" in out.stdout and "install flexsat-gym[viz]" in out.stdout


def test_viz_extra_pins_the_verified_rerun_range():
    import re
    from pathlib import Path

    from flexsat_gym.viz.rerun_sdk import SUPPORTED

    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    m = re.search(r'^viz = \["rerun-sdk([^"]+)"\]', text, re.M)
    assert m and m.group(1) == SUPPORTED
    rr = pytest.importorskip("rerun")
    major_minor = tuple(int(v) for v in rr.__version__.split(".")[:2])
    lo, hi = re.findall(r"(\d+)\.(\d+)", SUPPORTED)
    assert tuple(map(int, lo)) <= major_minor < tuple(map(int, hi))
