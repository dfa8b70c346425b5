"""One documentation page per registered FlexSat env id, generated at build time.

Each page has Gymnasium's env-page form (description, action space, observation space, rewards,
starting state, episode end, arguments, version history) and is made from the code only:

* the ``## `` sections of the env class's docstring (the registered entry point's class), in
  their order;
* the id's registration (``max_episode_steps``, ``reward_threshold``, kwargs, entry points);
* the id's default environment: its spaces, ``observation_layout()`` (the observation table),
  its reward and task settings and its full configuration as YAML.

Per-id text in a shared docstring: a top-level bullet that starts with an env id
(``* ``FlexSat-Slew-v0`` — ...`` or ``* ``FlexSat-Slew``: ...``) is kept only on the pages of
that id's family (same name, any version); other bullets and paragraphs are kept everywhere.
Where a section has per-id bullets but none for this id (a newly registered id), the docstring
of the id's task class is shown instead. Markdown tables in the docstring's *Observation Space*
section are replaced by the table generated from ``observation_layout()``.

Used by ``docs/conf.py`` (Sphinx extension: ``setup``) and by ``tests/test_docs.py``.
"""

from __future__ import annotations

import importlib
import inspect
import re
from pathlib import Path

from pagesync import sync_pages

SECTION_ORDER = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                 "Episode End", "Info", "Arguments", "Version History")
_ID_BULLET = re.compile(r"^[*-] +(?:\*\*)?`{0,2}(FlexSat-[A-Za-z0-9_]+?)(?:-v\d+)?`{0,2}(?:\*\*)?[\s:—–-]")
_ROLE = re.compile(r":(?:py:)?(class|func|meth|mod|attr|data|obj|exc):`([^`]+)`")


def registered_ids() -> list[str]:
    """Every env id registered by ``import flexsat_gym`` (entry point inside the package)."""
    import gymnasium as gym

    import flexsat_gym  # noqa: F401  (registers the ids)

    ids = []
    for env_id, spec in gym.registry.items():
        ep = spec.entry_point if isinstance(spec.entry_point, str) else getattr(spec.entry_point, "__module__", "")
        if str(ep).startswith("flexsat_gym."):
            ids.append(env_id)
    return sorted(ids)


def page_name(env_id: str) -> str:
    """File stem of an id's page: ``FlexSat-Slew-v0`` -> ``flexsat-slew-v0``."""
    return env_id.lower()


def _entry_class(spec):
    ep = spec.entry_point
    if isinstance(ep, str):
        mod, _, name = ep.partition(":")
        return getattr(importlib.import_module(mod), name)
    return ep


def docstring_sections(cls) -> dict[str, str]:
    """``{title: body}`` of the ``## title`` sections of a class docstring (the text before the
    first heading, if any, under ``""``)."""
    doc = inspect.cleandoc(cls.__doc__ or "")
    sections: dict[str, list[str]] = {"": []}
    cur = ""
    for line in doc.splitlines():
        m = re.match(r"^##\s+(.+?)\s*$", line)
        if m:
            cur = m.group(1)
            sections[cur] = []
        else:
            sections[cur].append(line)
    return {k: "\n".join(v).strip() for k, v in sections.items() if "\n".join(v).strip() or k}


def _blocks(text: str) -> list[str]:
    """Split markdown into top-level blocks: each bullet (with its continuation lines), each
    paragraph, each table."""
    blocks: list[list[str]] = []
    cur: list[str] | None = None
    for line in text.splitlines():
        if not line.strip():
            cur = None
            blocks.append([""])
            continue
        starts_bullet = bool(re.match(r"^[*-] ", line))
        if cur is None or starts_bullet or (line.startswith("|") and not cur[0].startswith("|")):
            cur = [line]
            blocks.append(cur)
        else:
            cur.append(line)
    return ["\n".join(b) for b in blocks]


