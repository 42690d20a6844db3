"""The exported controller: the C99 files (built with the exported replay
program by the system's C compiler), and an implementation written here from
the JSON description alone, each replayed on the simulator's recorded runs,
must give the simulator's voltages to the bit."""

import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import gantry_rs as g
import numpy as np
import polars as pl
import pytest

CFLAGS = ["-std=c99", "-O2", "-ffp-contract=off", "-Wall", "-Wextra", "-pedantic", "-Werror"]

INPUTS = ("rx", "ry", "x", "ym", "ys")
OUTPUTS = ("ux", "uym", "uys")


def _compile(export: g.export.ControllerExport) -> Path:
    """The exported replay program, built with the exported controller."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    # The Rust toolchain links with the system's C compiler, so one is here.
    assert cc, "no C compiler (cc, gcc or clang) on PATH"
    exe = export.source.parent / "replay"
    r = subprocess.run(
        [cc, *CFLAGS, str(export.source), str(export.replay), "-lm", "-o", str(exe)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    return exe


def _run(exe: Path, text: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(exe)], input=text, capture_output=True, text=True)


def _replay(exe: Path, rows, header: bool = True) -> list:
    """Rows of (rx, ry, x, ym, ys) through the replay program, as CSV with
    Python's shortest round-trip decimals; its output parsed back exactly."""
    text = "rx,ry,x,ym,ys\n" if header else ""
    text += "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)
    out = _run(exe, text)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "ux,uym,uys,fault"
    return [(*(float(v) for v in ln.split(",")[:3]), int(ln.split(",")[3])) for ln in lines[1:]]


def _bits(v: float) -> int:
    return int(np.float64(v).view(np.int64))


CASES = {
    # Anti-windup on saturating voltages, under the realism options (the
    # controller sees, and the trace records, the encoders' positions).
    "anti-windup": (
        lambda: g.Params.paper("IWO"),
        lambda: g.SimConfig.preset("paper").replace(
            u_max=2.0,
            anti_windup={"method": "back-calculation", "tracking_time": 0.02},
            realism={"encoder_resolution": 1.0, "delay": 1, "noise_std": 0.4, "dac_bits": 12},
        ),
        "circle",
    ),
    # The specification's conventions with cross-coupled Y (kc = -5).
    "cross-coupled": (
        lambda: g.Params.paper("GWO"),
        lambda: g.SimConfig(sync="cross-coupled"),
        "star",
    ),
    # The paper's recovered conventions: parallel Y.
    "paper": (lambda: g.Params.paper("IWO"), lambda: g.SimConfig.preset("paper"), "heart"),
    # Every other branch: cascade sections, exact integrators (two for lambda
    # in (1, 2)), product-sum inference, master-slave, a tuned kc.
    "branches": (
        lambda: np.r_[g.Params.paper("PSO").to_vector(), -3.0],
        lambda: g.SimConfig(
            oustaloup=g.config.Oustaloup(realisation="cascade"),
            integral_mode="exact-integrator",
            fuzzy=g.config.Fuzzy(t_norm="product", aggregation="sum"),
            sync="master-slave",
            tune_kc=True,
        ),
        "circle",
    ),
    # Integer orders (no fractional part) and the tuned scales in the vector.
    "integer-orders-and-scales": (
        lambda: np.r_[
            [
                1.2,
                0.8,
                1.1,
                0.6,
                1.0,
                1.0,
                0.4,
                1.7,
                1.9,
                1.2,
                1.6,
                1.5,
                1.9,
                0.1,
                0.3,
                1.8,
                1.0,
                0.5,
            ],
            [1.3, 2.5, 0.4, 1.2, 2.3, 0.3, 1.1, 2.4, 0.5],
        ],
        lambda: g.SimConfig(tune_scales=True),
        "bow",
    ),
}


def _in_box(law, at, **config):
    """A vector of ``law`` at fraction ``at`` of its box, and its config."""
    cfg = g.SimConfig(controller=law, **config)
    lo, hi = (np.array(b) for b in cfg._sim.parameter_bounds())
    return lo + at * (hi - lo), cfg


# The baseline laws, each under options its path has (anti-windup, kc).
for _law, _at, _config, _contour in (
    ("pid", 0.3, {"anti_windup": {"method": "back-calculation"}, "u_max": 3.0}, "star"),
    ("fopid", 0.25, {"sync": "cross-coupled", "tune_kc": True}, "heart"),
    ("fuzzy-pid", 0.5, {"sync": "master-slave"}, "circle"),
):
    CASES[f"law-{_law}"] = (
        lambda law=_law, at=_at, config=_config: _in_box(law, at, **config)[0],
        lambda law=_law, at=_at, config=_config: _in_box(law, at, **config)[1],
        _contour,
    )


