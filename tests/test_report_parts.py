"""Pieces of the report checked on their own: the line thinning keeps the
envelope a full line draws, and one number format per column."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from gantry_rs.report.figures import decimate  # noqa: E402
from gantry_rs.report.tables import column_format  # noqa: E402


@pytest.mark.parametrize("n, columns", [(10_001, 400), (10_000, 333), (5_000, 7)])
def test_decimate_keeps_each_columns_extremes_in_time_order(n, columns):
    rng = np.random.default_rng(n)
    t = np.arange(n) * 1e-3
    y = np.cumsum(rng.normal(size=n)) + 3 * np.sign(rng.normal(size=n))  # a chattering walk
    td, yd = decimate(t, y, columns)
    assert np.all(np.diff(td) >= 0), "time order kept"
    assert len(td) < n / 4
    k = n // columns
    for c in range(columns):  # brute force, block by block
        block = y[c * k : (c + 1) * k]
        kept = yd[(td >= t[c * k]) & (td <= t[(c + 1) * k - 1])]
        assert kept.min() == block.min() and kept.max() == block.max()
    # Every sample past the last full block is kept as it is.
    np.testing.assert_array_equal(td[2 * columns :], t[columns * k :])
    assert yd.min() == y.min() and yd.max() == y.max()


def test_decimate_leaves_short_lines_alone():
    t = np.arange(100.0)
    td, yd = decimate(t, t**2, 400)
    assert td is t and len(yd) == 100


def test_one_number_format_per_column():
    cell = column_format([1623.7820, 243.7763, None])
    assert [cell(1623.7820), cell(243.7763), cell(None)] == ["1623.8", "243.8", ""]
    cell = column_format([2.7, 0.05])
    assert [cell(2.7), cell(0.05)] == ["2.7000", "0.0500"]
    cell = column_format([1e9, 1.5])  # a divergence penalty beside a finished run
    assert [cell(1e9), cell(1.5)] == ["1e+09", "1.5"]
    cell = column_format([True, False])
    assert [cell(True), cell(False)] == ["yes", "no"]
    assert column_format(["GWO"])("GWO") == "GWO"
