"""load_run() on directories written by the gantry-tune binary."""

import json
import subprocess
from pathlib import Path

import gantry_rs as g
import numpy as np
import polars as pl
import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_load_finished_run(binary, tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        'duration = 1.0\n[optimizer]\nalgorithm = "pso"\niterations = 3\n'
        'contours = ["circle", "star"]\n[optimizer.settings]\npopulation = 6\n'
    )
    out = tmp_path / "run"
    subprocess.run([binary, "tune", "--config", str(cfg), "--out", str(out), "--quiet"], check=True)
    run = g.load_run(out)
    assert run.config.duration == 1.0 and run.optimizer["algorithm"] == "pso"
    assert run.optimizer["settings"]["population"] == 6
    assert run.history.height == 4 and run.history["evaluations"].to_list() == [6, 12, 18, 24]
    assert isinstance(run.best, g.Params)
    assert run.fitness == run.history["best"][-1]
    assert set(run.traces) == {"circle", "star"}
    assert run.traces["star"].columns == list(g.results.TRACE_COLUMNS)
    assert run.metrics["contour"].to_list() == ["circle", "star"]
    # The stored results agree with this package's own simulation.
    m = g.evaluate(run.best, ["circle", "star"], run.config)
    np.testing.assert_allclose(
        m.filter(pl.col("contour") != "average")["itae"].to_numpy(),
        run.metrics["itae"].to_numpy(),
        rtol=1e-12,
    )
    assert g.fitness(run.best, ["circle", "star"], run.config) == pytest.approx(
        run.fitness, rel=1e-15
    )
    sim = g.simulate(run.best, "star", run.config).trace
    np.testing.assert_allclose(
        sim["ex"].to_numpy(), run.traces["star"]["ex"].to_numpy(), rtol=1e-12
    )
    assert run.info["evaluations"] == 24 and run.info["stop"] == "iterations"


def test_load_rejects_non_run_dir(tmp_path):
    with pytest.raises(g.ConfigError, match="not a run directory"):
        g.load_run(tmp_path)


def test_python_and_binary_tuning_agree(binary, tmp_path):
    """The same seed and settings give the same history from Python and the binary."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        'duration = 1.0\n[optimizer]\nalgorithm = "gwo"\nseed = 4\niterations = 2\n'
        'contours = ["bow"]\n[optimizer.settings]\npopulation = 5\n'
    )
    out = tmp_path / "run"
    subprocess.run([binary, "tune", "--config", str(cfg), "--out", str(out), "--quiet"], check=True)
    run = g.load_run(out)
    r = g.tune("gwo", ["bow"], g.SimConfig(duration=1.0), iterations=2, population=5, seed=4)
    np.testing.assert_array_equal(run.history["best"].to_numpy(), r.history["best"].to_numpy())
    assert json.loads((out / "best.json").read_text())["fitness"] == r.fitness
