"""Table 6 (the paper's machine results) as the held-out test: the fit's
bookkeeping, checked against the simulator and the paper's own table."""

from __future__ import annotations

import math
import subprocess
import sys

import gantry_rs as g
import numpy as np
import pytest
from gantry_rs import experiments as ex
from gantry_rs.paper import TABLE6


@pytest.fixture(scope="module")
def fit() -> ex.ExperimentFit:
    return ex.fit_experiments(budget=12, delays=(0, 1))


def test_the_machine_ranking_is_table_6s(fit) -> None:
    # Table 6's own averages, independently of the fit.
    avg = {a: TABLE6["average"][a][0] for a in ex.ALGORITHMS}
    assert fit.machine_ranking == tuple(sorted(avg, key=avg.get))
    assert fit.machine_ranking[0] == "GWO" and fit.machine_ranking[-1] == "IWO"


def test_the_cells_are_the_simulators_and_the_factors_follow(fit) -> None:
    cells = fit.cells
    assert cells.height == 2 * 4 * 4 * 2
    r = cells.filter(cells["loop"] == "realism")
    # The simulated cells are the simulator's under the fitted realism.
    sim = ex.simulate_experiments(fit.realism, ("circle", "heart"))
    for i, a in enumerate(ex.ALGORITHMS):
        for j, c in enumerate(("circle", "heart")):
            row = r.filter((r["algorithm"] == a) & (r["contour"] == c) & (r["metric"] == "ate"))
            assert row["simulated"][0] == sim[i, j, 0]
            assert row["machine"][0] == TABLE6[c][a][0]
    # The typical factor is exp(RMS log ratio) over the split's cells.
    for split, factor in (("train", fit.train_factor), ("held-out", fit.held_out_factor)):
        lr = np.log(r.filter(r["split"] == split)["ratio"].to_numpy())
        assert factor == pytest.approx(math.exp(np.sqrt(np.mean(lr**2))), rel=1e-12)
    assert set(r.filter(r["split"] == "train")["contour"]) == set(ex.TRAIN)
    # The fitted amplitudes lie in their boxes; the encoder is the paper's.
    assert fit.realism.encoder_resolution == 1.0
    assert 10 ** ex.NOISE_DECADES[0] <= fit.realism.noise_std <= 10 ** ex.NOISE_DECADES[1]
    assert fit.realism.delay in (0, 1)
    assert fit.evaluations >= 12
    assert "ranking" in fit.summary()


def test_the_ideal_loop_is_the_preset_without_realism(fit) -> None:
    ideal = fit.cells.filter(fit.cells["loop"] == "ideal")
    p, cfg = g.calibration.paper_case("IWO")
    m = g.simulate(p, "star", cfg).metrics
    row = ideal.filter(
        (ideal["algorithm"] == "IWO") & (ideal["contour"] == "star") & (ideal["metric"] == "tesd")
    )
    assert row["simulated"][0] == m["tesd"]


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="budget"):
        ex.fit_experiments(budget=2)
    with pytest.raises(ValueError, match="train"):
        ex.fit_experiments(train=("square",))
    r = subprocess.run(
        [sys.executable, "-m", "gantry_rs", "calibrate-paper", "--experiments", "--budget", "1"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "--budget" in r.stderr
