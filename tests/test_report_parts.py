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


def _summary(rows):
    import polars as pl
    from gantry_rs.report.verdict import _FLOATS

    return pl.DataFrame(rows, schema_overrides={c: pl.Float64 for c in _FLOATS})


def _row(alg, fit, paper=True, du=1.0, ok="no"):
    return {
        "algorithm": alg,
        "fitness_median": fit,
        "itae": fit,
        "paper_itae": 700.0 if paper else None,
        "itae_ratio": fit / 700.0 if paper else None,
        "ate_compared": fit / 100,
        "paper_ate": 2.0 if paper else None,
        "ate_ratio": fit / 200 if paper else None,
        "published_itae_ratio": 1.1 if paper else None,
        "published_ate_ratio": 2.5 if paper else None,
        "du_rms_worst": du,
        "saturation_worst": 0.0,
        "deployable": ok,
    }


def test_verdict_sentences_follow_the_summary():
    import gantry_rs as g
    from gantry_rs.report.verdict import sentences

    cfg = g.SimConfig.preset("paper")
    two = _summary([_row("GWO", 300.0), _row("PSO", 400.0)])
    said = sentences(two, cfg, 1, "what the optimisers minimised", 6030)
    assert said[0].startswith("GWO won: the lowest average ITAE over the contours, 300.0 µm·s²")
    assert "then PSO (400.0)" in said[0]
    assert not any("reduced budget" in s for s in said)  # the paper's budget
    assert any("reach 0.43 to 0.57 times its ITAE" in s for s in said)
    assert any(s.startswith("Ranked by ATE") for s in said)
    assert said[-1].startswith("None of the tuned controllers could go to a drive")
    assert "tune with --objective constrained" in said[-1]  # effort alone left the star above
    # One algorithm: no ranking to compare; a reduced budget is said.
    one = sentences(_summary([_row("GWO", 300.0)]), cfg, 1, "x", 110)
    assert not any(s.startswith("Ranked") for s in one)
    assert any("110 fitness evaluations against the paper's 6030" in s for s in one)
    assert any("GWO's gains reach 0.43 times its ITAE" in s for s in one)
    # Algorithms the paper did not run: no ratios, said so.
    de = sentences(_summary([_row("CMA-ES", 410.0, False), _row("DE", 765.0, False)]), cfg, 1, "x")
    assert any("CMA-ES and DE have no Table 5 values" in s for s in de)
    assert not any("Table 5 (average" in s for s in de)
    # A deployable winner and an effort objective that was not enough.
    mixed = _summary([_row("GWO", 300.0, du=0.01, ok="yes"), _row("PSO", 400.0)])
    eff = cfg.replace(objective={"kind": "effort"})
    said = sentences(mixed, eff, 1, "x")
    assert said[-1].startswith("1 of the 2 tuned controllers (PSO) could not go to a drive")
    assert "raise [objective].du_weight (now 300)" in said[-1]
    assert "tune with --objective" not in said[-1]
    good = sentences(_summary([_row("GWO", 300.0, du=0.01, ok="yes")]), cfg, 1, "x")
    assert good[-1].startswith("Every tuned controller could go to a drive")


def _held_out_row(alg, **kw):
    row = {
        "algorithm": alg,
        "plants": 20,
        "runs": 80,
        "ate_mean": 12.0,
        "ate_p95": 20.0,
        "ate_worst": 50.0,
        "max_sync_worst": 700.0,
        "du_rms_worst": 1.5,
        "diverged": 0,
        "chattered": 80,
        "ate_worst_not_diverged": 50.0,
        "ate_worst_nominal": 9.5,
        "max_sync_worst_nominal": 70.0,
    }
    row.update(kw)
    return row


def test_the_held_out_sentence_names_who_holds_up_and_counts_divergence():
    import polars as pl
    from gantry_rs.report.survival import held_out_sentence

    df = pl.DataFrame(
        [
            _held_out_row("PSO", ate_worst=float("inf"), ate_worst_not_diverged=145.1, diverged=4),
            _held_out_row("GWO"),
            _held_out_row("BBO", ate_worst_not_diverged=128.0, ate_worst=128.0, chattered=60),
        ]
    )
    s = held_out_sentence(df)
    assert s.startswith("On 20 held-out plants (each model's gain and poles within 20 %, seed 0")
    assert "eq. 30's tracking error, not the contour error above" in s
    # The fewest diverged runs, then the smallest worst ATE, holds up best;
    # the one with diverged runs is at the other end, its count given.
    assert "GWO's gains hold up best: their worst ATE goes from 9.5 µm on the nominal" in s
    assert "plant to 50.0 µm and their worst sync error from 70 to 700 µm" in s
    assert "at the other end PSO's worst ATE goes from 9.5 µm" in s
    assert "to 145.1 µm" in s and "4 of its 80 runs diverging" in s and "inf" not in s
    assert s.endswith("chatter on 60 to 80 of their 80 runs (which gains survive).")
    one = held_out_sentence(
        pl.DataFrame([_held_out_row("GWO", plants=1, runs=4, ate_worst_not_diverged=float("nan"))])
    )
    assert one.startswith("On 1 held-out plant (") and "GWO's runs all diverge (4 of 4)" in one
    assert "hold up best" not in one
