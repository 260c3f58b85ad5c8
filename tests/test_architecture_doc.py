"""docs/architecture.md is what scripts/architecture_doc.py writes from the code now."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytest.importorskip("grimp")  # comes with import-linter (the test extra)


def _script():
    spec = importlib.util.spec_from_file_location("architecture_doc",
                                                  ROOT / "scripts" / "architecture_doc.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_committed_page_is_current():
    doc = _script()
    current = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    assert current == doc.build(), "run: python scripts/architecture_doc.py"


def test_page_has_every_layer_and_the_walk():
    doc = _script()
    text = doc.build()
    for layer in doc.layers():
        assert f"### `tissuestress.{layer}`" in text
    assert "## One TIFF to summary.json" in text and "`stress.inference.infer`" in text


def test_a_missing_function_in_the_walk_is_refused(monkeypatch):
    doc = _script()
    monkeypatch.setattr(doc, "WALK", [("a step", ["tissuestress.stress.inference.no_such"])])
    with pytest.raises(SystemExit, match="no_such"):
        doc.check_walk()
