"""Package-level checks: lazy submodules, the CLI's command list, the physics citations."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import tissuestress as ts
from tissuestress import cli
from tissuestress.cli import app

REPO = Path(__file__).resolve().parents[1]


def test_every_name_in_all_resolves_in_a_fresh_interpreter():
    """``ts.<name>`` works for every name of ``__all__`` in a fresh interpreter, and every
    module file of a layer is importable under the name its folder gives it."""
    code = (
        "import importlib, pathlib, tissuestress as ts\n"
        "bad = [n for n in ts.__all__ if not hasattr(ts, n)]\n"
        "root = pathlib.Path(ts.__file__).parent\n"
        "mods = sorted('tissuestress.' + '.'.join(p.relative_to(root).with_suffix('').parts)\n"
        "              for p in root.glob('*/*.py') if p.stem != '__init__')\n"
        "bad += [m for m in mods if importlib.import_module(m).__name__ != m]\n"
        "assert not bad, bad\n"
        "print(len(mods))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, timeout=300)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) >= 50  # the layers' modules, none left behind at the top
    top = {p.stem for p in (REPO / "tissuestress").glob("*.py")}
    assert top == {"__init__", "__main__"}, top


def test_unknown_attribute_is_an_attribute_error():
    with pytest.raises(AttributeError, match="no attribute 'demo'"):
        ts.demo  # noqa: B018


def test_cli_lists_exactly_the_commands_that_exist(capsys):
    helpers = {"app", "words", "inputs", "fire_flags"}
    modules = {p.stem for p in (REPO / "tissuestress" / "cli").glob("*.py")
               if not p.stem.startswith("_")} - helpers
    assert set(app.COMMANDS) == modules
    parser = app.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == modules
    for name in app.COMMANDS:
        with pytest.raises(SystemExit) as stop:
            cli.main([name, "--help"])
        assert stop.value.code == 0
    assert "demo" not in capsys.readouterr().out


def test_physics_citations_name_sections_of_docs_physics_md():
    """Every ``docs/physics.md, "Section"`` cited in the code is a heading of that file."""
    text = (REPO / "docs" / "physics.md").read_text()
    headings = set(re.findall(r"^## (.+)$", text, flags=re.M))
    cited = {}
    for path in [*(REPO / "tissuestress").rglob("*.py"), *(REPO / "tests").glob("*.py")]:
        if path.name == Path(__file__).name:
            continue
        src = path.read_text()
        for m in re.finditer(r'physics\.md,?\s+(?:#\s*)?"([^"]+)"', src):
            cited.setdefault(" ".join(m.group(1).split()), []).append(path.name)
    assert cited, "no citation found (pattern broken?)"
    missing = {k: v for k, v in cited.items() if k not in headings}
    assert not missing, missing


def test_ci_runs_ruff_and_lint_imports_then_exactly_the_readme_test_command():
    readme = (REPO / "README.md").read_text()
    block = readme.split("Run the tests", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    (readme_cmd,) = [ln.strip() for ln in block.splitlines() if ln.strip()]
    ci = [ln.strip() for ln in (REPO / ".ci" / "run").read_text().splitlines()
          if ln.strip() and not ln.lstrip().startswith("#")]
    assert ci[-1] == readme_cmd
    lint = [i for i, ln in enumerate(ci) if "ruff check ." in ln and "lint-imports" in ln]
    assert lint and lint[0] < len(ci) - 1  # style and the layer contracts before the suite


# ----------------------------------------------------------------------------- packaging


def _pyproject():
    import tomllib

    return tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_packages_listed_in_pyproject_are_the_source_packages():
    """The explicit package list misses no package of the source tree (else a wheel lacks it)."""
    st = _pyproject()
    dirs = {"": REPO, **{k: REPO / v for k, v in st["package-dir"].items()}}
    found = set()
    for root_name, root in (("tissuestress", REPO / "tissuestress"),
                            ("napari_tissuestress", dirs["napari_tissuestress"])):
        for init in root.rglob("__init__.py"):
            rel = init.parent.relative_to(root).parts
            found.add(".".join((root_name, *rel)))
    assert found | {"napari_tissuestress.sample_data"} == set(st["packages"])


def test_sample_data_is_package_data_and_found_outside_a_checkout(tmp_path):
    """A non-editable install has the sample movie: the files the plugin needs are package data,
    and the plugin finds them in its installed folder, with no source checkout around (the
    installed layout of the wheel, rebuilt here; a real `pip install .` in a fresh venv is the
    check in docs/napari.md)."""
    import shutil

    from napari_tissuestress import samples as _sample_data

    st = _pyproject()
    src = REPO / st["package-dir"]["napari_tissuestress.sample_data"]
    shipped = st["package-data"]["napari_tissuestress.sample_data"]
    assert set(_sample_data.FILES) <= set(shipped)
    assert all((src / f).is_file() for f in shipped)
    assert sum((src / f).stat().st_size for f in shipped) < 1e6  # small
    site = tmp_path / "site"
    pkg = site / "napari_tissuestress"
    shutil.copytree(REPO / st["package-dir"]["napari_tissuestress"], pkg,
                    ignore=shutil.ignore_patterns("__pycache__"))
    (pkg / "sample_data").mkdir()
    for f in shipped:
        shutil.copy(src / f, pkg / "sample_data" / f)
    code = ("from napari_tissuestress import samples as s\n"
            "print(s.sample_folder())\n"
            "[(data, kw, kind)] = s.simulated_movie()\n"
            "print(data.shape, kind, len(kw['metadata']['ground_truth']))\n")
    env = {k: v for k, v in __import__("os").environ.items()
           if k not in ("TISSUESTRESS_SAMPLE_DATA", "PYTHONPATH")}
    env["PYTHONPATH"] = f"{site}{__import__('os').pathsep}{REPO}"  # tissuestress from the tree
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=300)
    assert out.returncode == 0, out.stderr
    folder, shape = out.stdout.splitlines()
    assert Path(folder) == pkg / "sample_data"
    import tifffile

    t, h, w = tifffile.imread(src / _sample_data.MOVIE).shape
    assert shape == f"({t}, {h}, {w}) labels {t}"
