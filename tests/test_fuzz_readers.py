"""Fuzz: the readers' door. Crafted tiny files that claim gigabytes, random damage to valid
files, and a folder of mixed kinds: each ends in a clear error or a correct result, in a child
process with a memory limit and a deadline (tests/fuzzing.py)."""

from __future__ import annotations

import io as pyio
import json
import pickle
import struct
import zipfile

import numpy as np
import pytest
import tifffile
from fuzzing import assert_clean, run_child
from scipy.spatial import cKDTree

from tissuestress import io


def label_movie(t=5, size=64, n=24, seed=0) -> np.ndarray:
    """(t, size, size) uint16 Voronoi labels of n random centres, jittered per frame."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, size, (n, 2))
    yy, xx = np.mgrid[0:size, 0:size]
    grid = np.c_[yy.ravel(), xx.ravel()]
    out = []
    for _ in range(t):
        pts = pts + rng.normal(0, 0.3, pts.shape)
        out.append(cKDTree(pts).query(grid)[1].reshape(size, size) + 1)
    return np.asarray(out, np.uint16)


def _object_npy(obj) -> bytes:
    buf = pyio.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "|O", "fortran_order": False,
                                               "shape": ()})
    return buf.getvalue() + pickle.dumps(obj, protocol=4)


class _Call:
    """Pickles as ``fn(*args)``: how a hostile file makes the unpickler allocate."""

    def __init__(self, fn, *args):
        self.fn, self.args = fn, args

    def __reduce__(self):
        return self.fn, self.args


def _liar_tiff(side: int) -> bytes:
    """A 16 x 16 zlib TIFF whose tags are patched to claim side x side pixels."""
    buf = pyio.BytesIO()
    tifffile.imwrite(buf, np.ones((16, 16), np.uint16), compression="zlib", rowsperstrip=16)
    data = bytearray(buf.getvalue())
    with tifffile.TiffFile(pyio.BytesIO(bytes(data))) as tf:
        for code in (256, 257, 278):  # ImageWidth, ImageLength, RowsPerStrip
            tag = tf.pages[0].tags[code]
            struct.pack_into({3: "<H", 4: "<I"}[tag.dtype], data, tag.valueoffset, side)
    return bytes(data)


def _lying_npz() -> bytes:
    """An .npz whose member header claims a (60000, 60000) array over a few bytes."""
    buf = pyio.BytesIO()
    np.savez_compressed(buf, labels=np.zeros((4, 4), np.uint8))
    src = zipfile.ZipFile(pyio.BytesIO(buf.getvalue()))
    member = bytearray(src.read("labels.npy"))
    head = pyio.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "|u1", "fortran_order": False,
                                                "shape": (60000, 60000)})
    member = head.getvalue() + bytes(member[len(head.getvalue()):])
    out = pyio.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("labels.npy", member)
    return out.getvalue()


def _npy_header_only(shape) -> bytes:
    """A plain uint16 .npy whose header claims ``shape`` over 64 bytes of data."""
    head = pyio.BytesIO()
    np.lib.format.write_array_header_1_0(head, {"descr": "<u2", "fortran_order": False,
                                                "shape": shape})
    return head.getvalue() + bytes(64)


BOMBS = {
    # name: (file bytes, words the refusal must contain)
    "bytearray_seg.npy": (lambda: _object_npy({"masks": np.ones((8, 8), np.uint16),
                                              "junk": _Call(bytearray, 3_000_000_000)}),
                          "bytes of memory that its own bytes do not hold"),
    "ndarray_seg.npy": (lambda: _object_npy({"masks": _Call(np.ndarray, (20000, 20000),
                                                            np.dtype(np.uint16))}),
                        "bytes of memory that its own bytes do not hold"),
    "repeated_seg.npy": (lambda: _object_npy({"masks": [np.ones((300, 300), np.uint16)]
                                              * 20000}),
                         "more than the file could hold"),
    "nested_seg.npy": (lambda: _object_npy({"masks": [[list(range(1000))] * 1000] * 1000}),
                       "not of arrays"),
    "liar.tif": (lambda: _liar_tiff(40000), "more than max_pixels"),
    "liar.npz": (_lying_npz, "more than deflate can hold"),
    "liar.npy": (lambda: _npy_header_only((50000, 50000)), "but the file holds 64"),
}


def test_tiny_files_that_claim_gigabytes_are_refused_before_allocating(tmp_path):
    """Seven files of 0.2-250 KB that ask for 0.8-16 GB: each refused with a clear message, in
    a child limited to 2.5 GB of address space (an attempt would end in MemoryError)."""
    for name, (make, _) in BOMBS.items():
        (tmp_path / name).write_bytes(make())
    sizes = {name: (tmp_path / name).stat().st_size for name in BOMBS}
    assert max(sizes.values()) < 300_000, sizes
    res = run_child(f"""
        import json, resource
        from pathlib import Path
        from tissuestress import io
        out = {{}}
        for name in {sorted(BOMBS)!r}:
            try:
                io.read_frames(Path({str(tmp_path)!r}) / name)
                out[name] = "read"
            except ValueError as exc:
                out[name] = str(exc)
        out["maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(json.dumps(out))
    """, timeout=90)
    assert_clean(res)
    got = res["data"]
    assert got is not None, res["err"]
    for name, (_, words) in BOMBS.items():
        assert words in got[name], (name, got[name])
    assert got["maxrss_mb"] < 1500, got  # nothing of the claims was allocated


def test_damaged_files_give_a_clear_error_or_labels(tmp_path):
    """Hypothesis: valid TIFF, _seg.npy and .npz files with random bytes overwritten or cut
    off: the reader returns integer labels of the original shape, or a ValueError naming the
    file; never another exception, a hang or a memory blow-up."""
    movie = label_movie(t=2, size=32, n=8)
    seeds = {}
    buf = pyio.BytesIO()
    tifffile.imwrite(buf, movie, compression="zlib")
    seeds["zlib.tif"] = buf.getvalue()
    buf = pyio.BytesIO()
    tifffile.imwrite(buf, movie)
    seeds["plain.tif"] = buf.getvalue()
    seeds["img_seg.npy"] = _object_npy({"masks": movie[0], "filename": "img.tif"})
    buf = pyio.BytesIO()
    np.savez_compressed(buf, labels=movie)
    seeds["m.npz"] = buf.getvalue()
    for name, data in seeds.items():
        (tmp_path / f"seed_{name}").write_bytes(data)
    res = run_child(f"""
        import json
        from pathlib import Path
        from hypothesis import HealthCheck, Phase, given, settings, strategies as st
        from tissuestress import io
        tmp = Path({str(tmp_path)!r})
        seeds = {{p.name[5:]: p.read_bytes() for p in tmp.glob("seed_*")}}
        counts = {{"read": 0, "refused": 0}}
        bad = []

        @settings(max_examples=160, deadline=None, database=None, derandomize=True,
                  phases=[Phase.generate], suppress_health_check=list(HealthCheck))
        @given(name=st.sampled_from(sorted(seeds)),
               edits=st.lists(st.tuples(st.integers(0, 2**20), st.integers(0, 255)),
                              max_size=6),
               cut=st.integers(0, 2**20), truncate=st.booleans())
        def case(name, edits, cut, truncate):
            data = bytearray(seeds[name])
            for pos, val in edits:
                data[pos % len(data)] = val
            if truncate:
                data = data[: 1 + cut % len(data)]
            path = tmp / ("case_" + name)
            path.write_bytes(bytes(data))
            try:
                arr = io.read_frames(path, kind="labels")
                ok = arr.ndim == 3 and arr.dtype.kind in "iub" and arr.shape[1:] == (32, 32)
                counts["read"] += 1
                if not ok:
                    bad.append([name, "wrong result", str(arr.shape), str(arr.dtype)])
            except ValueError as exc:
                counts["refused"] += 1
                if str(path) not in str(exc) and "case_" not in str(exc):
                    bad.append([name, "error without the file name", str(exc)[:200]])
            except Exception as exc:
                bad.append([name, type(exc).__name__, str(exc)[:200]])

        case()
        print(json.dumps({{"counts": counts, "bad": bad[:5], "n_bad": len(bad)}}))
    """, timeout=150)
    assert_clean(res)
    got = res["data"]
    assert got is not None, res["err"][-3000:]
    assert got["n_bad"] == 0, got["bad"]
    assert got["counts"]["read"] > 10 and got["counts"]["refused"] > 10, got


def _good_and_truncated(data):
    """A folder with a label movie ``good.tif`` and the first half of its file ``trunc.tif``;
    returns (folder, movie)."""
    data.mkdir()
    movie = label_movie()
    tifffile.imwrite(data / "good.tif", movie)
    buf = pyio.BytesIO()
    tifffile.imwrite(buf, movie)
    (data / "trunc.tif").write_bytes(buf.getvalue()[: len(buf.getvalue()) // 2])
    return data, movie


def test_a_folder_of_mixed_kinds_processes_every_input_and_says_so(tmp_path):
    """The issue's folder: one good, one truncated and one all-zero TIFF movie beside a
    Cellpose _seg.npy, its raw image and a text file. Every movie is run (exit 1: two fail),
    one console line per input, and OUT/inputs.json lists what became of each."""
    data, movie = _good_and_truncated(tmp_path / "mixed")
    tifffile.imwrite(data / "zeros.tif", np.zeros_like(movie))
    (data / "img_seg.npy").write_bytes(_object_npy({"masks": movie[0]}))
    tifffile.imwrite(data / "img.tif", (movie[0] * 7).astype(np.uint16))  # its raw image
    (data / "notes.txt").write_text("not an image")
    out = tmp_path / "out"
    res = run_child(argv=["infer", data, "-o", out, "--quiet", "--n-boot", "0",
                          "--n-surrogates", "0"], timeout=150)
    assert_clean(res)
    assert res["rc"] == 1, res["err"][-2000:]  # two movies failed: never exit 0
    lines = [ln for ln in res["err"].splitlines() if ln.startswith("input: ")]
    assert sorted(ln.split(" -> ")[-1] for ln in lines) == ["good", "img_seg", "trunc",
                                                          "zeros"], lines
    assert "img.tif: skipped, the raw image of the Cellpose result img_seg.npy" in res["err"]
    assert "notes.txt: skipped, not an image" in res["err"]
    rows = json.loads((out / "inputs.json").read_text())["inputs"]
    result = {r["path"].split("/")[-1]: r.get("result") for r in rows}
    assert result == {"good.tif": "done", "img_seg.npy": "done", "trunc.tif": "failed",
                      "zeros.tif": "failed", "img.tif": None, "notes.txt": None}, rows
    kinds = {r["path"].split("/")[-1]: r.get("read_as") for r in rows if "read_as" in r}
    assert kinds == {"good.tif": "labels", "img_seg.npy": "labels"}
    assert sum("truncated" in (r.get("error") or "") for r in rows) == 1


@pytest.mark.parametrize("shape", [(100000, 2), (2, 100000), (100000, 1), (1, 100000)])
def test_thin_frames_are_refused_alike_in_either_orientation(tmp_path, shape):
    np.save(tmp_path / "thin.npy", np.arange(np.prod(shape)).reshape(shape) // 7 + 1)
    with pytest.raises(ValueError, match=r"too small to segment: a frame needs at least 3 px"):
        io.open_movie(tmp_path / "thin.npy")


def test_graph_on_a_mixed_folder_writes_inputs_json_too(tmp_path):
    """``tissuestress graph`` says what became of each input as ``infer`` does: one good and one
    truncated TIFF movie and a text file; exit 1 (one failed), OUT/inputs.json lists each."""
    data, movie = _good_and_truncated(tmp_path / "mixed")
    (data / "notes.txt").write_text("not an image")
    out = tmp_path / "out"
    res = run_child(argv=["graph", data, "-o", out, "--quiet"], timeout=150)
    assert_clean(res)
    assert res["rc"] == 1, res["err"][-2000:]
    rows = json.loads((out / "inputs.json").read_text())["inputs"]
    result = {r["path"].split("/")[-1]: r.get("result") for r in rows}
    assert result == {"good.tif": "done", "trunc.tif": "failed", "notes.txt": None}, rows
    (failed,) = [r for r in rows if r.get("result") == "failed"]
    assert "truncated" in failed["error"] or "damaged" in failed["error"], failed
    assert (out / "good.parquet").is_file() and not (out / "trunc.parquet").exists()
