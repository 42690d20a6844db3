"""Identification from sampled data: recovery of the paper's five models on
data simulated independently (scipy's exact ZOH), uncertainty that covers
the truth, wrong structures flagged, bad data refused by name, and the
coupled Y procedure."""

import json
import subprocess
import sys

import gantry_rs as g
import numpy as np
import polars as pl
import pytest
from gantry_rs.identify import IdentificationError, identify, identify_gantry, prbs
from scipy import signal

TS = 1e-3
PLANT = g.Plant()
KEYS = ["x", "mm", "ms", "ss", "sm"]


def scipy_response(tf, u, ts=TS):
    """The model's ZOH response to u from rest, by scipy alone."""
    a, b, c, d = signal.tf2ss(tf.num, tf.den)
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), ts, method="zoh")
    _, y, _ = signal.dlsim((ad, bd, cd, dd, ts), u)
    return y[:, 0]


def truth(tf):
    return np.array(list(tf.num) + list(tf.den[1:3]))


def experiment(tf, seed, n=4000, noise=0.5, start=0.0):
    u = prbs(n, 50, 1.0, seed=seed)
    y = scipy_response(tf, u)
    rng = np.random.default_rng(1000 + seed)
    # 1 um encoder quantisation of a noisy position.
    ym = np.round(start + y + rng.normal(0.0, noise, n)) if noise else start + y
    return np.arange(n) * TS, u, ym


@pytest.mark.parametrize("key", KEYS)
def test_noise_free_data_gives_the_coefficients(key):
    tf = getattr(PLANT, key)
    t, u, y = experiment(tf, seed=1, noise=0.0)
    r = identify(t, u, y, offset="none")
    np.testing.assert_allclose(r.values, truth(tf), rtol=1e-6)
    assert r.names == ("b0", "a1", "a0")
    assert r.tf.den[0] == 1.0 and r.tf.den[-1] == 0.0
    assert r.nrmse > 99.9999
    assert r.exact and r.white and "exact to rounding" in r.summary()


@pytest.mark.parametrize("key", ["x", "ss"])
def test_the_reported_uncertainty_covers_the_truth(key):
    """1 um quantisation and 0.5 um noise, 12 seeds: with all three
    parameters within 2.5 standard deviations of the truth in at least 10
    seeds (the normal approximation's 99 % is 2.58), and the errors' spread
    matching the reported standard deviations within a factor of 2."""
    tf = getattr(PLANT, key)
    z = []
    for seed in range(12):
        t, u, y = experiment(tf, seed, start=350.0)
        r = identify(t, u, y)
        z.append((r.values - truth(tf)) / r.std)
        assert r.offset == pytest.approx(350.0, abs=1.0)
    z = np.array(z)
    covered = int(np.sum(np.all(np.abs(z) < 2.5, axis=1)))
    assert covered >= 10, z
    assert 0.5 < z.std() < 2.0, z.std()


def test_too_few_poles_fit_visibly_worse_and_say_so():
    tf = PLANT.ss
    t, u, y = experiment(tf, seed=3)
    right = identify(t, u, y)
    wrong = identify(t, u, y, structure="integrator+1")
    # The position's excursion dominates NRMSE on an integrating axis; the
    # residuals show the difference: four times the RMS here.
    assert wrong.nrmse < right.nrmse
    rms = lambda r: np.sqrt(np.mean(r.residuals**2))  # noqa: E731
    assert rms(wrong) > 2.0 * rms(right)
    assert right.white and not wrong.white and not right.exact
    assert "not white" in wrong.summary()
    assert "not white" not in right.summary()


def test_an_input_bias_explains_drift():
    tf = PLANT.x
    n = 4000
    u = prbs(n, 50, 1.0, seed=4)
    y = scipy_response(tf, u + 0.05)  # 50 mV of amplifier offset: drift
    t = np.arange(n) * TS
    r = identify(t, u, y, input_bias=True, offset="none")
    assert r.input_bias == pytest.approx(0.05, rel=1e-6)
    np.testing.assert_allclose(r.values, truth(tf), rtol=1e-6)
    plain = identify(t, u, y, offset="none")
    assert plain.nrmse < r.nrmse - 1e-3


