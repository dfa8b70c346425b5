"""The documentation site: generated env pages (fast, always run) and the full Sphinx build with
its executed notebooks (marker ``docs``; part of the README's ``python -m pytest``).

Locally a missing docs tool skips the build test with the reason; with ``FLEXSAT_CI=1`` (set by
``.ci/run``) it fails instead."""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import flexsat_gym  # noqa: F401  (registers the ids)

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
envpages = importlib.import_module("envpages")


def _require(module: str) -> None:
    try:
        importlib.import_module(module)
    except ImportError as exc:
        if os.environ.get("FLEXSAT_CI") == "1":
            pytest.fail(f"{module} is needed for the docs build in CI: {exc}")
        pytest.skip(f"{module} not installed (pip install -e '.[docs]'): {exc}")


def _flexsat_ids() -> list[str]:
    return sorted(i for i, s in gym.registry.items() if str(s.entry_point).startswith("flexsat_gym."))


def test_every_registered_id_has_a_generated_page(tmp_path):
    paths = envpages.write_pages(tmp_path)
    ids = _flexsat_ids()
    assert len(ids) >= 3, ids
    assert envpages.registered_ids() == ids
    names = {p.name for p in paths}
    index = (tmp_path / "index.md").read_text()
    for env_id in ids:
        assert f"{env_id.lower()}.md" in names
        page = (tmp_path / f"{env_id.lower()}.md").read_text()
        assert page.startswith(f"# {env_id}\n")
        for title in ("Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                      "Episode End", "Arguments", "Version History"):
            assert f"\n## {title}\n" in page, (env_id, title)
        env = gym.make(env_id)
        layout = env.unwrapped.observation_layout()
        spec = env.spec
        env.close()
        for name, ch in layout.items():   # the table is the code's layout, row by row
            assert f"| {ch.slice.start}:{ch.slice.stop} | `{name}` |" in page, (env_id, name)
        assert f"after **{spec.max_episode_steps} steps**" in page
        assert f"[{env_id}]({env_id.lower()}.md)" in index


def test_page_keeps_only_its_own_id_bullets():
    doc = ("Intro paragraph.\n\n* ``FlexSat-Slew-v0`` — slew text\n  continued.\n"
           "* ``FlexSat-Vibration-v0`` — vibration text.\n* a general bullet\n")
    slew, missing = envpages.filter_for(doc, "FlexSat-Slew")
    assert "slew text\n  continued." in slew and "vibration text" not in slew
    assert "Intro paragraph." in slew and "a general bullet" in slew and not missing
    other, missing = envpages.filter_for(doc, "FlexSat-New")
    assert "slew text" not in other and "vibration text" not in other and missing


def test_page_of_an_id_without_its_own_bullets_shows_its_task():
    """A newly registered id whose family the shared docstring does not name gets its task
    class's docstring under the per-id sections."""
    from gymnasium.envs.registration import register

    env_id = "FlexSat-DocsProbe-v0"
    register(id=env_id, entry_point="flexsat_gym.envs.env:FlexSatEnv", max_episode_steps=7,
             reward_threshold=-1.0, kwargs={"task": "slew"})
    try:
        page = envpages.env_page(env_id)
        from flexsat_gym.envs.tasks import SlewTask

        assert SlewTask.__doc__.split(";")[0].strip() in page
        assert "``FlexSat-Slew-v0`` —" not in page
        assert "after **7 steps**" in page
    finally:
        del gym.registry[env_id]


def test_version_history_names_the_package_version_in_the_changelog():
    from flexsat_gym import __version__

    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert re.search(rf"^## {re.escape(__version__)}\b", changelog, re.M), __version__
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert re.search(r'^dynamic = \["version"\]', pyproject, re.M)
    assert 'version = { attr = "flexsat_gym.__version__" }' in pyproject


@pytest.mark.docs
def test_docs_build_with_warnings_as_errors(tmp_path):
    for mod in ("sphinx", "furo", "myst_parser", "myst_nb", "ipykernel", "matplotlib"):
        _require(mod)
    out = tmp_path / "html"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(ROOT), os.environ.get("PYTHONPATH"))))}
    r = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html",
                        "-d", str(tmp_path / "doctrees"), str(DOCS), str(out)],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=1200)
    assert r.returncode == 0, f"sphinx -W failed:\n{r.stdout[-4000:]}\n{r.stderr[-8000:]}"
    for env_id in _flexsat_ids():
        assert (out / "envs" / f"{env_id.lower()}.html").is_file(), env_id
    notebooks = sorted((DOCS / "tutorials").glob("*.ipynb"))
    assert notebooks
    for nb in notebooks:
        html = (out / "tutorials" / f"{nb.stem}.html").read_text(encoding="utf-8")
        assert "cell_output" in html, f"{nb.name} has no executed output"
    for part in ("dynamics", "envs", "control", "viz", "agents"):
        assert (out / "api" / f"{part}.html").is_file(), part


def test_api_reference_lists_every_public_module(tmp_path):
    """The generated API pages hold an automodule for every public module of each sub-package,
    so a module added to the code is documented without a docs edit."""
    import pkgutil

    apipages = importlib.import_module("apipages")
    apipages.write_pages(tmp_path)
    for sub in ("dynamics", "envs", "control", "viz", "agents"):
        page = (tmp_path / f"{sub}.md").read_text()
        pkg = importlib.import_module(f"flexsat_gym.{sub}")
        found = [m.name for m in pkgutil.iter_modules(pkg.__path__) if not m.name.startswith("_") and m.name != "cli"]
        assert found, sub
        for name in found:
            assert f".. automodule:: flexsat_gym.{sub}.{name}\n" in page, (sub, name)
    assert all(f"\n{s}\n" in (tmp_path / "index.md").read_text() for s in ("dynamics", "agents"))
