"""The fuzzy controller against an independent numpy version of eq. 14-16."""

import numpy as np
import pytest
from gantry_rs import _core

PEAKS = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
SINGLETONS = np.linspace(-1.0, 1.0, 9)

# Table 1 of the paper, transcribed: rows dE = NB..PB, columns e = NB..PB.
TABLE1 = [
    ["NVB", "NB", "NM", "NS", "Z"],
    ["NB", "NM", "NS", "Z", "PS"],
    ["NM", "NS", "Z", "PS", "PM"],
    ["NS", "Z", "PS", "PM", "PB"],
    ["Z", "PS", "PM", "PB", "PVB"],
]


def numpy_flc(e, de, tnorm="min", agg="max"):
    e = np.clip(e, -1, 1)
    de = np.clip(de, -1, 1)
    mu_e = np.maximum(0.0, 1.0 - np.abs(e[:, None] - PEAKS[None, :]) / 0.5)
    mu_d = np.maximum(0.0, 1.0 - np.abs(de[:, None] - PEAKS[None, :]) / 0.5)
    if tnorm == "min":
        w = np.minimum(mu_e[:, :, None], mu_d[:, None, :])
    else:
        w = mu_e[:, :, None] * mu_d[:, None, :]
    out = np.zeros((len(e), 9))
    for i in range(5):
        for j in range(5):
            k = i + j
            out[:, k] = (
                np.maximum(out[:, k], w[:, i, j]) if agg == "max" else out[:, k] + w[:, i, j]
            )
    return (out * SINGLETONS).sum(1) / out.sum(1)


def grid():
    v = np.linspace(-1.3, 1.3, 131)
    e, de = np.meshgrid(v, v)
    return e.ravel(), de.ravel()


@pytest.mark.parametrize("tnorm", ["min", "product"])
@pytest.mark.parametrize("agg", ["max", "sum"])
def test_against_numpy(tnorm, agg):
    e, de = grid()
    ours = _core.fuzzy_eval(e, de, tnorm, agg)
    np.testing.assert_allclose(ours, numpy_flc(e, de, tnorm, agg), rtol=0, atol=1e-15)
    plain = _core.fuzzy_eval(e, de, tnorm, agg, True)
    np.testing.assert_array_equal(ours, plain)  # fast path bit-identical


def test_product_sum_is_exactly_linear():
    e, de = grid()
    ours = _core.fuzzy_eval(e, de, "product", "sum")
    np.testing.assert_allclose(ours, (np.clip(e, -1, 1) + np.clip(de, -1, 1)) / 2, atol=1e-15)


def test_fast_path_bit_identical_random():
    rng = np.random.default_rng(9)
    e = rng.uniform(-1.2, 1.2, 200_000)
    de = rng.uniform(-1.2, 1.2, 200_000)
    for tn in ("min", "product"):
        for ag in ("max", "sum"):
            np.testing.assert_array_equal(
                _core.fuzzy_eval(e, de, tn, ag), _core.fuzzy_eval(e, de, tn, ag, True)
            )


def test_table1_reproduced():
    rules = _core.rule_table()  # rules[i_e, j_de]
    labels = _core.OUTPUT_LABELS
    for j_de, row in enumerate(TABLE1):
        for i_e, label in enumerate(row):
            assert labels[rules[i_e, j_de]] == label
    # At set peaks the output is exactly the rule's singleton.
    e, de = np.meshgrid(PEAKS, PEAKS)
    out = _core.fuzzy_eval(e.ravel(), de.ravel()).reshape(5, 5)
    for j_de, row in enumerate(TABLE1):
        for i_e, label in enumerate(row):
            assert out[j_de, i_e] == SINGLETONS[labels.index(label)]


def test_bad_settings():
    with pytest.raises(ValueError, match="t_norm"):
        _core.fuzzy_eval(np.zeros(2), np.zeros(2), "lukasiewicz")
    with pytest.raises(ValueError, match="de"):
        _core.fuzzy_eval(np.zeros(2), np.zeros(3))
