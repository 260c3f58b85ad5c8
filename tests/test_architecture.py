"""The house rules of the package, checked on its source (beside import-linter's contracts).

import-linter (``lint-imports`` in .ci/run, contracts in pyproject.toml) checks the layers, the
simulator's separation and the absence of cycles; these tests check what it cannot see:
imports at module top, private names kept inside their subpackage, ``__all__`` everywhere, and
the contracts themselves against a module that breaks them.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
from pathlib import Path

import pytest

import tissuestress as ts

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "tissuestress"
PLUGIN = REPO / "plugins" / "napari_tissuestress"
#: the only modules whose imports may wait for first use (optional dependencies)
OPTIONAL_ROOTS = {"dask", "distributed", "zarr", "napari", "magicgui", "qtpy"}
#: import-linter's command (installed with the test extra)
LINT_IMPORTS = shutil.which("lint-imports") or "lint-imports"
LAYERS = ("util", "theory", "io", "junctions", "stress", "sim", "report", "workflow", "cli")


def _sources(*roots: Path) -> list[Path]:
    return sorted(p for r in roots for p in r.rglob("*.py") if "__pycache__" not in p.parts)


def _module_name(path: Path) -> str:
    if path.is_relative_to(PACKAGE):
        rel = path.relative_to(REPO).with_suffix("")
    else:
        rel = Path("napari_tissuestress") / path.relative_to(PLUGIN).with_suffix("")
    parts = list(rel.parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _function_imports(tree: ast.AST):
    """(line, imported top-level name) of every import statement inside a function."""
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import):
                    yield from ((node.lineno, a.name.split(".")[0]) for a in node.names)
                elif isinstance(node, ast.ImportFrom):
                    root = "." if node.level else (node.module or "").split(".")[0]
                    yield node.lineno, root


def test_imports_stand_at_module_top():
    hidden = [f"{p.relative_to(REPO)}:{line} ({root})"
              for p in _sources(PACKAGE, PLUGIN)
              for line, root in _function_imports(ast.parse(p.read_text()))
              if root not in OPTIONAL_ROOTS]
    assert not hidden, "imports inside functions:\n" + "\n".join(hidden)


def test_optional_dependencies_load_through_one_helper():
    """In the library, dask and zarr are loaded only by util.optional (the plugin may import
    napari, which it needs anyway)."""
    direct = []
    for p in _sources(PACKAGE):
        if p.name == "optional.py":
            continue
        for node in ast.walk(ast.parse(p.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            direct += [f"{p.relative_to(REPO)}: {n}" for n in names
                       if n.split(".")[0] in OPTIONAL_ROOTS]
    assert not direct, direct


def _subpackage(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "tissuestress" else parts[0]


def _private_uses(path: Path, own: str):
    """Underscore names taken from another subpackage's module: ``from m import _x`` and
    ``m._x`` where ``m`` was imported from the package."""
    tree = ast.parse(path.read_text())
    alias_of = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and not node.level and (node.module or "").startswith(
                ("tissuestress", "napari_tissuestress")):
            for a in node.names:
                target = f"{node.module}.{a.name}"
                if a.name.startswith("_") and not a.name.startswith("__"):
                    if _subpackage(node.module) != own:
                        yield node.lineno, f"from {node.module} import {a.name}"
                else:
                    alias_of[a.asname or a.name] = target
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and node.attr.startswith("_")
                and not node.attr.startswith("__") and isinstance(node.value, ast.Name)
                and node.value.id in alias_of):
            target = alias_of[node.value.id]
            if _subpackage(target) != own:
                yield node.lineno, f"{node.value.id}.{node.attr} ({target})"


def test_no_private_name_crosses_a_subpackage():
    """No underscore name is used outside its own subpackage: not by other layers, the plugin,
    the tests, the benchmarks or the scripts."""
    bad = []
    for p in _sources(PACKAGE, PLUGIN):
        own = _subpackage(_module_name(p))
        bad += [f"{p.relative_to(REPO)}:{ln}: {what}" for ln, what in _private_uses(p, own)]
    for p in _sources(REPO / "tests", REPO / "benchmarks", REPO / "scripts"):
        bad += [f"{p.relative_to(REPO)}:{ln}: {what}" for ln, what in _private_uses(p, "")]
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("layer", LAYERS)
def test_every_subpackage_declares_all_and_a_layer_paragraph(layer):
    mod = getattr(ts, layer) if layer != "cli" else __import__("tissuestress.cli").cli
    assert isinstance(mod.__all__, list) and mod.__all__
    missing = [n for n in mod.__all__ if not hasattr(mod, n)]
    assert not missing, missing
    doc = mod.__doc__ or ""
    assert "This layer owns" in doc and ("import" in doc), f"{layer}: no layer paragraph"
    # every module file of the subpackage is reachable from it
    files = {p.stem for p in (PACKAGE / layer).glob("*.py") if not p.stem.startswith("_")}
    assert files <= set(mod.__all__), files - set(mod.__all__)


def test_the_top_level_names_a_user_starts_with():
    for name in ("open_movie", "read_frames", "edge_table", "extract", "infer", "run", "Options",
                 "MovieResult"):
        assert name in ts.__all__ and callable(getattr(ts, name))
    assert ts.infer is ts.stress.inference.infer
    assert ts.run is ts.workflow.pipeline.run


def test_import_linter_catches_a_module_that_breaks_the_layers(tmp_path):
    """The contracts are live: a copy of the package where the graph imports the simulator
    breaks two of them (layers, image side never imports sim), and the real tree keeps all."""
    tree = tmp_path / "repo"
    shutil.copytree(PACKAGE, tree / "tissuestress",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(PLUGIN, tree / "napari_tissuestress",
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", tree / "pyproject.toml")
    env_path = str(tree)
    ok = subprocess.run([LINT_IMPORTS], capture_output=True,
                        text=True, cwd=tree, env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
                        timeout=300)
    assert ok.returncode == 0, ok.stdout + ok.stderr
    graph = tree / "tissuestress" / "junctions" / "graph.py"
    graph.write_text(graph.read_text() + "\nfrom tissuestress.sim import state as _state\n")
    bad = subprocess.run([LINT_IMPORTS], capture_output=True,
                         text=True, cwd=tree, env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
                         timeout=300)
    assert bad.returncode != 0
    assert "the image side never imports the simulator BROKEN" in " ".join(bad.stdout.split())
