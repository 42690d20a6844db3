"""Hostile inputs: every one ends in a GantryError naming a field, or in a
finite, valid result; never a panic, an abort, a hang or another exception."""

import dataclasses
import json
import math
import os
import re
import subprocess
import sys

import gantry_rs as g
import numpy as np
import pytest
from gantry_rs import GantryError, Params, SimConfig
from gantry_rs.config import TransferFunction
from gantry_rs.contours import Nurbs
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

P = Params.paper("IWO")
# A short run keeps each example cheap; the fields under test are varied on top.
SHORT = {"duration": 0.05}

# "field: message": a dotted name (or an option) before the first colon.
NAMED = re.compile(r"^[\w\-./\[\] ]+: \S")


def named(e: BaseException) -> bool:
    return bool(NAMED.match(str(e)))


def assert_named_error(e: BaseException) -> None:
    assert isinstance(e, GantryError), f"{type(e).__name__}: {e}"
    assert named(e), f"error does not name its field: {e}"
    assert not re.search(r"line \d+ column \d+", str(e)), f"parser position in: {e}"


def assert_valid_metrics(m: dict) -> None:
    assert math.isfinite(m["itae"]) and m["itae"] >= 0, m
    if not m["diverged"]:
        for k in ("ate", "tesd", "max_sync", "max_error"):
            assert math.isfinite(m[k]) and m[k] >= 0, (k, m)


# ---------------------------------------------------------------------------
# Numerically empty configurations (defect 10): the filters, plants and
# reference must come out finite, or the field that broke them is named.


@pytest.mark.parametrize(
    "change, field",
    [
        ({"oustaloup": {"wb": 1e-307}}, "oustaloup.wb"),
        ({"plant": {"x": {"num": [1.41e7], "den": [1.0, 1e300, 144.73, 0.0]}}}, "plant.x"),
        ({"plant": {"sm": {"num": [1.0], "den": [1e-300, 1.0, 1.0, 0.0]}}}, "plant.sm"),
    ],
)
def test_numerically_empty_configs_name_the_field(change, field):
    with pytest.raises(GantryError) as info:
        SimConfig.from_dict(change)
    assert str(info.value).startswith(field + ":"), info.value


def test_a_curve_too_large_for_double_precision_is_a_contour_error():
    c = Nurbs(degree=2, points=[(0, 0), (1e200, 1), (2, 0)], knots=[0, 0, 0, 1, 1, 1])
    with pytest.raises(g.ContourError, match="^points: .*arc length"):
        g.simulate(P, c, SimConfig(**SHORT))


def test_extreme_but_representable_plants_still_give_finite_results():
    pl = SimConfig().plant
    for num in (1e-300, 1e300):
        cfg = SimConfig(
            plant=dataclasses.replace(pl, x=TransferFunction((num,), pl.x.den)), **SHORT
        )
        assert_valid_metrics(g.simulate(P, "circle", cfg).metrics)


# ---------------------------------------------------------------------------
# Errors a user can read (defect 15).


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: SimConfig(time_law=3), "time_law"),
        (lambda: SimConfig(tune_kc=1), "tune_kc"),
        (lambda: SimConfig(oustaloup={"n": 2.5}), "oustaloup.n"),
        (lambda: SimConfig(oustaloup={"method": 2}), "oustaloup.method"),
        (lambda: SimConfig(ts="a"), "ts"),
        (lambda: SimConfig(axes={"x": {"e_scale": "a"}}), "axes.x.e_scale"),
        (lambda: SimConfig(axes={"x": {"scale": 1}}), "axes.x.scale"),
        (lambda: SimConfig(plant={"ms": {"num": [math.nan], "den": [1, 2, 0]}}), "plant.ms.num"),
        (lambda: SimConfig(plant={"ss": ([1, 2], [1, 2])}), "plant.ss"),
        (lambda: g.tune("pso", iterations=1, w=math.nan), "pso.w"),
        (lambda: g.tune("pso", iterations=1, population=2.5), "pso.population"),
        (lambda: g.tune("iwo", iterations=1, s_max=np.int64(0)), "iwo.s_max"),
        (lambda: SimConfig.from_toml("ts = 'a'\n"), "ts"),
    ],
)
def test_input_errors_name_their_field_without_parser_positions(make, field):
    with pytest.raises(GantryError) as info:
        make()
    assert_named_error(info.value)
    assert str(info.value).startswith(field + ":"), info.value


