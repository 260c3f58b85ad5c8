"""Hand-made edge tables for the tests of edges and inference (docs/data_model.md columns)."""

from __future__ import annotations

import numpy as np
import pandas as pd


def table(frames, lengths, angles, interior=None):
    """Edge table with the given frame ids, lengths and angles (degrees); other columns dummy."""
    n = len(frames)
    return pd.DataFrame({
        "frame": np.asarray(frames, np.int64), "cell_i": np.zeros(n, np.int64),
        "cell_j": np.ones(n, np.int64), "x0": 0.0, "y0": 0.0, "x1": 0.0, "y1": 0.0,
        "length": np.asarray(lengths, float), "angle": np.asarray(angles, float),
        "interior": np.ones(n, bool) if interior is None else np.asarray(interior, bool),
    })  # fmt: skip