def test_frames_csv_and_encoder_counts(tmp_path):
    tf = PLANT.mm
    t, u, y = experiment(tf, seed=5, noise=0.0)
    counts = y / 0.5  # a 0.5 um encoder
    frame = pl.DataFrame({"time": t, "volts": u, "enc": counts})
    cols = {"t": "time", "u": "volts", "y": "enc"}
    a = identify(frame, columns=cols, resolution=0.5, offset="none")
    np.testing.assert_allclose(a.values, truth(tf), rtol=1e-6)
    path = tmp_path / "step.csv"
    frame.write_csv(path)
    b = identify(str(path), columns=cols, resolution=0.5, offset="none")
    np.testing.assert_allclose(b.values, a.values, rtol=1e-9)
    import pandas as pd

    pdf = pd.DataFrame({"time": t, "volts": u, "enc": counts})
    c = identify(pdf, columns=cols, resolution=0.5, offset="none")
    np.testing.assert_allclose(c.values, a.values, rtol=1e-9)


def test_bootstrap_agrees_with_the_jacobian():
    t, u, y = experiment(PLANT.sm, seed=6)
    jac = identify(t, u, y)
    boot = identify(t, u, y, bootstrap=30, seed=1)
    assert boot.method.startswith("bootstrap")
    ratio = boot.std / jac.std
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio


def bad_cases():
    n = 2000
    t = np.arange(n) * TS
    u = prbs(n, 50, 1.0)
    y = scipy_response(PLANT.x, u)
    y_nan = y.copy()
    y_nan[17] = np.nan
    t_uneven = t.copy()
    t_uneven[100:] += 0.5 * TS
    return [
        ((t, np.ones(n), y), {}, "u: the input is constant"),
        ((t[:30], u[:30], y[:30]), {}, "too few"),
        ((t, u, y_nan), {}, "y: must be finite.*sample 17"),
        ((t_uneven, u, y), {}, "t: must be evenly sampled"),
        ((t, u[:-1], y), {}, "u, y: must have one value per sample"),
        ((t, u, y), {"structure": "fourth-order"}, "structure: unknown"),
        ((t, u, y), {"n_poles": 3, "n_zeros": 3}, "n_zeros"),
        ((t, u, y), {"offset": "mean"}, "offset"),
        ((t, u, y), {"resolution": -1.0}, "resolution"),
        ((pl.DataFrame({"t": t, "u": u}),), {}, "columns.y: no column 'y'"),
    ]


@pytest.mark.parametrize("args,kw,match", bad_cases())
def test_bad_data_is_refused_by_name(args, kw, match):
    with pytest.raises(IdentificationError, match=match):
        identify(*args, **kw)
    assert issubclass(IdentificationError, ValueError)


def test_the_coupled_procedure_recovers_the_inverted_differential_mode():
    n = 4000
    t = np.arange(n) * TS
    rng = np.random.default_rng(9)

    def measure(y):
        return np.round(y + rng.normal(0.0, 0.5, n))

    ux = prbs(n, 50, 1.0, seed=11)
    um = prbs(n, 50, 1.0, seed=12)
    us = prbs(n, 50, 1.0, seed=13)
    x_exp = {"t": t, "u": ux, "y": measure(scipy_response(PLANT.x, ux))}
    # Master excited, slave free: both carriages move (T_MM and T_MS).
    master = {
        "t": t,
        "u": um,
        "y_m": measure(scipy_response(PLANT.mm, um)),
        "y_s": measure(scipy_response(PLANT.ms, um)),
    }
    slave = {
        "t": t,
        "u": us,
        "y_m": measure(scipy_response(PLANT.sm, us)),
        "y_s": measure(scipy_response(PLANT.ss, us)),
    }
    gi = identify_gantry(x_exp, master, slave)
    for k in KEYS:
        np.testing.assert_allclose(gi.fits[k].values, truth(getattr(PLANT, k)), rtol=0.05)
    true_diff = sum(
        s * g._core.velocity_gain(list(getattr(PLANT, k).num), list(getattr(PLANT, k).den))
        for k, s in (("mm", 1), ("sm", -1), ("ms", -1), ("ss", 1))
    )
    d = gi.differential_velocity_gain()
    assert -139 < d < -119 and true_diff < 0
    assert d == pytest.approx(true_diff, rel=0.05)
    # The identified plant and plants drawn from its uncertainty simulate.
    cfg = g.SimConfig(plant=gi.plant, duration=1.0)
    assert np.isfinite(g.fitness(g.Params.paper("GWO"), ["circle"], cfg))
    plants = gi.sample_plants(3, seed=2)
    assert len(plants) == 3 and len({p.x for p in plants}) == 3
    for p in plants:
        g.SimConfig(plant=p, duration=0.5)


