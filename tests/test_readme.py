"""The README's first example runs as written, under the report's
conventions: the ATE it prints for the paper's GWO gains on the star is the
one the report's table of the paper's own gains gives."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import gantry_rs as g
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _example() -> str:
    text = README.read_text(encoding="utf-8")
    section = text.split("## Example", 1)[1]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


def test_readme_example_prints_the_reports_ate(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    from gantry_rs.report import presets_table

    code = _example()
    assert len([line for line in code.splitlines() if line.strip()]) <= 7
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), {})
    printed = out.getvalue()
    m = re.search(r"SimResult\(star, 10001 samples: .*ATE ([0-9.]+) µm", printed)
    assert m, printed
    table = presets_table(g.SimConfig.preset("paper"))
    row = table.filter((table["algorithm"] == "GWO") & (table["contour"] == "star")).row(
        0, named=True
    )
    assert m.group(1) == f"{row['ate']:.4g}"
    assert (tmp_path / "star.png").stat().st_size > 10_000  # res.plot(...) drew the figure


def test_reprs_are_short(tmp_path):
    p, cfg = g.calibration.paper_case("GWO")
    res = g.simulate(p, "circle", cfg)
    tuned = g.tune("pso", contours=["circle"], population=4, iterations=2, seed=0)
    objects = [res, tuned, p, cfg, g.SimConfig(), g.SimConfig(ts=5e-4, u_max=3.0), tuned.best]
    for obj in objects:
        r = repr(obj)
        assert len(r) < 300, r
    assert repr(g.SimConfig()) == "SimConfig()"
    assert repr(cfg) == 'SimConfig.preset("paper")'
    assert "ts=0.0005, u_max=3.0 changed" in repr(g.SimConfig(ts=5e-4, u_max=3.0))
    assert f"ATE {res.metrics['ate']:.4g} µm" in repr(res)
    assert f"fitness {tuned.fitness:.6g}" in repr(tuned)


def test_plots_have_the_expected_axes(tmp_path):
    pytest.importorskip("matplotlib")
    p, cfg = g.calibration.paper_case("IWO")
    res = g.simulate(p, "heart", cfg)
    fig = res.plot(tmp_path / "heart.png")
    titles = [ax.get_title() for ax in fig.axes]
    for want in ("(a) X tracking error", "(b) Y tracking errors", "(d) X-Y: reference"):
        assert any(t.startswith(want) for t in titles), titles
    assert len(fig.axes) == 7  # six panels and the colour bar
    assert (tmp_path / "heart.png").stat().st_size > 10_000
    # Each call draws a figure of its own.
    assert res.plot() is not fig
    tuned = g.tune("gwo", contours=["circle"], population=4, iterations=3, seed=1)
    lf = tuned.plot()
    assert len(lf.axes) == 1 and lf.axes[0].get_yscale() == "log"
    (line, *_) = lf.axes[0].get_lines()
    assert list(line.get_ydata()) == tuned.history["best"].to_list()


def test_progress_bar_on_request_only(capfd):
    g.tune("gwo", contours=["circle"], population=4, iterations=3, seed=0, progress=True)
    err = capfd.readouterr().err
    assert "gwo [" in err and "iteration" in err and "best" in err
    assert err.endswith("\r"), "the line is cleared at the end"
    g.tune("gwo", contours=["circle"], population=4, iterations=3, seed=0)  # not a terminal
    g.tune("gwo", contours=["circle"], population=4, iterations=3, seed=0, progress=False)
    assert capfd.readouterr().err == ""
    with pytest.raises(TypeError, match="progress"):
        g.tune("gwo", contours=["circle"], population=4, iterations=1, progress="yes")
    p = g.Plant()
    g.optim.tune_robust(
        "gwo", [p, p], contours=["circle"], population=4, iterations=2, progress=True
    )
    assert "gwo x 2 plants [" in capfd.readouterr().err


def test_contour_names_are_case_insensitive():
    p, cfg = g.calibration.paper_case("GWO")
    a = g.simulate(p, "Star", cfg.replace(duration=1.0))
    b = g.simulate(p, " star ", cfg.replace(duration=1.0))
    assert a.metrics == b.metrics and a.contour.name == "star"
    with pytest.raises(g.ContourError, match="'Stars'"):
        g.simulate(g.Params.paper("GWO"), "Stars")


def test_readme_identification_snippet_runs_on_the_shipped_data():
    """The "Your own gantry" snippet names its data (it used t, u, y and
    x_exp, never defined): its identification lines run as written, and
    the shipped experiments give back the paper's X model (eq. 8)."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Your own gantry", 1)[1]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    lines = code.splitlines()
    upto = next(k for k, line in enumerate(lines) if line.startswith("cfg = "))
    ns: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile("\n".join(lines[:upto]), str(README), "exec"), ns)
    assert "b0" in out.getvalue()
    x = ns["gi"].plant.x
    paper = g.Plant().x
    assert x.num[0] == pytest.approx(paper.num[0], rel=1e-3)
    assert list(x.den) == pytest.approx(list(paper.den), rel=1e-3)
