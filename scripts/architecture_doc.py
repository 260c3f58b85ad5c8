"""Write docs/architecture.md from the code: the layers, what each owns, its modules and imports.

The layer order is the one import-linter enforces (the ``layers`` contract in pyproject.toml);
what a layer owns is the paragraph of its ``__init__`` docstring; its modules and their first
docstring lines are read from the source files; who imports whom is the import graph of
grimp (the graph import-linter checks). The walk of one TIFF to summary.json names functions
that must exist: the script stops with an error when one does not. tests/test_architecture_doc.py
checks that the committed page is what this script writes.

    python scripts/architecture_doc.py            # rewrite docs/architecture.md
    python scripts/architecture_doc.py --check    # exit 1 when the page is out of date
"""

from __future__ import annotations

import argparse
import ast
import importlib
import re
import sys
import tomllib
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "tissuestress"
PLUGIN = "napari_tissuestress"
OUT = ROOT / "docs" / "architecture.md"

#: One TIFF to summary.json: ``tissuestress infer movie.tif -o out/``, step by step (text, the
#: functions that do it). Each name is checked to exist when the page is written.
WALK = [
    ("The command line is parsed and the flags of `infer` (made from the options' parameter "
     "specifications) become the run's options, each value checked by its specification.",
     ["tissuestress.cli.app.main", "tissuestress.cli.infer.run",
      "tissuestress.cli.inputs.add_option_arguments", "tissuestress.cli.inputs.options_from_args",
      "tissuestress.workflow.options.Options", "tissuestress.util.params.Param.check"]),
    ("The paths become movies, one result folder each (a TIFF stack is one movie).",
     ["tissuestress.cli.inputs.find_movies", "tissuestress.workflow.batch.discover",
      "tissuestress.workflow.batch.MovieSpec"]),
    ("The batch runs each movie (here one) and records its provenance.",
     ["tissuestress.workflow.batch.run_batch", "tissuestress.workflow.batch.provenance",
      "tissuestress.workflow.runner.run_one"]),
    ("The pipeline opens the TIFF lazily, decides labels or skeleton from a sample of frames "
     "and takes the pixel size and frame interval from the file.",
     ["tissuestress.workflow.pipeline.run", "tissuestress.workflow.pipeline.run_iter",
      "tissuestress.io.open_movie", "tissuestress.io.formats.TiffSource",
      "tissuestress.io.movies.detect_kind", "tissuestress.workflow.pipeline.with_movie_units"]),
    ("Frame by frame, one frame in memory at a time: the junction graph (boundary lines "
     "filled, corners where three labels meet, edges traced between them, vertices refined and "
     "merged), then the frame's rows of the edge table.",
     ["tissuestress.workflow.pipeline.iter_frames", "tissuestress.junctions.graph.iter_graphs",
      "tissuestress.junctions.graph.extract", "tissuestress.junctions.graph_kernels.fill_lines",
      "tissuestress.junctions.graph_kernels.find_corners",
      "tissuestress.junctions.graph_kernels.trace_edges",
      "tissuestress.workflow.pipeline.process_frame", "tissuestress.junctions.graph.to_table"]),
    ("The edge table (in memory, or on disk past `max_table_mb`) goes to the tail every input "
     "shares; the cells are tracked over the movie; T1 events and divisions are read off the "
     "tracks.",
     ["tissuestress.workflow.edgestore.as_edge_store", "tissuestress.workflow.pipeline.finish",
      "tissuestress.workflow.stages.track_cells", "tissuestress.junctions.tracking.track", "tissuestress.junctions.tracking.t1_events",
      "tissuestress.junctions.tracking.divisions"]),
    ("The stress inference on the edge table: C(l, t) and F(ω, t) per frame, the R map over "
     "frames, its maximum (l*, ω*, R_max) with bootstrap intervals, C*(t), and the surrogate "
     "test of R_max; then the local stress map.",
     ["tissuestress.workflow.stages.infer_edges", "tissuestress.workflow.stages.edge_arrays",
      "tissuestress.stress.inference.infer", "tissuestress.junctions.edges.edge_arrays_from_chunks",
      "tissuestress.junctions.edges.cumulative", "tissuestress.junctions.edges.orientation",
      "tissuestress.stress.inference.correlation_map",
      "tissuestress.stress.significance.max_correlation_test",
      "tissuestress.workflow.stages.stress_map",
      "tissuestress.stress.stressmap.local_c_star"]),
    ("The bundle: frames.csv and summary.json made of the inference; the result folder is "
     "written whole: tables, maps and figures, summary.json last, in a hidden folder renamed "
     "into place.",
     ["tissuestress.workflow.result.bundle", "tissuestress.workflow.runner.save_result",
      "tissuestress.io.atomic_dir", "tissuestress.workflow.result.MovieResult.save",
      "tissuestress.io.write_table", "tissuestress.workflow.result.write_figures", "tissuestress.report.figures.r_map",
      "tissuestress.io.write_json"]),
]


