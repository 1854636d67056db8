"""The validation table (experiments/validation.py): every row is there, and each row's verdict is its
own number against its own band (the table is generated: a model change moves the verdicts)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import validation as v


def test_a_row_holds_exactly_when_its_number_lies_in_its_band():
    band = (1.0, 2.0)
    assert v._row("k", "", "", 1.5, "", band, "", "predicted", "").holds
    assert v._row("k", "", "", 1.0, "", band, "", "predicted", "").holds          # the band is closed
    assert not v._row("k", "", "", 2.0 + 1e-12, "", band, "", "predicted", "").holds
    assert not v._row("k", "", "", math.nan, "", (-math.inf, math.inf), "", "predicted", "").holds
    assert v._row("k", "", "", 1e9, "", (5.0, math.inf), "", "predicted", "").holds
    # the markdown says what the row says
    rows = [v._row("a", "p", "w", 3.0, "s", (0.0, 2.0), "t", "predicted", "b"),
            v._row("b", "p", "w", 1.0, "s", (0.0, 2.0), "t", "calibrated", "b")]
    text = v.markdown(rows, 1.0, quick=True)
    lines = [line for line in text.splitlines() if line.startswith("| p |")]
    assert lines[0].endswith("| **no** |") and lines[1].endswith("| yes |")
    assert "1 of 2 rows hold" in text


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:component '[a-z_0-9]*'.*passed its:RuntimeWarning")   # hot films: reported rows
def test_quick_table_has_every_row_and_each_verdict_matches_its_numbers(tmp_path):
    import xarray as xr
    v.main(["--quick", "--out", str(tmp_path)])
    with xr.open_dataset(tmp_path / "validation.nc") as ds:
        keys = [str(k) for k in ds["row"].values]
        assert keys == list(v.KEYS)
        model, low, high = (ds[name].values.astype(float) for name in ("model", "low", "high"))
        expect = np.isfinite(model) & (low <= model) & (model <= high)
        np.testing.assert_array_equal(ds["holds"].values.astype(bool), expect)
        # every comparison ran (a NaN would mean a failed run, kept as a "no")
        assert np.isfinite(model).all(), [k for k, m in zip(keys, model) if not np.isfinite(m)]
        kinds = set(str(k) for k in ds["kind"].values)
    assert kinds <= {"predicted", "calibrated", "estimate"}
    text = (tmp_path / "validation.md").read_text(encoding="utf-8")
    table = [line for line in text.splitlines() if line.startswith("| ") and not line.startswith("| paper")]
    assert len(table) == len(v.KEYS)
    assert [line.endswith("| yes |") for line in table] == list(expect)
