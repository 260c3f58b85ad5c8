"""What tissuestress says about every real movie in ../shared/data/real (docs/real_data.md).

Runs the pipeline with the default options (the CLI's) on each movie, writes the usual result
folders under ``--out`` (default /tmp/real_data_report), one summary figure per movie into
``docs/real_data_<name>.png`` (R map, C*(t), the significance null, and the test under every
detrending) and ``benchmarks/results/real_data.json`` with the numbers quoted in
docs/real_data.md. The data are third-party and are not copied into the repository.

Usage::

    OPENBLAS_NUM_THREADS=1 nice -n 10 python scripts/real_data_report.py
"""

from __future__ import annotations

import argparse
import os
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real"


def movies(real: Path) -> dict:
    f = real / "forsys_in_vivo"
    e = real / "epitools_wingdisc"
    return {
        "forsys_t0_t4": [str(f / f"t_{i}.tif") for i in range(5)],
        "forsys_exp_1": str(f / "exp_1.tif"),
        "forsys_test_nonzero": str(f / "test_nonzero.tif"),
        "epitools_8frames": str(e / "benchmark_CLabels_8frames.tif"),
        "epitools_single": str(e / "test_image-projected-segmented.tif"),
        "ishihara_wt3": str(real / "ishihara_wt3" / "skeleton_wt3.tif"),
    }


def detrend_table(res) -> list[dict]:
    """The test under every detrending (same C, F, seed)."""
    from tissuestress.stress import significance as S

    rows = []
    if res.cumulative.shape[0] < 3:
        return rows
    for d in S.DETRENDS:
        t = S.max_correlation_test(res.cumulative, res.orientation, detrend=d,
                                   n_surrogates=999, seed=0)
        rows.append({"detrend": d, "p_value": None if not np.isfinite(t.p_value)
                     else float(t.p_value),
                     "statistic": None if not np.isfinite(t.statistic) else float(t.statistic),
                     "null_q95": None if not t.null.size else t.null_quantile(0.95)})
    return rows


def figure(name, mr, rows, path):
    from matplotlib.figure import Figure

    from tissuestress.report import figures as plots

    res = mr.inference
    fig = Figure(figsize=(13, 3.4), layout="constrained")
    axs = fig.subplots(1, 4, width_ratios=[1.1, 1.2, 1.0, 0.8])
    plots.r_map(res, axs[0])
    plots.c_star(res, axs[1])
    plots.significance(res, axs[2])
    ax = axs[3]
    if rows:
        x = np.arange(len(rows))
        p = [r["p_value"] if r["p_value"] is not None else np.nan for r in rows]
        ax.bar(x, p, color=["C3" if v <= 0.05 else "0.6" for v in p])
        ax.axhline(0.05, color="k", ls=":", lw=1)
        ax.set_xticks(x, [r["detrend"] for r in rows], fontsize=8)
        ax.set_ylim(0, 1)
        ax.set_ylabel("p")
        ax.set_title("p under each detrending", fontsize=9)
        if not np.isfinite(p).any():
            ax.text(0.5, 0.5, "p = NaN\n(too short to test)", transform=ax.transAxes,
                    ha="center", va="center")
    else:
        ax.set_axis_off()
    fig.suptitle(f"{name}: {res.verdict}", fontsize=10)
    plots.save(fig, path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--real", type=Path, default=REAL)
    ap.add_argument("--out", type=Path, default=Path("/tmp/real_data_report"))
    ap.add_argument("--only", nargs="*", default=None)
    args = ap.parse_args(argv)
    from tissuestress import io
    from tissuestress.workflow import pipeline

    warnings.simplefilter("ignore")
    out = {"movies": {}, "load_average": list(os.getloadavg())}
    for name, src in movies(args.real).items():
        if args.only and name not in args.only:
            continue
        mr = pipeline.run(src, pipeline.Options(), name=name)
        mr.save(args.out / name)
        res = mr.inference
        rows = detrend_table(res)
        figure(name, mr, rows, ROOT / "docs" / f"real_data_{name}.png")
        s = mr.summary
        out["movies"][name] = {
            "frames": s["n_frames"], "frames_used": s["n_frames_used"],
            "edges_per_frame": s["mean_edges_per_frame"],
            "l_star": s["l_star"], "l_star_interval": s["l_star_interval"],
            "omega_star": s["omega_star"], "omega_star_interval": s["omega_star_interval"],
            "r_max": s["r_max"], "r_max_interval": s["r_max_interval"],
            "p_value": s["p_value"], "verdict": s["verdict"], "warnings": s["warnings"],
            "detrend_variants": rows,
            "n_cells_first_last": [int(mr.frames["n_cells"].iloc[0]),
                                   int(mr.frames["n_cells"].iloc[-1])]
            if "n_cells" in mr.frames else None,
            "mean_length_first_last": [float(mr.frames["mean_length"].iloc[0]),
                                       float(mr.frames["mean_length"].iloc[-1])],
        }
        print(f"{name:<22} {s['n_frames_used']:>4} fr  l* {s['l_star']}  R_max {s['r_max']}  "
              f"p {s['p_value']}  {s['verdict']}")
        for w in s["warnings"]:
            print(f"{'':<24}{w[:150]}")
        print(f"{'':<24}" + "  ".join(f"{r['detrend']}: p={r['p_value']}" for r in rows))
    io.write_json(out, ROOT / "benchmarks" / "results" / "real_data.json")


if __name__ == "__main__":
    main()