def layers() -> list[str]:
    """The layers, top first, from the ``layers`` contract of pyproject.toml."""
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    for contract in conf["tool"]["importlinter"]["contracts"]:
        if contract["type"] == "layers":
            return list(contract["layers"])
    raise SystemExit("pyproject.toml has no import-linter layers contract")


def docstring(path: Path) -> str:
    return ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"))) or ""


def plain(text: str) -> str:
    """Sphinx roles and double backquotes as markdown code (``:mod:`.x``` -> ```x```)."""
    text = re.sub(r":(?:mod|func|class|data|meth|attr):`[.~]?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def first_line(text: str) -> str:
    """The summary of a docstring: its first paragraph, on one line."""
    para = text.strip().split("\n\n")[0] if text.strip() else ""
    return plain(" ".join(para.split()))


def owner_paragraph(text: str) -> str:
    """The paragraph of a layer docstring that says what the layer owns (else the second)."""
    paras = [" ".join(p.split()) for p in text.split("\n\n") if p.strip()]
    for p in paras:
        if "This layer owns" in p:
            return plain(p)
    return plain(paras[1] if len(paras) > 1 else (paras[0] if paras else ""))


def layer_of(module: str, names: list[str]) -> str:
    parts = module.split(".")
    if parts[0] == PLUGIN:
        return "plugin"
    return parts[1] if len(parts) > 1 and parts[1] in names else "(top)"


def import_graph():
    packages = [PACKAGE]
    try:
        importlib.import_module(PLUGIN)
        packages.append(PLUGIN)
    except ImportError:  # the plugin folder is not on the path: the page leaves it out
        pass
    return grimp.build_graph(*packages, include_external_packages=False), packages


def short(module: str) -> str:
    return module.removeprefix(PACKAGE + ".")


def check_walk() -> None:
    """Every function named in :data:`WALK` exists (else SystemExit naming it)."""
    for _, names in WALK:
        for name in names:
            parts = name.split(".")
            for k in range(len(parts), 0, -1):
                try:
                    obj = importlib.import_module(".".join(parts[:k]))
                except ImportError:
                    continue
                for attr in parts[k:]:
                    if not hasattr(obj, attr):
                        raise SystemExit(f"WALK names {name}, which does not exist")
                    obj = getattr(obj, attr)
                break
            else:
                raise SystemExit(f"WALK names {name}, whose module does not exist")


def layer_section(graph, names: list[str]) -> list[str]:
    edges: dict[str, set[str]] = {n: set() for n in names}
    for m in graph.modules:
        src = layer_of(m, names)
        if src not in edges:
            continue
        for d in graph.find_modules_directly_imported_by(m):
            dst = layer_of(d, names)
            if dst in names and dst != src:
                edges[src].add(dst)
    out = ["## The layers", "",
           "Top to bottom; a layer imports only layers below it (checked by `lint-imports` with "
           "the contracts of pyproject.toml). Arrows: the imports between layers that the code "
           "has now.", "", "```mermaid", "flowchart TD"]
    for n in names:
        out.append(f"    {n}[{n}]")
    for n in names:
        for d in sorted(edges[n], key=names.index):
            out.append(f"    {n} --> {d}")
    out += ["```", "", "| layer | imports | imported by |", "|---|---|---|"]
    for n in names:
        by = [m for m in names if n in edges[m]]
        out.append(f"| `{n}` | {', '.join(sorted(edges[n], key=names.index)) or '-'} | "
                   f"{', '.join(by) or '-'} |")
    return out + [""]


def package_section(graph, names: list[str], layer: str) -> list[str]:
    folder = ROOT / PACKAGE / layer
    doc = docstring(folder / "__init__.py")
    out = [f"### `{PACKAGE}.{layer}`: {first_line(doc)}", "", owner_paragraph(doc), "",
           "| module | what it is | imports from the package |", "|---|---|---|"]
    for path in sorted(folder.glob("*.py")):
        if path.stem == "__init__":
            continue
        mod = f"{PACKAGE}.{layer}.{path.stem}"
        deps = sorted(short(d) for d in graph.find_modules_directly_imported_by(mod)
                      if d.startswith(PACKAGE + ".") and d != f"{PACKAGE}.{layer}")
        desc = first_line(docstring(path)).replace("|", "\\|")
        out.append(f"| `{path.stem}` | {desc} | {', '.join(f'`{d}`' for d in deps) or '-'} |")
    return out + [""]


def plugin_section(graph, packages) -> list[str]:
    if PLUGIN not in packages:
        return []
    mods = sorted(m for m in graph.modules if m.startswith(PLUGIN))
    used = sorted({short(d) for m in mods for d in graph.find_modules_directly_imported_by(m)
                   if d.startswith(PACKAGE)})
    return [f"### `{PLUGIN}` (plugins/): the napari plugin, on top", "",
            first_line(docstring(ROOT / "plugins" / PLUGIN / "__init__.py")), "",
            f"Its modules ({', '.join(f'`{short(m)}`' for m in mods)}) import "
            + ", ".join(f"`{u}`" for u in used) + ".", ""]


def walk_section() -> list[str]:
    out = ["## One TIFF to summary.json", "",
           "`tissuestress infer movie.tif -o out/`, with the function that does each step:", ""]
    for i, (text, names) in enumerate(WALK, 1):
        out.append(f"{i}. {text} " + " → ".join(f"`{short(n)}`" for n in names) + ".")
    return out + ["", "The result folder `out/movie/` then holds `summary.json` (the numbers, "
                  "the parameters, the warnings and the provenance), the tables (`edges.parquet`,"
                  " `frames.csv`, ...), the arrays (`maps.npz`) and the figures (docs/data_model"
                  ".md).", ""]


def build() -> str:
    """The text of docs/architecture.md."""
    check_walk()
    names = layers()
    graph, packages = import_graph()
    out = ["# Architecture", "",
           "Generated by `python scripts/architecture_doc.py` from the code (layer order from "
           "the import-linter contract, paragraphs from each subpackage's `__init__` "
           "docstring, imports from the import graph); do not edit by hand.", ""]
    out += layer_section(graph, names)
    out += ["## What each layer owns", ""]
    for layer in names:
        out += package_section(graph, names, layer)
    out += plugin_section(graph, packages)
    out += walk_section()
    return "\n".join(out).rstrip() + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the page is out of date")
    args = ap.parse_args(argv)
    text = build()
    if args.check:
        current = OUT.read_text(encoding="utf-8") if OUT.is_file() else ""
        if current != text:
            print(f"{OUT} is out of date: run python scripts/architecture_doc.py",
                  file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text, encoding="utf-8")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