def test_the_command_writes_a_plant_table(tmp_path):
    from gantry_rs.__main__ import main

    t, u, y = experiment(PLANT.ms, seed=7, noise=0.0)
    csv = tmp_path / "ms.csv"
    pl.DataFrame({"time": t, "volts": u, "um": y}).write_csv(csv)
    out = tmp_path / "plant.toml"
    code = main(
        ["identify", str(csv), "--columns", "time,volts,um", "--model", "ms", "--out", str(out)]
    )
    assert code == 0
    cfg = g.SimConfig.from_toml(out.read_text())
    np.testing.assert_allclose(
        cfg.plant.ms.num + cfg.plant.ms.den, PLANT.ms.num + PLANT.ms.den, rtol=1e-6
    )
    assert cfg.plant.x == PLANT.x
    fig = tmp_path / "identified.png"
    assert main(["identify", "--demo", "--noise", "0.5", "--figure", str(fig)]) == 0
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and fig.stat().st_size > 50_000


@pytest.mark.parametrize("key", ["x", "mm", "ms", "ss", "sm"])
def test_frequency_response_matches_scipy(key):
    from gantry_rs.identify import frequency_response

    tf = getattr(PLANT, key)
    w = np.logspace(-1, 4, 50)
    _, h = signal.freqs(tf.num, tf.den, worN=w)
    np.testing.assert_allclose(frequency_response(tf, w), h, rtol=1e-12)


def test_a_controller_tuned_on_the_identified_plant_transfers():
    """Tuned on a noise-free identification, the controller scores on the
    true plant what it scored on the identified one (the plants agree to
    about 1e-12); on plants drawn from a noisy fit's uncertainty its scores
    spread, and the table says by how much."""
    from gantry_rs.identify import demo_identifications, tune_identified

    clean, noisy, _ = demo_identifications(n=2000)
    cfg = g.SimConfig(duration=1.0)
    result, table = tune_identified(
        clean, PLANT, "gwo", samples=3, config=cfg, iterations=4, population=6
    )
    assert table["plant"].to_list() == ["identified", "truth", "sample 0", "sample 1", "sample 2"]
    assert table["fitness"][0] == result.fitness
    assert abs(table["ratio"][1] - 1.0) < 1e-6, table
    assert result.config.plant == clean.plant and result.config.duration == 1.0
    _, spread = tune_identified(
        noisy, PLANT, "gwo", samples=3, config=cfg, iterations=4, population=6
    )
    assert (spread["fitness"] > 0).all() and spread["ratio"][0] == 1.0