def filter_for(text: str, family: str) -> tuple[str, bool]:
    """Keep the id-bullets of ``family`` (e.g. ``FlexSat-Slew``) and every other block.
    Returns (text, whether the text had id-bullets but none of this family)."""
    out, had, mine = [], False, False
    for b in _blocks(text):
        m = _ID_BULLET.match(b)
        if m:
            had = True
            if m.group(1) != family:
                continue
            mine = True
        out.append(b)
    s = re.sub(r"\n{3,}", "\n\n", "\n".join(out)).strip()
    return s, had and not mine


def _preset_comment(name) -> str:
    """The leading ``#`` comment of a shipped env preset (its description), or ``""``."""
    if not isinstance(name, str):
        return ""
    try:
        from flexsat_gym.envs.config import env_presets, preset_dir

        if name not in env_presets():
            return ""
        text = (preset_dir("env") / f"{name}.yaml").read_text(encoding="utf-8")
    except (ImportError, OSError):
        return ""
    out = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        out.append(line.lstrip("#").strip())
    return " ".join(out)


def _myst(text: str) -> str:
    """reST roles in docstrings (``:class:`X```) -> MyST roles (``{class}`X```)."""
    return _ROLE.sub(lambda m: "{py:" + m.group(1) + "}`" + m.group(2) + "`", text)


def _drop_tables(text: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("|"))


def _fmt(v) -> str:
    import numpy as np

    a = np.asarray(v)
    if a.ndim and a.size and np.all(a == a.flat[0]):
        v = a.flat[0]
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.3g}"
    return str(v)


def observation_table(layout: dict) -> str:
    rows = ["| Slice | Channel | Elements | Unit | Scale | Noise std (unit) | Description |",
            "|---|---|---|---|---|---|---|"]
    for name, ch in layout.items():
        labels = ", ".join(f"`{x}`" for x in ch.labels)
        rows.append(f"| {ch.slice.start}:{ch.slice.stop} | `{name}` | {labels} | {ch.unit} | {_fmt(ch.scale)} | "
                    f"{_fmt(ch.noise_std)} | {ch.description.replace('|', '/')} |")
    return "\n".join(rows)


def _settings_table(d: dict) -> str:
    rows = ["| Setting | Value |", "|---|---|"]
    for k, v in d.items():
        rows.append(f"| `{k}` | `{v}` |")
    return "\n".join(rows)


