"""The validation report's propagation verdict when φ_y's FWHM leaves the box early."""

from __future__ import annotations

import pytest

from tissuestress.report import validation as V


def _prop(fwhm, sep):
    tab = {"dt": [5.0, 15.0, 28.0, 50.0], "dt_lo": [0, 9, 20, 36], "dt_hi": [9, 20, 36, 71],
           "n_pairs": [10, 10, 10, 10], "peak_separation": sep, "fwhm_y": fwhm}
    slope = {"slope": 0.3, "stderr": 0.03}
    return {"slopes": {"peak_separation": slope, "fwhm_y": {"slope": None, "stderr": None}},
            "table": tab, "x_edges": [-10.0, 0.0, 10.0], "n_t1": 40, "n_avalanches": 2,
            "p0": [3.7]}


@pytest.mark.parametrize("fwhm, sep, rates, word", [
    ([4.0, 8.0, None, None], [3.0, 5.5, 12.0, 18.0], ("0.40", "0.25"), "no sign"),
    ([4.0, 5.0, None, None], [3.0, 6.0, 12.0, 18.0], ("0.10", "0.30"), "faster"),
])
def test_two_bin_growth_rates_and_verdict(fwhm, sep, rates, word):
    text = "\n".join(V.propagation_section(_prop(fwhm, sep)))
    assert "only in 2 of 4 lag bins" in text
    assert f"FWHM grows by {rates[0]}" in text and f"peak separation by {rates[1]}" in text
    assert word in text and "half-width 10" in text


def test_one_bin_says_there_is_no_slope():
    text = "\n".join(V.propagation_section(_prop([4.0, None, None, None],
                                                   [3.0, 5.5, 12.0, 18.0])))
    assert "only in 1 of 4 lag bins" in text and "grows by" not in text