@pytest.mark.parametrize("key", KEYS)
def test_the_binary_fits_what_the_python_fit_finds(binary, tmp_path, key):
    """`gantry-tune identify` (the Rust fit) on a CSV of noisy, quantised,
    offset data against `identify` (scipy's Levenberg-Marquardt) on the
    same data: the same optimum to a small fraction of the reported
    uncertainty (measured: at most 1.4e-5 of it over the five models), and
    a [plant.<model>] table that loads as a config."""
    import subprocess

    tf = getattr(PLANT, key)
    t, u, y = experiment(tf, seed=3, start=350.0)
    csv = tmp_path / "exp.csv"
    pl.DataFrame({"time": t, "volts": u, "counts": y}).write_csv(csv)
    out = tmp_path / "plant.toml"
    r = subprocess.run(
        [binary, "identify", str(csv), "--columns", "time,volts,counts", "--model", key]
        + ["--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    py = identify(t, u, y)
    cfg = g.SimConfig.from_toml(out.read_text())
    got = getattr(cfg.plant, key)
    rust = np.array(list(got.num) + list(got.den[1:3]))
    assert got.den[0] == 1.0 and got.den[-1] == 0.0
    assert np.all(np.abs(rust - py.values) <= 0.01 * py.std), (rust, py.values, py.std)
    # The truth lies within the uncertainty the binary prints.
    stds = [float(line.split("+-")[1]) for line in r.stdout.splitlines() if "+-" in line]
    np.testing.assert_allclose(stds, py.std, rtol=0.05)
    assert np.all(np.abs(rust - truth(tf)) <= 4 * np.array(stds))
    assert f"wrote [plant.{key}]" in r.stderr


def test_the_binary_refuses_bad_data_naming_the_problem(binary, tmp_path):
    import subprocess

    tf = PLANT.x
    t, u, y = experiment(tf, seed=1)
    good = tmp_path / "exp.csv"
    pl.DataFrame({"t": t, "u": u, "y": y}).write_csv(good)
    const = tmp_path / "const.csv"
    pl.DataFrame({"t": t, "u": np.ones_like(u), "y": y}).write_csv(const)
    text = tmp_path / "text.csv"
    text.write_text("t,u,y\n0,1,0\n0.001,x,1\n")
    for args, needle in [
        ([str(const)], "u: the input is constant"),
        ([str(text)], 'line 3: column "u"'),
        ([str(good), "--columns", "t,u,pos"], 'no column "pos"'),
        ([str(good), "--structure", "integrator+9"], "structure"),
        ([str(good), "--model", "zz"], "--model"),
        ([str(tmp_path / "none.csv")], "cannot read"),
    ]:
        r = subprocess.run([binary, "identify", *args], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (args, r.stderr)
        assert needle in r.stderr and r.stderr.count("\n") == 1, (args, r.stderr)


SHORT = g.SimConfig(duration=2.0)


def _perturbed(scale):
    """The paper's plant with every model's gain scaled."""
    p = g.Plant()
    return g.Plant(
        **{
            k: g.config.TransferFunction(
                tuple(v * scale for v in getattr(p, k).num), getattr(p, k).den
            )
            for k in KEYS
        }
    )


def test_robust_tuning_on_one_plant_is_tune():
    kw = dict(iterations=4, population=8, seed=3)
    a = g.tune("gwo", config=SHORT, early_abandoning=False, **kw)
    b = g.optim.tune_robust("gwo", [SHORT.plant], config=SHORT, **kw)
    assert b.fitness == a.fitness and b.evaluations == a.evaluations
    np.testing.assert_array_equal(b.best.to_vector(), a.best.to_vector())
    assert b.per_plant.tolist() == [a.fitness]


@pytest.mark.parametrize("aggregate, reduce", [("mean", np.mean), ("worst", np.max)])
def test_robust_tuning_minimises_the_aggregate_over_the_plants(aggregate, reduce):
    plants = [_perturbed(s) for s in (0.8, 1.0, 1.25)]
    r = g.optim.tune_robust(
        "pso", plants, aggregate, config=SHORT, iterations=3, population=6, seed=1
    )
    # The reported fitness is the aggregate of the best's fitness on each
    # plant, each computed independently by gantry_rs.fitness.
    each = [g.fitness(r.best, config=SHORT.replace(plant=p)) for p in plants]
    np.testing.assert_allclose(r.per_plant, each, rtol=1e-12)
    assert r.fitness == pytest.approx(float(reduce(each)), rel=1e-12)
    assert r.aggregate == aggregate and len(set(each)) == 3
    # The history's best is the run's, and it never rises.
    best = r.history["best"].to_numpy()
    assert best[-1] == pytest.approx(r.fitness, rel=1e-12) and np.all(np.diff(best) <= 0)


def test_robust_tuning_refuses_what_it_cannot_do():
    for kw, match in (
        (dict(plants=[]), "^plants"),
        (dict(plants=g.Plant()), "^plants"),
        (dict(plants=[g.Plant(), "x"]), r"^plants\[1\]"),
        (dict(plants=[g.Plant()], aggregate="median"), "^aggregate"),
    ):
        with pytest.raises(g.ConfigError, match=match):
            g.optim.tune_robust("gwo", **kw)


def test_robust_tuning_tunes_kc_and_the_scales_too():
    cfg = SHORT.replace(tune_kc=True, tune_scales=True, sync="cross-coupled")
    plants = [_perturbed(s) for s in (0.9, 1.1)]
    r = g.optim.tune_robust("gwo", plants, "worst", config=cfg, iterations=2, population=5)
    assert len(r.result.x) == cfg.dim == 28
    each = [g.fitness(r.result.x, config=cfg.replace(plant=p)) for p in plants]
    assert r.per_plant.tolist() == each and r.fitness == max(each)


def test_the_binary_updates_a_run_file_in_place(binary, tmp_path):
    """`--out` on an existing run file replaces or adds the model's table and
    keeps everything else, comments included; a file that would not be a
    valid run file is left unchanged."""
    import subprocess

    run = tmp_path / "run.toml"
    run.write_text(
        "# my run\nts = 0.001\n\n[plant.x]\nnum = [1.0]\nden = [1.0, 1.0, 0.0]\n\n"
        '# the optimiser\n[optimizer]\nalgorithm = "gwo"\n'
    )
    for key in ("x", "mm"):
        t, u, y = experiment(getattr(PLANT, key), seed=3, start=350.0)
        csv = tmp_path / f"{key}.csv"
        pl.DataFrame({"t": t, "u": u, "y": y}).write_csv(csv)
        r = subprocess.run(
            [binary, "identify", str(csv), "--model", key, "--out", str(run)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
    text = run.read_text()
    assert text.startswith("# my run\nts = 0.001\n")
    assert '# the optimiser\n[optimizer]\nalgorithm = "gwo"' in text
    assert text.count("[plant.x]") == 1 and text.count("[plant.mm]") == 1
    sim_json, opt_json = g._core.run_config_from_toml(text)
    assert json.loads(opt_json)["algorithm"] == "gwo"
    cfg = g.SimConfig.from_dict(json.loads(sim_json))
    for key in ("x", "mm"):
        fit = identify(*experiment(getattr(PLANT, key), seed=3, start=350.0))
        got = getattr(cfg.plant, key)
        np.testing.assert_allclose(list(got.num) + list(got.den[1:3]), fit.values, rtol=1e-6)
    assert cfg.plant.ss == PLANT.ss  # untouched models keep the default
    bad = tmp_path / "bad.toml"
    bad.write_text('ts = "fast"\n')
    r = subprocess.run(
        [binary, "identify", str(tmp_path / "x.csv"), "--out", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "left unchanged" in r.stderr
    assert bad.read_text() == 'ts = "fast"\n'
    # A file that is not TOML at all: its own line, not the merged text's.
    bad.write_text("not = [toml\n")
    r = subprocess.run(
        [binary, "identify", str(tmp_path / "x.csv"), "--out", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "is not a valid run file" in r.stderr, r.stderr
    assert "line 1" in r.stderr and "line 3" not in r.stderr, r.stderr


def test_both_command_lines_merge_three_models_into_the_default_run_file(binary, tmp_path):
    """`config --print-default > run.toml`, then `identify --out run.toml`
    for x, mm and ms: every table kept (the default file's headers carry
    comments), on the Python command line and on gantry-tune alike, and the
    two files come out the same."""
    import subprocess

    from gantry_rs.__main__ import main

    default = subprocess.run(
        [binary, "config", "--print-default"], capture_output=True, text=True, check=True
    ).stdout
    files = {"python": tmp_path / "py.toml", "binary": tmp_path / "bin.toml"}
    for f in files.values():
        f.write_text(default)
    for key in ("x", "mm", "ms"):
        t, u, y = experiment(getattr(PLANT, key), seed=5, start=350.0)
        csv = tmp_path / f"{key}.csv"
        pl.DataFrame({"t": t, "u": u, "y": y}).write_csv(csv)
        assert main(["identify", str(csv), "--model", key, "--out", str(files["python"])]) == 0
        r = subprocess.run(
            [binary, "identify", str(csv), "--model", key, "--out", str(files["binary"])],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
    text = files["python"].read_text()
    assert text == files["binary"].read_text()
    sim_json, _ = g._core.run_config_from_toml(text)
    cfg = g.SimConfig.from_dict(json.loads(sim_json))
    for key in ("x", "mm", "ms"):
        fit = identify(*experiment(getattr(PLANT, key), seed=5, start=350.0))
        got = getattr(cfg.plant, key)
        np.testing.assert_allclose(list(got.num) + list(got.den[1:3]), fit.values, rtol=1e-6)
        assert text.count(f"[plant.{key}]") == 1
    assert cfg.plant.ss == PLANT.ss
    # Everything outside the three tables is as printed, comments included.
    for line in default.splitlines():
        if line.startswith("#"):
            assert line in text
    # A directory as --out is a one-line error naming the option.
    assert main(["identify", str(tmp_path / "x.csv"), "--out", str(tmp_path)]) == 2


def test_the_shipped_sample_data_is_the_demo_and_fits_from_its_paths(tmp_path):
    """gantry_rs.identify.sample_experiments() are the worked example's
    noisy experiments (the files are what --demo --save writes, so they
    cannot go stale), and identify_gantry takes their paths, giving the
    demo's noisy identification."""
    from gantry_rs.__main__ import main
    from gantry_rs.identify import demo_identifications, identify_gantry, sample_experiments

    shipped = sample_experiments()
    assert main(["identify", "--demo", "--save", str(tmp_path)]) == 0
    for path in shipped:
        assert (tmp_path / path.name).read_bytes() == path.read_bytes(), path.name
    gi = identify_gantry(*shipped, progress=False)
    _, noisy, _ = demo_identifications()
    for k in ("x", "mm", "ms", "ss", "sm"):
        np.testing.assert_array_equal(gi.fits[k].values, noisy.fits[k].values)
    text = gi.summary()
    for name in ("T_X", "T_MM", "T_MS", "T_SS", "T_SM", "differential velocity gain"):
        assert name in text
    assert len(repr(gi)) < 300
    with pytest.raises(IdentificationError, match="master: cannot read .*No such file"):
        identify_gantry(shipped[0], tmp_path / "none.csv", shipped[2], progress=False)


def test_data_with_no_information_is_refused_by_name_on_both_sides(tmp_path):
    """An output that does not vary, is not finite after the resolution, or
    spans more than a fit can square is refused before any fit, by the
    Python fitter and by the command line (it claimed an exact fit, or spun
    for ever), and a strided column is fitted rather than refused."""
    tf = g.config.TransferFunction((1.41e7,), (1.0, 76.1, 144.73, 0.0))
    t = np.arange(2000) * 1e-3
    u = prbs(2000)
    y = g._core.open_loop(list(tf.num), list(tf.den), 1e-3, u)
    cases = [
        (np.zeros_like(y), {}, "does not vary"),
        (np.full_like(y, 3.5), {}, "does not vary"),
        (y * 1e-300, {}, "spans"),
        (y, {"resolution": 1e308}, "not finite after the resolution"),
        (y, {"resolution": 1e-320}, "after the resolution"),
    ]
    for out, kw, what in cases:
        with pytest.raises(IdentificationError, match=f"y: .*{what}"):
            identify(t, u, out, **kw)
        path = tmp_path / "data.csv"
        np.savetxt(path, np.c_[t, u, out], delimiter=",", header="t,u,y", comments="")
        args = [sys.executable, "-m", "gantry_rs", "identify", str(path), "--model", "x"]
        if "resolution" in kw:
            args += ["--resolution", repr(kw["resolution"])]
        r = subprocess.run(args, capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (what, r.returncode, r.stderr)
        assert what in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    d = np.c_[t, u, y]
    fit = identify(d[:, 0], d[:, 1], d[:, 2])
    assert fit.nrmse > 99.99