def env_page(env_id: str) -> str:
    """The MyST markdown page of one registered env id."""
    import gymnasium as gym
    import yaml

    spec = gym.spec(env_id)
    cls = _entry_class(spec)
    env = gym.make(env_id)
    try:
        u = env.unwrapped
        cfg = u.config
        layout = u.observation_layout()
        obs_space, act_space = env.observation_space, env.action_space
        dt = float(cfg.dt)
        task_cls = type(u.core.task) if hasattr(getattr(u, "core", None), "task") else None
        cfg_dict = cfg.to_dict()
    finally:
        env.close()
    family = spec.name if spec.namespace is None else f"{spec.namespace}/{spec.name}"
    sections = docstring_sections(cls)
    task_doc = inspect.cleandoc(task_cls.__doc__) if task_cls is not None and task_cls.__doc__ else ""
    steps = spec.max_episode_steps
    lines = [f"# {env_id}", "",
             f"<!-- generated by docs/_ext/envpages.py from {cls.__module__}.{cls.__qualname__}: do not edit -->",
             ""]
    lines += ["| | |", "|---|---|",
              f"| Action Space | `{act_space}` |",
              f"| Observation Space | `Box(float32, shape={obs_space.shape})`, "
              f"bounds ±{float(obs_space.high.max()):g} |",
              f"| import | `gymnasium.make(\"{env_id}\")` |"]
    if spec.vector_entry_point is not None:
        lines.append(f"| vector | `gymnasium.make_vec(\"{env_id}\", num_envs=N, "
                     f"vectorization_mode=\"vector_entry_point\")` |")
    if steps is not None:
        lines.append(f"| max_episode_steps | {steps} ({steps * dt:g} s at dt = {dt:g} s) |")
    lines.append(f"| reward_threshold | {spec.reward_threshold} |")
    lines.append(f"| class | {{py:class}}`{cls.__module__}.{cls.__qualname__}` |")
    lines.append(f"| registered kwargs | `{spec.kwargs}` |")
    lines.append("")
    shown = set()
    for title in list(SECTION_ORDER) + [t for t in sections if t and t not in SECTION_ORDER]:
        if title in shown:
            continue
        shown.add(title)
        body = sections.get(title, "")
        body, none_for_me = filter_for(body, family)
        if title == "Observation Space":
            body = _drop_tables(body).strip()
        if not body and title not in ("Observation Space", "Episode End", "Arguments", "Starting State"):
            continue
        lines += [f"## {title}", ""]
        if body:
            lines += [_myst(body), ""]
        if none_for_me and title == "Description":
            preset = _preset_comment(spec.kwargs.get("config"))
            if preset:
                lines += [f"`{env_id}` uses the env preset `{spec.kwargs['config']}`: {preset}", ""]
            if task_doc:
                lines += [f"Its task: {_myst(task_doc.split(chr(10) + chr(10))[0])} "
                          f"({{py:class}}`{task_cls.__module__}.{task_cls.__qualname__}`)", ""]
        elif none_for_me and title == "Starting State" and task_doc:
            lines += [f"This id's task ({{py:class}}`{task_cls.__module__}.{task_cls.__qualname__}`):", "",
                      _myst(task_doc), ""]
        if title == "Observation Space":
            lines += [f"Observation layout of `{env_id}` with its default configuration "
                      f"(`env.unwrapped.observation_layout()`; `flexsat envs {env_id}` prints it), "
                      f"{obs_space.shape[0]} elements; the sensed value is `obs[slice] * scale`:", "",
                      observation_table(layout), ""]
        elif title == "Rewards":
            lines += [f"Reward settings of `{env_id}` (defaults; `gym.make(..., reward={{...}})` changes them):", "",
                      _settings_table(cfg_dict["reward"]), ""]
        elif title == "Starting State":
            lines += [f"Task settings of `{env_id}` (`gym.make(..., task={{...}})` changes them):", "",
                      _settings_table(cfg_dict["task"]), ""]
        elif title == "Episode End":
            if steps is not None:
                lines += [f"`{env_id}` is truncated after **{steps} steps** ({steps * dt:g} s); its "
                          f"`reward_threshold` is **{spec.reward_threshold}** (default settings).", ""]
        elif title == "Arguments":
            lines += [f"The default configuration of `{env_id}` as YAML (`flexsat envs {env_id} --yaml` prints "
                      f"it; any part of it can be passed to `gym.make` or saved as a YAML preset):", "",
                      "```yaml", yaml.safe_dump(cfg_dict, sort_keys=False).rstrip(), "```", ""]
    return "\n".join(lines).rstrip() + "\n"


def index_page(ids: list[str]) -> str:
    import gymnasium as gym

    lines = ["# Environments", "",
             "<!-- generated by docs/_ext/envpages.py; do not edit -->", "",
             "One page per registered id, generated from the code at every build. "
             "`flexsat envs` lists the same ids.", "",
             "| id | max_episode_steps | reward_threshold |", "|---|---|---|"]
    for env_id in ids:
        s = gym.spec(env_id)
        lines.append(f"| [{env_id}]({page_name(env_id)}.md) | {s.max_episode_steps} | {s.reward_threshold} |")
    lines += ["", "```{toctree}", ":hidden:", ""] + [page_name(i) for i in ids] + ["```", ""]
    return "\n".join(lines)


def write_pages(outdir: str | Path) -> list[Path]:
    """Write ``index.md`` and one page per id into ``outdir`` (files whose content is unchanged
    are left alone; pages of ids no longer registered are removed)."""
    ids = registered_ids()
    return sync_pages(outdir, {"index.md": index_page(ids),
                               **{f"{page_name(i)}.md": env_page(i) for i in ids}})


def _on_builder_inited(app) -> None:
    write_pages(Path(app.srcdir) / "envs")


def setup(app):
    app.connect("builder-inited", _on_builder_inited)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