@pytest.fixture(scope="module", params=sorted(CASES))
def case(request, tmp_path_factory):
    params, config, contour = CASES[request.param]
    p, cfg = params(), config()
    out = tmp_path_factory.mktemp(request.param)
    export = g.export_controller(p, out, config=cfg, name=f"ctl_{request.param.replace('-', '_')}")
    run = g.simulate(p, contour, cfg)
    assert not run.metrics["diverged"]
    return export, run


def test_the_c_controller_gives_the_simulators_voltages_to_the_bit(case):
    export, run = case
    exe = _compile(export)
    tr = run.trace
    got = _replay(exe, tr.select(INPUTS).iter_rows())
    assert len(got) == tr.height > 1000
    for name, col in zip(OUTPUTS, range(3)):
        want = tr[name].to_numpy()
        diff = [k for k in range(tr.height) if _bits(got[k][col]) != _bits(want[k])]
        assert not diff, (
            f"{name}: first differs at sample {diff[0]}: {got[diff[0]][col]} vs {want[diff[0]]}"
        )
    assert all(r[3] == 0 for r in got)
    # The voltages move: this is a live controller, not zeros.
    assert np.abs(tr["ux"].to_numpy()).max() > 0.1


def test_the_divergence_flag_trips_as_the_simulator_stops(case):
    export, run = case
    exe = _compile(export)
    tr = run.trace.head(50)
    cfg = export.coefficients()
    abort = cfg["abort_error"]
    rows = list(tr.select(INPUTS).iter_rows())
    last = rows[-1]
    far = (last[0], last[1], last[2] - 1.01 * abort, last[3], last[4])
    nan = (last[0], last[1], last[2], math.nan, last[4])
    out = _replay(exe, [*rows, far])
    assert [r[3] for r in out] == [0] * 50 + [1]
    assert _replay(exe, [*rows, nan])[-1][3] == 1


def test_the_replay_program_reads_the_traces_csv_and_refuses_bad_lines(case, tmp_path):
    export, run = case
    exe = _compile(export)
    tr = run.trace.head(200)
    want = _replay(exe, tr.select(INPUTS).iter_rows())
    # The documented way: the trace's own CSV, as Polars writes it.
    csv = tmp_path / "samples.csv"
    tr.select(INPUTS).write_csv(csv)
    out = _run(exe, csv.read_text())
    assert out.returncode == 0, out.stderr
    got = [tuple(float(v) for v in ln.split(",")) for ln in out.stdout.splitlines()[1:]]
    assert [[_bits(v) for v in r] for r in got] == [[_bits(v) for v in r] for r in want]
    # C99 hexadecimal input, no header.
    hexed = [(*(float.fromhex(float(v).hex()) for v in r),) for r in tr.select(INPUTS).iter_rows()]
    assert _replay(exe, hexed, header=False) == want
    bad = _run(exe, "rx,ry,x,ym,ys\n1,2,3,4,5\n1,2,oops,4,5\n")
    assert bad.returncode == 2 and "line 3" in bad.stderr


