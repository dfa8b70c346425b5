"""The package's structure (docs/architecture.md): the import-linter contracts hold (layers,
viz and control independent, no cycle between sibling modules; lazy imports count), no import
cycle anywhere, functions a reader can hold, no private name imported across modules, and the
architecture page lists every module as its docstring describes it."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "flexsat_gym"
sys.path.insert(0, str(ROOT / "docs" / "_ext"))
import architecture  # noqa: E402

#: the most lines and parameters (self/cls not counted) of a function outside the compiled kernels
MAX_LINES, MAX_PARAMS = 60, 8


def _need(module: str):
    if os.environ.get("FLEXSAT_CI"):
        return __import__(module)
    return pytest.importorskip(module)


def _sources():
    for path in sorted(PACKAGE.rglob("*.py")):
        yield path, ast.parse(path.read_text(encoding="utf-8"))


def _compiled(fn: ast.AST) -> bool:
    """A numba kernel: decorated with njit/jit/vectorize (``@njit``, ``@nb.njit(...)``)."""
    for d in getattr(fn, "decorator_list", []):
        node = d.func if isinstance(d, ast.Call) else d
        name = node.attr if isinstance(node, ast.Attribute) else getattr(node, "id", "")
        if name in ("njit", "jit", "vectorize", "guvectorize"):
            return True
    return False


def test_import_linter_contracts_hold():
    _need("importlinter")
    exe = shutil.which("lint-imports", path=str(Path(sys.executable).parent)) or shutil.which("lint-imports")
    out = subprocess.run([exe, "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert "3 kept, 0 broken" in out.stdout, out.stdout[-2000:]


def test_no_import_cycle_between_any_modules():
    grimp = _need("grimp")
    graph = grimp.build_graph("flexsat_gym")
    adj = {m: graph.find_modules_directly_imported_by(m) for m in graph.modules}
    index, low, stack, on, cycles = {}, {}, [], set(), []

    def visit(v):   # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in adj[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            # a package importing its own submodule (its __init__ re-exporting) is no cycle
            # unless that submodule imports something that imports the package back
            if len(comp) > 1:
                cycles.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for m in sorted(adj):
        if m not in index:
            visit(m)
    assert cycles == [], cycles


def test_functions_are_short_outside_the_compiled_kernels():
    long = []
    for path, tree in _sources():
        for fn in ast.walk(tree):
            if not isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)) or _compiled(fn):
                continue
            a = fn.args
            params = [*a.posonlyargs, *a.args, *a.kwonlyargs]
            n = len(params) + (a.vararg is not None) + (a.kwarg is not None)
            n -= bool(params and params[0].arg in ("self", "cls"))
            lines = fn.end_lineno - fn.lineno + 1
            if lines > MAX_LINES or n > MAX_PARAMS:
                long.append(f"{path.relative_to(ROOT)}:{fn.lineno} {fn.name}: {lines} lines, {n} parameters")
    assert long == [], "\n".join(long)


def test_no_private_name_is_imported_across_modules():
    found = []
    for path, tree in _sources():
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("flexsat_gym")):
                mod = node.module or ""
                private_mod = [p for p in mod.split(".") if p.startswith("_") and not p.startswith("__")]
                private_names = [a.name for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
                if private_mod or private_names:
                    found.append(f"{path.relative_to(ROOT)}:{node.lineno} from {'.' * node.level}{mod} "
                                 f"import {', '.join(a.name for a in node.names)}")
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("flexsat_gym") and any(p.startswith("_") for p in a.name.split(".")):
                        found.append(f"{path.relative_to(ROOT)}:{node.lineno} import {a.name}")
    assert found == [], "\n".join(found)


def test_architecture_page_lists_every_module_as_the_code_describes_it():
    text = architecture.PAGE.read_text(encoding="utf-8")
    assert architecture.page_table(text) == architecture.table(), \
        "docs/architecture.md is out of date: run python docs/_ext/architecture.py"
    assert all(first for _, first in architecture.modules()), \
        [name for name, first in architecture.modules() if not first]   # every module says what it holds


def test_architecture_layers_are_the_contract():
    import tomllib

    contract = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"][0]
    assert [layer.replace("flexsat_gym.", "") for layer in contract["layers"]] == list(architecture.LAYERS)
    picture = architecture.PAGE.read_text(encoding="utf-8").split("```text", 1)[1].split("```", 1)[0]
    positions = [picture.index(name) for layer in architecture.LAYERS for name in layer.split(" | ")[:1]]
    assert positions == sorted(positions), "the picture lists the layers top to bottom"


def test_ruff_finds_nothing():
    """The package, its tests and its docs extensions pass the linter with the project's rules
    (``[tool.ruff]`` in pyproject.toml: pycodestyle, pyflakes, isort, bugbear, pyupgrade)."""
    _need("ruff")
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "flexsat_gym", "tests", "docs/_ext"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
