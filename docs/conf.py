"""Sphinx configuration of the flexsat_gym documentation site.

Sphinx + furo + MyST, as Gymnasium's site does: pages are MyST markdown (``docs/*.md``),
tutorials are Jupyter notebooks executed by myst-nb at every build, and two parts are generated
from the code at build time, so they cannot drift from it: one page per registered env id, from
the env's docstring and ``observation_layout()`` (``docs/_ext/envpages.py``), and the API
reference, an ``automodule`` for every public module (``docs/_ext/apipages.py``; the docstrings
are Google style, read by napoleon). Build: ``sphinx-build -W -b html docs docs/_build/html``
(warnings are errors; ``tests/test_docs.py`` runs exactly that).
"""

from __future__ import annotations

import os
import re
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))          # the flexsat_gym checkout these docs belong to
sys.path.insert(0, str(HERE / "_ext"))
# the notebook kernels are subprocesses: let them import the same checkout
os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (str(HERE.parent), os.environ.get("PYTHONPATH")) if p)

import flexsat_gym  # noqa: E402

project = "flexsat_gym"
author = "flexsat_gym developers"
copyright = "2026, flexsat_gym developers"
version = release = flexsat_gym.__version__

extensions = [
    "myst_nb",                      # MyST markdown pages + executed notebooks
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "envpages",                     # docs/_ext/envpages.py: one page per registered env id
    "apipages",                     # docs/_ext/apipages.py: the API reference, every public module
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "**.ipynb_checkpoints", "jupyter_execute"]
root_doc = "index"

myst_enable_extensions = ["colon_fence", "dollarmath", "deflist", "fieldlist"]
myst_heading_anchors = 3

# notebooks: run every one at each build; any error in a cell fails the build
nb_execution_mode = "force"
nb_execution_timeout = 300
nb_execution_raise_on_error = True
nb_execution_show_tb = True
nb_merge_streams = True

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_mock_imports: list[str] = []
autosummary_generate = False
napoleon_google_docstring = True     # the package's docstrings use Args:/Returns:/Attributes:
napoleon_numpy_docstring = False
napoleon_use_ivar = True             # "Attributes:" as fields (the dataclass fields are documented once)
autodoc_inherit_docstrings = False   # gymnasium's own (markdown) docstrings are theirs to render
nitpicky = False

html_theme = "furo"
html_title = f"flexsat_gym {release}"
html_static_path: list[str] = []
html_theme_options = {"source_repository": "", "navigation_with_keys": True}


def _markdown_docstrings(app, what, name, obj, options, lines):
    """Env classes keep their description in Gymnasium's markdown form (``## Description`` ...);
    it is rendered on the generated env pages, so the API entry points there."""
    if what == "class" and any(line.startswith("## ") for line in lines):
        lines[:] = ["Gymnasium environment; its full description (spaces, observation table, rewards,",
                    "starting state, episode end, arguments, version history) is rendered on the",
                    ":doc:`environment pages </envs/index>`.", ""]


_LITERAL = re.compile(r"(``.*?``|`[^`]*`)")


def _norm_bars(app, what, name, obj, options, lines):
    """The package's docstrings write norms as ``|x|``; reST would read ``|x|`` as a
    substitution. Escape ``|`` outside literals, literal blocks and tables."""
    literal_indent = None
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if literal_indent is not None:
            if stripped and indent <= literal_indent:
                literal_indent = None
            else:
                continue
        if stripped.startswith(("|", "+")):
            continue
        parts = _LITERAL.split(line)
        lines[i] = "".join(p if k % 2 else p.replace("|", "\\|") for k, p in enumerate(parts))
        if line.rstrip().endswith("::"):
            literal_indent = indent


def setup(app):
    app.connect("autodoc-process-docstring", _markdown_docstrings)
    app.connect("autodoc-process-docstring", _norm_bars)