class JsonController:
    """The controller built from the JSON description alone, following its
    documented semantics (docs/export.md), one Python float operation per
    operation of the description."""

    def __init__(self, doc):
        self.doc = doc
        self.ts, self.inv_ts = doc["ts"], doc["inv_ts"]
        self.axes = doc["axes"]
        self.state = [
            {
                **{
                    op: {"in": [0.0, 0.0], "out": [0.0, 0.0], "s": [0.0] * 41, "started": False}
                    for op in ("d_mu", "i_lambda")
                },
                "excess": 0.0,
            }
            for _ in range(3)
        ]

    @staticmethod
    def _max(a, b):
        return b if a != a else a if b != b else (a if a > b else b)

    @staticmethod
    def _min(a, b):
        return b if a != a else a if b != b else (a if a < b else b)

    def _op(self, op, st, x):
        v = x
        n = op["int_order"]
        for i in range(abs(n)):
            if n > 0:
                prev = st["in"][i] if st["started"] else v
                st["in"][i] = v
                v = (v - prev) * self.inv_ts
            else:
                y = st["out"][i] + 0.5 * self.ts * (v + st["in"][i])
                st["in"][i] = v
                st["out"][i] = y
                v = y
        st["started"] = True
        s = st["s"]
        if op["form"] == "parallel":
            y = op["direct"] * v
            for k, (p, w) in enumerate(zip(op["pole"], op["weight"])):
                y += s[k]
                s[k] = p * s[k] + w * v
            v = y
        elif op["form"] == "cascade":
            v *= op["gain"]
            for k, (b0, b1, a1) in enumerate(zip(op["b0"], op["b1"], op["a1"])):
                y = b0 * v + s[k]
                s[k] = b1 * v - a1 * y
                v = y
        return v

    def _flc(self, e, de):
        fz = self.doc["fuzzy"]
        peaks, hw, out = fz["input_peaks"], fz["half_width"], fz["output_singletons"]
        product, add = fz["t_norm"] == "product", fz["aggregation"] == "sum"
        e, de = min(max(e, -1.0), 1.0), min(max(de, -1.0), 1.0)
        mu = [0.0] * 9
        for i in range(5):
            a = self._max(1.0 - abs(e - peaks[i]) / hw, 0.0)
            for j in range(5):
                b = self._max(1.0 - abs(de - peaks[j]) / hw, 0.0)
                w = a * b if product else self._min(a, b)
                mu[i + j] = mu[i + j] + w if add else self._max(mu[i + j], w)
        num = den = 0.0
        for k in range(9):
            num += out[k] * mu[k]
            den += mu[k]
        return num / den

    def _axis(self, a, st, e):
        ax = self.axes[a]
        de = self._op(ax["d_mu"], st["d_mu"], e)
        en, den = ax["ke_n"] * e, ax["kde_n"] * de
        if ax["fuzzy"]:
            c = ii = self._flc(en, den)
        else:
            c, ii = en + den, ax["ki_n"] * e
        ci = ii + ax["aw"] * st["excess"] if ax["aw"] != 0.0 else ii
        ic = self._op(ax["i_lambda"], st["i_lambda"], ci)
        v = ax["u_scale"] * (ax["alpha"] * c + ax["beta"] * ic)
        u = min(max(v, -ax["u_max"]), ax["u_max"])
        st["excess"] = u - v
        return u

    def step(self, rx, ry, x, ym, ys):
        ex, em, es, esync = rx - x, ry - ym, ry - ys, ym - ys
        kc = self.doc["kc"]
        in_m, in_s = {
            "parallel": (em, es),
            "master-slave": (em, esync),
            "cross-coupled": (em - kc * esync, es + kc * esync),
        }[self.doc["sync"]]
        return [self._axis(a, self.state[a], e) for a, e in enumerate((ex, in_m, in_s))]


def test_the_json_description_is_the_whole_controller(case):
    export, run = case
    doc = export.coefficients()
    assert doc["format"] == "gantry_rs controller" and doc["version"] == 1
    ctl = JsonController(doc)
    tr = run.trace.head(1500)
    for k, row in enumerate(tr.select(INPUTS).iter_rows()):
        got = ctl.step(*row)
        want = [tr[c][k] for c in OUTPUTS]
        assert [_bits(v) for v in got] == [_bits(v) for v in want], f"sample {k}"


def test_the_description_names_the_parameters_and_config(tmp_path):
    cfg = g.SimConfig.preset("paper")
    p = g.Params.paper("BBO")
    with_cfg = g.export_controller(p, tmp_path, cfg)
    doc = with_cfg.coefficients()
    names = [n for n, _ in doc["parameters"]]
    assert names == list(cfg.parameter_names)
    assert [v for _, v in doc["parameters"]] == list(p.to_vector())
    assert g.SimConfig.from_dict(doc["config"]) == cfg
    assert doc["ts"] == cfg.ts and doc["sync"] == cfg.sync


def test_the_effort_check_is_each_contours_own_simulation(tmp_path):
    """The export's effort section is the simulator's metrics on each of the
    paper's contours, whether the contours' references are built for it or
    kept from an earlier call (a fresh config's first export builds them;
    evaluate() and the next export reuse them)."""
    cfg = g.SimConfig.preset("paper").replace(abort_error=4.5e4)  # a config no test used
    p = g.Params.paper("IWO")
    first = g.export_controller(p, tmp_path / "a", cfg).coefficients()["effort"]
    rows = g.evaluate(p, list(g.CONTOUR_NAMES), cfg)
    again = g.export_controller(p, tmp_path / "b", cfg).coefficients()["effort"]
    assert again == first
    for row in rows.filter(pl.col("contour") != "average").iter_rows(named=True):
        got = first["contours"][row["contour"]]
        assert got["ate"] == row["ate"] and got["max_sync"] == row["max_sync"]
        assert got["du_rms"] == {a: row[f"du_rms_{a}"] for a in ("x", "ym", "ys")}