def test_large_values_are_printed_compactly():
    with pytest.raises(g.ConfigError) as info:
        SimConfig(oustaloup={"wh": 1e300})
    assert "1e300" in str(info.value) and "0000000000" not in str(info.value)


# ---------------------------------------------------------------------------
# The command line (defect 16): usage errors exit 2 with one line.


def run_cli(*args, timeout=60):
    return subprocess.run(
        [sys.executable, "-m", "gantry_rs", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.mark.parametrize(
    "args, option",
    [
        (["reproduce", "--algorithms", "aco"], "--algorithms"),
        (["reproduce", "--iterations", "-1"], "--iterations"),
        (["reproduce", "--population", "0"], "--population"),
        (["reproduce", "--seeds", "0"], "--seeds"),
        (["reproduce", "--workers", "0"], "--workers"),
        (["presets", "--config", "/nonexistent/gantry.toml"], "--config"),
        (["calibrate-paper", "--restarts", "0"], "--restarts"),
        (["calibrate-paper", "--settings", "--quick"], "--settings"),
    ],
)
def test_cli_usage_errors_exit_2_with_one_line(args, option):
    r = run_cli(*args)
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and option in lines[0] and "error" in lines[0], r.stderr


def test_cli_out_that_is_a_file_and_a_bad_config_file(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("x")
    r = run_cli("reproduce", "--out", str(f))
    assert r.returncode == 2 and "--out" in r.stderr and "Traceback" not in r.stderr, r
    bad = tmp_path / "bad.toml"
    bad.write_text("ts = -1\n")
    r = run_cli("presets", "--config", str(bad))
    assert r.returncode == 2 and "ts:" in r.stderr and "Traceback" not in r.stderr, r


def test_cli_unreachable_scheduler_fails_fast_naming_it(tmp_path):
    import socket

    # A port nothing listens on: bind one, close it, use it.
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    address = f"tcp://127.0.0.1:{port}"
    r = run_cli("reproduce", "--quick", "--scheduler", address, "--out", str(tmp_path), timeout=20)
    assert r.returncode == 2, r
    assert address in r.stderr and "Traceback" not in r.stderr, r.stderr


@pytest.mark.parametrize("address", ["foo", "inproc://x", "tcp://nohost", "udp://127.0.0.1:1"])
def test_cli_scheduler_addresses_a_study_cannot_use_are_refused(tmp_path, address):
    r = run_cli("reproduce", "--quick", "--scheduler", address, "--out", str(tmp_path), timeout=20)
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--scheduler" in lines[0] and address in lines[0], r.stderr


@pytest.mark.parametrize("behaviour", ["silent", "close", "junk"])
def test_cli_a_listener_that_is_not_a_dask_scheduler_ends_in_one_line(tmp_path, behaviour):
    """A plain server that accepts and never answers hung `reproduce` for
    500 s; one that closes at once or sends junk gave a traceback."""
    pytest.importorskip("distributed")
    import socket
    import threading

    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    port = srv.getsockname()[1]
    held = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            if behaviour == "close":
                c.close()
            elif behaviour == "junk":
                c.sendall(b"HTTP/1.0 200 OK\r\n\r\nhello" * 100)
                held.append(c)
            else:
                held.append(c)

    threading.Thread(target=serve, daemon=True).start()
    code = (
        "import sys\n"
        "import gantry_rs.study.execution as ex\n"
        "ex.CONNECT_TIMEOUT = 2.0\n"
        "from gantry_rs.__main__ import main\n"
        f"sys.exit(main(['reproduce', '--quick', '--scheduler', 'tcp://127.0.0.1:{port}', "
        f"'--out', {str(tmp_path / 'o')!r}]))\n"
    )
    try:
        r = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
        )
    finally:
        srv.close()
        for c in held:
            c.close()
    assert r.returncode == 2, r
    assert "Traceback" not in r.stderr, r.stderr
    assert f"tcp://127.0.0.1:{port}" in r.stderr.strip().splitlines()[-1], r.stderr


def test_cli_scheduler_address_without_dask_says_what_to_install(tmp_path):
    """Only an address needs Dask: without it the command stops at once,
    naming the option and the extra to install."""
    code = (
        "import sys; sys.modules['distributed'] = None\n"
        "from gantry_rs.__main__ import main\n"
        f"sys.exit(main(['reproduce', '--quick', '--scheduler', 'tcp://127.0.0.1:9', "
        f"'--out', {str(tmp_path / 'o')!r}]))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r
    assert "--scheduler tcp://127.0.0.1:9" in r.stderr and "gantry_rs[dask]" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr, r.stderr


# ---------------------------------------------------------------------------
# Damaged run files (defect 17): the error names the file.


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("run") / "r"
    g.tune("gwo", iterations=1, population=4, contours=["circle"], config=SHORT, checkpoint=d)
    return d


@pytest.mark.parametrize(
    "name, damage",
    [
        ("best.json", lambda t: t[: len(t) // 2]),
        ("best.json", lambda t: "[1, 2]"),
        ("best.json", lambda t: json.dumps({"params": {}})),
        ("history.csv", lambda t: 'a,b\n1,2,3\n"x'),
        ("history.csv", lambda t: "a,b\n1,2\n"),
        ("trace_circle.csv", lambda t: "x,y\n1,2\n"),
        ("config.toml", lambda t: t + "\nts = \n"),
    ],
)
def test_load_run_with_a_damaged_file_names_it(finished_run, tmp_path, name, damage):
    import shutil

    d = tmp_path / "copy"
    shutil.copytree(finished_run, d)
    f = d / name
    f.write_text(damage(f.read_text(encoding="utf-8")), encoding="utf-8")
    with pytest.raises(g.ConfigError) as info:
        g.load_run(d)
    assert str(f) in str(info.value), info.value
    assert "\n" not in str(info.value).strip(), info.value


def test_load_run_of_an_intact_copy_works(finished_run):
    r = g.load_run(finished_run)
    assert r.best is not None and math.isfinite(r.fitness)


# ---------------------------------------------------------------------------
# Property tests: arbitrary values through the public API.

ANY = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -1.0, 1e-300, 1e300, 1e-3, 2.5, 1e6, -1e-9]),
    st.integers(-(10**20), 10**20),
    st.sampled_from([0, 1, 2, 3, 20, 21, 10**9]),
    st.text(max_size=4),
    st.none(),
    st.booleans(),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=3),
)

CONFIG_FIELDS = [
    "ts",
    "duration",
    "time_law",
    "feed",
    "ramp",
    "u_max",
    "abort_error",
    "sync",
    "controller",
    "kc",
    "tune_kc",
    "kc_bounds",
    "integral_mode",
    "contour_variant",
    "oustaloup.wb",
    "oustaloup.wh",
    "oustaloup.n",
    "oustaloup.method",
    "fuzzy.t_norm",
    "fuzzy.aggregation",
    "axes.x.e_scale",
    "axes.ym.de_scale",
    "axes.ys.u_scale",
    "plant.x.num",
    "plant.mm.den",
    "plant.sm",
]

HYPO = settings(
    max_examples=int(os.environ.get("GANTRY_RS_HYPOTHESIS_EXAMPLES", "60")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)


def nested(path: str, value):
    d: dict = {}
    cur = d
    parts = path.split(".")
    for p in parts[:-1]:
        cur = cur.setdefault(p, {})
    cur[parts[-1]] = value
    return d


def merge(a: dict, b: dict) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def cheap(cfg: SimConfig) -> bool:
    """Runs that stay short (the point is validation, not long simulations)."""
    return cfg.duration / cfg.ts <= 5_000 and cfg.time_law != "constant-feed"


@HYPO
@given(st.lists(st.tuples(st.sampled_from(CONFIG_FIELDS), ANY), min_size=1, max_size=3))
def test_arbitrary_configs_give_a_named_error_or_a_valid_run(changes):
    d = dict(SHORT)
    for path, value in changes:
        d = merge(d, nested(path, value))
    try:
        cfg = SimConfig.from_dict(d)
    except GantryError as e:
        assert_named_error(e)
        return
    if cheap(cfg):
        try:
            m = g.simulate(P, "circle", cfg).metrics
        except GantryError as e:
            assert_named_error(e)
            return
        assert_valid_metrics(m)


@HYPO
@given(st.integers(0, 17), ANY)
def test_arbitrary_gains_give_a_named_error_or_a_valid_run(i, value):
    v = list(P.to_vector())
    v[i] = value
    try:
        p = Params.from_vector(v)
        m = g.simulate(p, "circle", SimConfig(**SHORT)).metrics
    except GantryError as e:
        assert_named_error(e)
        return
    assert_valid_metrics(m)


@HYPO
@given(
    st.integers(-1, 6),
    st.lists(st.tuples(ANY, ANY), min_size=0, max_size=6),
    st.one_of(st.none(), st.lists(ANY, max_size=8)),
    st.one_of(st.none(), st.lists(ANY, max_size=8)),
)
def test_arbitrary_curves_give_a_named_error_or_a_valid_run(degree, points, knots, weights):
    try:
        c = Nurbs(degree=degree, points=points, knots=knots, weights=weights)
        m = g.simulate(P, c, SimConfig(**SHORT)).metrics
    except GantryError as e:
        assert_named_error(e)
        return
    assert_valid_metrics(m)


@pytest.mark.parametrize(
    "num, den",
    [
        # Found by the property test below (they hung the balancing of the
        # matrix exponential: a tiny leading coefficient makes the companion
        # matrix's entries overflow to infinity, and a column sum of
        # infinity never shrank).
        (
            [3.9e-263, -1e-09, 5e-324],
            [2.2250738585072014e-308, 0.001, -1.7976931348623157e308, 2.5],
        ),
        ([-1.2080278262954522e255], [-1.61617962128e-312, -456096.0, -1.4418166895345248e130]),
        ([8.4e-114, 2.5, 0.0], [1e-300, 692926.0, -793645.0, 1e9]),
    ],
)
def test_plants_whose_realisation_overflows_are_refused_by_name(num, den):
    with pytest.raises(GantryError, match=r"^plant\.x"):
        SimConfig(plant={"x": {"num": num, "den": den}}, **SHORT)


@HYPO
@given(st.lists(ANY, max_size=5), st.lists(ANY, max_size=5))
def test_arbitrary_plants_give_a_named_error_or_a_valid_run(num, den):
    try:
        cfg = SimConfig(plant={"x": {"num": num, "den": den}}, **SHORT)
        m = g.simulate(P, "circle", cfg).metrics
    except GantryError as e:
        assert_named_error(e)
        return
    assert_valid_metrics(m)


OPT_KWARGS = st.fixed_dictionaries(
    {},
    optional={
        "iterations": ANY,
        "population": ANY,
        "seed": ANY,
        "max_evaluations": ANY,
        "target": ANY,
        "time_limit": ANY,
    },
)


@HYPO
@given(st.sampled_from(g.optim.ALGORITHMS), OPT_KWARGS, st.lists(st.tuples(ANY, ANY), max_size=3))
def test_arbitrary_optimize_calls_give_a_named_error_or_a_valid_result(algorithm, kw, bounds):
    # Keep a valid run short: the budget is what makes a run cheap.
    if isinstance(kw.get("iterations"), int) and kw["iterations"] > 5:
        kw["iterations"] = 5
    if isinstance(kw.get("population"), int) and kw["population"] > 50:
        kw["max_evaluations"] = 100
    # A budget alone ends a run: a drawn budget of 10**9 with an unreachable
    # target ran for hours. (Non-integers stay, to be refused by name.)
    budget = kw.get("max_evaluations")
    if isinstance(budget, int) and not isinstance(budget, bool) and budget > 500:
        kw["max_evaluations"] = 500
    try:
        with np.errstate(over="ignore"):  # huge boxes overflow the objective to inf
            r = g.optimize(lambda xs: np.sum(np.square(xs), axis=1), bounds, algorithm, **kw)
    except GantryError as e:
        assert_named_error(e)
        return
    assert math.isfinite(r.fitness) or r.fitness == math.inf
    lo, hi = np.asarray(bounds, dtype=float).T
    assert np.all(r.x >= lo) and np.all(r.x <= hi)


RUN_KEYS = [
    "ts",
    "duration",
    "oustaloup.n",
    "optimizer.algorithm",
    "optimizer.seed",
    "optimizer.iterations",
    "optimizer.population",
    "optimizer.budget",
    "optimizer.contours",
    "optimizer.time_limit",
    "optimizer.settings.w",
    "optimizer.settings.s_max",
]


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return '""'


@HYPO
@given(st.lists(st.tuples(st.sampled_from(RUN_KEYS), ANY), min_size=1, max_size=3))
def test_arbitrary_run_files_give_a_named_error_or_parse(changes):
    tables: dict = {}
    for key, value in changes:
        table, _, name = key.rpartition(".")
        tables.setdefault(table, {})[name] = value
    text = ""
    for table, kv in sorted(tables.items()):
        text += f"[{table}]\n" if table else ""
        text += "".join(f"{k} = {toml_value(v)}\n" for k, v in kv.items())
    text = text.replace("nan", "nan").replace("inf", "inf")
    try:
        sim_json, opt_json = g._core.run_config_from_toml(text)
    except GantryError as e:
        assert_named_error(e)
        return
    json.loads(sim_json), json.loads(opt_json)
