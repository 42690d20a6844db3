"""SimConfig: defaults, TOML round trip, validation messages."""

import math

import gantry_rs as g
import pytest
from gantry_rs import ConfigError, SimConfig


def test_spec_defaults():
    c = SimConfig()
    assert c.ts == 1e-3 and c.duration == 10.0 and c.time_law == "min-jerk-arc"
    assert c.u_max == 10.0 and c.abort_error == 225_000.0
    assert c.sync == "parallel" and c.kc == -5.0 and c.kc_bounds == (-10.0, 10.0)
    assert c.integral_mode == "paper" and c.contour_variant == "corrected"
    assert (c.oustaloup.wb, c.oustaloup.wh, c.oustaloup.n, c.oustaloup.method) == (
        1e-3,
        1e2,
        3,
        "tustin",
    )
    assert (c.fuzzy.t_norm, c.fuzzy.aggregation) == ("min", "max")
    assert (c.axes.x.e_scale, c.axes.x.de_scale, c.axes.x.u_scale) == (200, 6000, 10)
    for a in (c.axes.ym, c.axes.ys):
        assert (a.e_scale, a.de_scale, a.u_scale) == (1300, 130_000, 10)
    assert c.plant.x.num == (1.41e7,) and c.plant.x.den == (1.0, 76.1, 144.73, 0.0)


def test_toml_round_trip():
    c = SimConfig(ts=5e-4, sync="cross-coupled", oustaloup={"n": 4}, axes={"x": {"e_scale": 150}})
    text = c.to_toml()
    back = SimConfig.from_toml(text)
    assert back == c
    assert back.to_toml() == text
    assert SimConfig.from_toml(SimConfig().to_toml()) == SimConfig()


def test_partial_toml_fills_defaults():
    c = SimConfig.from_toml('ts = 0.002\n[axes.ym]\ne_scale = 900\n[fuzzy]\nt_norm = "product"\n')
    assert c.ts == 0.002 and c.axes.ym.e_scale == 900 and c.axes.ym.de_scale == 130_000
    assert c.axes.ys.e_scale == 1300 and c.fuzzy.t_norm == "product"
    assert c.duration == 10.0


@pytest.mark.parametrize(
    "text,field",
    [
        ("tss = 1e-3", "tss"),
        ("[oustaloup]\nwhh = 3.0", "whh"),
        ("[axes.x]\nscale = 3.0", "scale"),
        ('ts = "fast"', "ts"),
        ("ts = 0.0", "ts"),
        ("ts = -1e-3", "ts"),
        ("duration = 0", "duration"),
        ("ts = 0.05", "oustaloup.wh"),
        ('sync = "mirror"', "sync"),
        ("[axes.ys]\nu_scale = -1", "axes.ys.u_scale"),
        ("kc_bounds = [3, 1]", "kc_bounds"),
        ("ts = [", "TOML"),
    ],
)
def test_bad_toml_names_the_field(text, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.").replace("[", r"\[")):
        SimConfig.from_toml(text)


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"ts": 0.0}, "ts"),
        ({"ts": math.nan}, "ts"),
        ({"duration": -5.0}, "duration"),
        ({"oustaloup": {"wh": math.pi / 1e-3}}, "oustaloup.wh"),
        ({"oustaloup": {"nn": 3}}, "oustaloup"),
        ({"time_law": "trapezoid"}, "time_law"),
        ({"u_max": math.inf}, "u_max"),
        ({"axes": {"x": {"e_scale": 0}}}, "axes.x.e_scale"),
        ({"fuzzy": {"t_norm": "max"}}, "fuzzy.t_norm"),
    ],
)
def test_bad_fields_raise(kw, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        SimConfig(**kw)


def test_frozen_and_replace():
    c = SimConfig()
    with pytest.raises(AttributeError):
        c.ts = 2e-3  # type: ignore[misc]
    d = c.replace(duration=5.0)
    assert d.duration == 5.0 and c.duration == 10.0
    with pytest.raises(ConfigError, match="duration"):
        c.replace(duration=0.0)
    with pytest.raises(ConfigError, match="unknown field"):
        SimConfig.from_dict({"tss": 1.0})
    assert issubclass(ConfigError, g.GantryError) and issubclass(ConfigError, ValueError)


@pytest.mark.parametrize(
    "name", ["GantryError", "ConfigError", "ContourError", "ParamsError", "PlantError"]
)
def test_errors_survive_pickling(name):
    """A run's error crosses from a worker process to the study's by pickle:
    the class must be importable by its module path and keep its message."""
    import pickle

    cls = getattr(g, name)
    assert cls.__module__ == "gantry_rs._core"
    e = pickle.loads(pickle.dumps(cls("duration: must be > 0, got 0.0")))
    assert type(e) is cls and str(e) == "duration: must be > 0, got 0.0"


def test_controller_law_is_a_config_field():
    c = SimConfig()
    assert c.controller == "fofpid"
    assert 'controller = "fofpid"' in c.to_toml()
    assert SimConfig.from_toml(c.to_toml()) == c
    with pytest.raises(ConfigError, match="controller.*fuzzy-pid"):
        SimConfig(controller="pd")
    pid = SimConfig(controller="pid")
    assert SimConfig.from_toml(pid.to_toml()) == pid and pid.dim == 12


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"axes": {"x": {"scale": 1.0}}}, "axes.x.scale"),
        ({"axes": {"z": {"e_scale": 1.0}}}, "axes.z"),
        ({"oustaloup": {"nn": 3}}, "oustaloup"),
    ],
)
def test_typos_in_nested_settings_name_the_field(kw, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        SimConfig(**kw)


@pytest.mark.parametrize(
    "make,words",
    [
        (lambda: SimConfig(duraton=1.0), ["SimConfig", "'duraton'", "'duration'"]),
        (lambda: SimConfig().replace(kcc=0.5), ["'kcc'", "'kc'"]),
        (lambda: g.config.Objective(kind="itae", du_wieght=1.0), ["Objective", "'du_weight'"]),
        (lambda: SimConfig(zzz=1), ["'zzz'", "fields: ts, duration"]),
    ],
)
def test_a_misspelt_keyword_is_named_with_the_nearest_field(make, words):
    with pytest.raises(TypeError) as e:
        make()
    for w in words:
        assert w in str(e.value), str(e.value)
    assert "did you mean" in str(e.value) or "zzz" in str(e.value)
