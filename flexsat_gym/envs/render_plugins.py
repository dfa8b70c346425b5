"""Render modes provided by other packages, found through Python entry points.

The envs draw ``rgb_array`` frames themselves (:mod:`flexsat_gym.envs.render`); any other render
mode is a plugin: an entry point in the group :data:`GROUP` whose name is the mode and whose
object is a class with

* ``available() -> bool`` (a static or class method): whether the mode can work in this
  installation (listed by ``render_modes()`` only then);
* ``__init__(env, **options)``: made when an env is created with that ``render_mode``;
* ``reset(obs, info, seed)``, ``step(obs, info, action)`` after the env's own, and ``close()``.

flexsat_gym's ``viz`` package declares ``rerun`` (``pyproject.toml``,
``[project.entry-points."flexsat_gym.render_modes"]``).
"""

from __future__ import annotations

import functools
import importlib
from importlib.metadata import EntryPoint, entry_points

import gymnasium as gym

__all__ = ["GROUP", "plugin_modes", "load_plugin"]

#: The entry-point group of render-mode plugins.
GROUP = "flexsat_gym.render_modes"

#: What a missing plugin needs, by mode.
_INSTALL = {"rerun": 'the visualisation extra: pip install "flexsat-gym[viz]"'}


@functools.lru_cache(maxsize=1)
def _entry_points() -> dict[str, EntryPoint]:
    """The plugins installed, by mode (read once: the installation does not change)."""
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def _load(ep: EntryPoint):
    """The entry point's object, after importing each package on its module's path (so that a
    package that cannot be imported counts as missing even when a submodule is loaded)."""
    parts = ep.module.split(".")
    for i in range(1, len(parts) + 1):
        importlib.import_module(".".join(parts[:i]))
    return ep.load()


def plugin_modes() -> list[str]:
    """The plugin render modes that can work here (their ``available()`` says so)."""
    out = []
    for name, ep in _entry_points().items():
        try:
            cls = _load(ep)
        except ImportError:
            continue
        if cls.available():
            out.append(name)
    return out


def load_plugin(mode: str):
    """The plugin class of render mode ``mode``; ``gymnasium.error.DependencyNotInstalled``
    (saying what to install) when it is not installed or cannot be imported."""
    need = _INSTALL.get(mode, "the package that provides it")
    ep = _entry_points().get(mode)
    if ep is None:
        raise gym.error.DependencyNotInstalled(
            f'render_mode="{mode}" needs {need} (no entry point {mode!r} in the group {GROUP!r})')
    try:
        return _load(ep)
    except ImportError as exc:
        raise gym.error.DependencyNotInstalled(
            f'render_mode="{mode}" needs {need} ({ep.value} could not be imported: {exc})'
        ) from exc
