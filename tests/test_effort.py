"""Control effort and the objectives beside the paper's ITAE.

The effort metrics and every objective's fitness are recomputed here with
numpy from the simulator's own trace (an independent implementation of the
formulas in docs/objectives.md), on the reference loop (``simulate``,
``evaluate``) and on the lane loop (a population's fitness).
"""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import gantry_rs as g
import numpy as np
import pytest
from gantry_rs.export import ChatterWarning

AXES = ("x", "ym", "ys")
PAPER = g.SimConfig.preset("paper")


def _effort_from_trace(res: g.SimResult, u_max: float) -> dict:
    u = res.inputs  # (3, n)
    n = u.shape[1]
    du = np.diff(np.concatenate([np.zeros((3, 1)), u], axis=1), axis=1)
    sat = np.abs(u) >= u_max
    out = {}
    for i, a in enumerate(AXES):
        out[f"u_rms_{a}"] = np.sqrt(np.mean(u[i] ** 2))
        out[f"du_rms_{a}"] = np.sqrt(np.mean(du[i] ** 2))
        out[f"u_peak_{a}"] = np.max(np.abs(u[i]))
        out[f"saturation_fraction_{a}"] = sat[i].mean()
    out["u_rms"] = np.sqrt(np.sum(u**2) / (3 * n))
    out["du_rms"] = np.sqrt(np.sum(du**2) / (3 * n))
    out["u_peak"] = np.max(np.abs(u))
    out["saturation_fraction"] = sat.any(axis=0).mean()
    out["effort_share"] = np.sum(u[1] ** 2) / (np.sum(u[1] ** 2) + np.sum(u[2] ** 2))
    out["max_sync"] = np.max(np.abs(res.trace["esync"].to_numpy()))
    return out


def _objective_from_trace(res: g.SimResult, obj: g.config.Objective, u_max: float) -> float:
    """The contour term J_c of docs/objectives.md from the trace."""
    m = res.metrics
    if m["diverged"]:
        return m["itae"]  # the divergence penalty, whatever the objective
    tr = res.trace
    ts = res.config.ts
    t = tr["t"].to_numpy()
    errs = [tr[c].to_numpy() for c in ("ex", "eym", "eys", "esync")]
    itae = np.mean([ts * np.sum(t * np.abs(e)) for e in errs])
    if obj.kind == "itae":
        return itae
    e = _effort_from_trace(res, u_max)
    j = itae + sum(obj.du_weight * e[f"du_rms_{a}"] + obj.u_weight * e[f"u_rms_{a}"] for a in AXES)
    if obj.kind == "constrained":

        def over(v: float, lim: float) -> float:
            return max(0.0, v / lim - 1.0) if lim > 0 else 0.0

        v = sum(
            over(e[f"du_rms_{a}"], obj.max_du_rms)
            + over(e[f"saturation_fraction_{a}"], obj.max_saturation)
            for a in AXES
        )
        v += over(e["max_sync"], obj.max_sync)
        j += obj.penalty * v
    return j