@pytest.mark.parametrize("name", ["op", "axis", "frac", "INV", "X_D", "TS", "main", "flc"])
def test_any_identifier_is_a_name_that_builds(name, tmp_path):
    """Names whose symbols or macros could meet the source's own identifiers
    (an internal `op_step`, `INV_TS`, ...) build with -Werror and give the
    same voltages as the default name."""
    p, cfg = g.Params.paper("GWO"), g.SimConfig(sync="cross-coupled")
    rows = list(g.simulate(p, "circle", cfg).trace.head(100).select(INPUTS).iter_rows())
    default = _replay(_compile(g.export_controller(p, tmp_path / "default", cfg)), rows)
    named = _replay(_compile(g.export_controller(p, tmp_path / "named", cfg, name=name)), rows)
    assert named == default


def test_bad_names_and_params_are_refused_naming_the_field(tmp_path):
    p = g.Params.paper("GWO")
    for bad in ("", "1ctl", "my-ctl", "a b"):
        with pytest.raises(g.ConfigError, match="name"):
            g.export_controller(p, tmp_path, name=bad)
    with pytest.raises(g.ParamsError, match="params"):
        g.export_controller(np.ones(5), tmp_path)
    with pytest.raises(g.ParamsError, match="x.ke"):
        g.export_controller(np.full(18, np.nan), tmp_path)
    assert not list(tmp_path.iterdir())


def test_a_tuning_run_exports_its_best_under_its_own_config(tmp_path, binary):
    toml = tmp_path / "run.toml"
    toml.write_text(
        'sync = "cross-coupled"\n[optimizer]\nalgorithm = "gwo"\niterations = 2\n'
        'contours = ["circle"]\n[optimizer.settings]\npopulation = 6\n'
    )
    run_dir = tmp_path / "run"
    subprocess.run(
        [binary, "--quiet", "tune", "--config", str(toml), "--out", str(run_dir)],
        check=True,
        capture_output=True,
    )
    run = g.load_run(run_dir)
    py = g.export_controller(run, tmp_path / "py")
    with pytest.raises(TypeError, match="config"):
        g.export_controller(run, tmp_path / "py", config=g.SimConfig())
    # The binary writes the same three files from the run's config and best.json.
    subprocess.run(
        [
            binary,
            "export",
            "--config",
            str(run_dir / "config.toml"),
            "--params",
            str(run_dir / "best.json"),
            "--out",
            str(tmp_path / "bin"),
        ],
        check=True,
        capture_output=True,
    )
    files = (py.header, py.source, py.description, py.replay)
    for f in files:
        assert (tmp_path / "bin" / f.name).read_text() == f.read_text(), f.name
    assert json.loads(py.description.read_text())["sync"] == run.config.sync
    # And so does `python -m gantry_rs export RUN_DIR`.
    cli = tmp_path / "cli"
    r = subprocess.run(
        [sys.executable, "-m", "gantry_rs", "export", str(run_dir), "--out", str(cli)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(cli / f.name) for f in files]
    for f in files:
        assert (cli / f.name).read_text() == f.read_text(), f.name
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "gantry_rs",
            "export",
            str(run_dir),
            "--out",
            str(cli),
            "--name",
            "a-b",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "name" in r.stderr and "a-b" in r.stderr
    r = subprocess.run(
        [sys.executable, "-m", "gantry_rs", "export", str(tmp_path / "none"), "--out", str(cli)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "none" in r.stderr


def test_the_binary_refuses_a_bad_name(tmp_path, binary):
    r = subprocess.run(
        [binary, "export", "--preset", "paper:GWO", "--out", str(tmp_path), "--name", "9x"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert "name" in r.stderr and "9x" in r.stderr


def test_the_description_carries_the_loops_margins(tmp_path):
    p, cfg = g.calibration.paper_case("PSO")
    with pytest.warns(g.export.ChatterWarning):
        doc = g.export_controller(p, tmp_path, cfg).coefficients()
    loops = doc["margins"]["loops"]
    table = g.diagnose(p, cfg, points=1000)
    assert sorted(loops) == sorted(table["loop"].to_list())
    for row in table.iter_rows(named=True):
        got = loops[row["loop"]]
        assert got["stable"] == row["stable"]
        for k in ("crossover_hz", "phase_margin_deg", "gain_margin_db", "gain_reduction_db", "ms"):
            if row[k] is None:
                assert got[k] is None, (row["loop"], k)
            else:
                assert got[k] == pytest.approx(row[k], rel=1e-9), (row["loop"], k)