def _random_vectors(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(0.1, 1.9, size=(n, 18))


CASES = [
    # (config, description): chattering paper gains; saturation; divergence.
    PAPER.replace(duration=2.0),
    PAPER.replace(duration=2.0, u_max=1.5),
    g.SimConfig(duration=1.0, abort_error=300.0, sync="cross-coupled"),
]


@pytest.mark.parametrize("cfg", CASES, ids=["paper", "saturating", "diverging"])
def test_effort_metrics_equal_values_recomputed_from_the_trace(cfg: g.SimConfig) -> None:
    vectors = [g.calibration.paper_case("GWO")[0].to_vector(), *_random_vectors(3, 1)]
    seen_sat = seen_div = 0
    for v in vectors:
        for name in ("circle", "heart"):
            res = g.simulate(v, name, cfg)
            m = res.metrics
            want = _effort_from_trace(res, cfg.u_max)
            for k, w in want.items():
                assert m[k] == pytest.approx(w, rel=1e-12, abs=1e-15), k
            seen_sat += m["saturation_fraction"] > 0
            seen_div += m["diverged"]
            du = [m[f"du_rms_{a}"] for a in AXES]
            assert m["chatter"] == (
                max(du) > g.results.CHATTER_DU_RMS
                or m["saturation_fraction"] > g.results.CHATTER_SATURATION
            )
    if cfg.u_max < 10:
        assert seen_sat > 0, "vacuous: nothing saturated"
    if cfg.abort_error < 1000:
        assert seen_div > 0, "vacuous: nothing diverged"


@pytest.mark.parametrize(
    "objective",
    [
        g.config.Objective(kind="itae"),
        g.config.Objective(kind="effort", du_weight=300.0, u_weight=5.0),
        g.config.Objective(kind="constrained", max_sync=20.0, u_weight=1.0),
    ],
    ids=lambda o: o.kind,
)
def test_fitness_on_the_lane_loop_equals_the_objective_recomputed(objective) -> None:
    cfg = PAPER.replace(duration=2.0, u_max=4.0, abort_error=20_000.0, objective=objective)
    pop = np.vstack([g.calibration.paper_case("IWO")[0].to_vector(), _random_vectors(6, 7)])
    contours = ["circle", "star"]
    fast = g.evaluate(pop, contours, cfg)  # the lane loop
    for row, f in zip(pop, fast):
        terms = [
            _objective_from_trace(g.simulate(row, c, cfg), objective, cfg.u_max) for c in contours
        ]
        assert f == pytest.approx(np.mean(terms), rel=1e-11), row
        # The reference loop's per-contour terms, and their mean.
        per = g.evaluate(row, contours, cfg)
        assert list(per["objective"][:2]) == pytest.approx(terms, rel=1e-11)
        assert per["objective"][2] == pytest.approx(f, rel=1e-12)
    if objective.kind == "itae":
        itae = g.evaluate(pop, contours, cfg.replace(objective=g.config.Objective()))
        assert np.array_equal(fast, itae)


def test_the_paper_objective_is_the_itae_bit_for_bit() -> None:
    """SimConfig() and the preset keep their fitness: the objective field's
    default is the paper's ITAE, and the metric equals it to the bit."""
    assert g.SimConfig().objective.kind == "itae"
    assert PAPER.objective.kind == "itae"
    df = g.evaluate(g.Params.paper("GWO"), config=g.SimConfig())
    assert df["objective"].to_list() == df["itae"].to_list()


def test_the_effort_objective_gives_lower_du_than_itae_on_the_same_seed() -> None:
    contours = ["circle", "star"]
    runs = {
        kind: g.tune("gwo", contours, PAPER, max_evaluations=1200, seed=0, objective=kind)
        for kind in ("itae", "effort")
    }
    du = {
        k: sum(r.metrics.filter(r.metrics["contour"] == "average")[f"du_rms_{a}"][0] for a in AXES)
        for k, r in runs.items()
    }
    # Measured: 1.86 against 0.069 V per sample (seeds 1 to 4: the effort
    # objective lower on each).
    assert du["effort"] < 0.25 * du["itae"], du
    assert runs["effort"].config.objective.kind == "effort"


def test_objective_config_is_validated_and_round_trips() -> None:
    cfg = g.SimConfig(objective={"kind": "constrained", "max_sync": 25.0})
    assert cfg.objective.max_sync == 25.0 and cfg.objective.du_weight == 300.0
    back = g.SimConfig.from_toml(cfg.to_toml())
    assert back == cfg
    assert "[objective]" in cfg.to_toml()
    with pytest.raises(g.ConfigError, match="objective.kind"):
        g.SimConfig(objective={"kind": "efort"})
    with pytest.raises(g.ConfigError, match=r"objective.du_weight.*-1"):
        g.SimConfig(objective={"du_weight": -1.0})
    with pytest.raises(g.ConfigError, match="objective.max_saturation"):
        g.SimConfig(objective={"max_saturation": 2.0})
    with pytest.raises(g.ConfigError, match="objective"):
        g.SimConfig(objective={"weight": 1.0})
    with pytest.raises(g.ConfigError, match="objective"):
        g.tune("gwo", "circle", objective=3)


def test_deployable_names_the_reason() -> None:
    chatter = g.simulate(*_paper("GWO"))
    ok, why = g.results.deployable(chatter.metrics)
    assert not ok and "du_ym" in why and "V/sample" in why
    smooth = g.simulate(np.full(18, 0.1), "circle", PAPER)
    assert g.results.deployable(smooth.metrics) == (True, "")
    row = g.evaluate(np.full(18, 0.1), ["circle"], PAPER).row(0, named=True)
    assert g.results.deployable(row) == (True, "")
    with pytest.raises(TypeError, match="du_rms_x"):
        g.results.deployable({"diverged": False})


def _paper(alg: str):
    p, cfg = g.calibration.paper_case(alg)
    return p, "circle", cfg


def test_export_warns_for_a_chattering_controller_and_strict_refuses(tmp_path) -> None:
    p, cfg = g.calibration.paper_case("GWO")
    with pytest.warns(ChatterWarning, match="du_ym"):
        e = g.export_controller(p, tmp_path / "loud", cfg)
    assert e.not_deployable and "du_ym" in e.not_deployable
    d = e.coefficients()["effort"]
    assert d["chatter"] is True and "du_ym" in d["reason"]
    assert set(d["contours"]) == set(g.CONTOUR_NAMES)
    m = g.simulate(p, "heart", cfg).metrics
    assert d["contours"]["heart"]["du_rms"]["ym"] == m["du_rms_ym"]
    assert "WARNING: chattering controller" in e.header.read_text()
    with pytest.raises(g.ParamsError, match="strict"):
        g.export_controller(p, tmp_path / "strict", cfg, strict=True)
    assert not (tmp_path / "strict").exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error", ChatterWarning)
        quiet = g.export_controller(np.full(18, 0.1), tmp_path / "smooth", PAPER, strict=True)
    assert quiet.not_deployable is None
    assert quiet.coefficients()["effort"]["chatter"] is False
    assert "No chatter" in quiet.header.read_text()


def test_cli_export_strict_exits_2_on_a_chattering_run(tmp_path) -> None:
    p, cfg = g.calibration.paper_case("GWO")
    run = tmp_path / "run"
    g.tune("gwo", ["circle"], cfg, max_evaluations=40, seed=0, checkpoint=run)
    cmd = [sys.executable, "-m", "gantry_rs", "export", str(run), "--out"]
    loud = subprocess.run([*cmd, str(tmp_path / "a")], capture_output=True, text=True)
    strict = subprocess.run([*cmd, str(tmp_path / "b"), "--strict"], capture_output=True, text=True)
    desc = json.loads((tmp_path / "a" / "gantry_fofpid.json").read_text())
    if desc["effort"]["chatter"]:
        assert loud.returncode == 0 and "warning: exporting a chattering" in loud.stderr
        assert strict.returncode == 2 and "strict" in strict.stderr, strict.stderr
        assert not (tmp_path / "b").exists() or not any((tmp_path / "b").iterdir())
    else:
        pytest.fail("a 40-evaluation ITAE run was expected to chatter")


def test_the_average_row_of_a_chattering_contour_is_not_deployable() -> None:
    p = np.full(18, 0.1)
    df = g.evaluate(p, ["circle", "star"], PAPER.replace(u_max=0.05))
    avg = df.row(2, named=True)
    assert df["chatter"][2] == any(df["chatter"][:2])
    if avg["chatter"]:
        ok, why = g.results.deployable(avg)
        assert not ok and why
    with pytest.raises(TypeError, match="mapping"):
        g.results.deployable(df)


def test_huge_weights_still_prefer_a_run_that_ends() -> None:
    r = g.tune(
        "gwo",
        ["circle"],
        PAPER.replace(duration=2.0),
        max_evaluations=200,
        seed=0,
        objective={"kind": "effort", "du_weight": 1e300},
    )
    assert not r.metrics["diverged"][0]
    assert r.fitness < 1e9


def test_thread_counts_are_bounded() -> None:
    pop = np.full((2, 18), 1.0)
    with pytest.raises(g.ConfigError, match="threads: at most 1024"):
        g.evaluate(pop, ["circle"], threads=100_000)


def test_objective_and_realism_do_not_change_how_the_paper_gains_are_read() -> None:
    from gantry_rs.calibration import table4_reading
    from gantry_rs.report.render import _intro

    tuned = PAPER.replace(
        objective={"kind": "effort"},
        realism={"delay": 1},
        anti_windup={"method": "back-calculation"},
    )
    assert table4_reading(tuned) == table4_reading(PAPER) != "literal"
    text = _intro(tuned)
    assert "recovered from the paper's Tables 4 and 5" in text
    assert "ITAE plus 300 x the summed RMS du" in text and "anti-windup" in text
