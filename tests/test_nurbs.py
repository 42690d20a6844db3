"""NURBS evaluation against geomdl, closed forms, validation and projection."""

import math

import gantry_rs as g
import numpy as np
import pytest
from gantry_rs import ContourError, contours
from gantry_rs.contours import Nurbs
from geomdl import NURBS
from hypothesis import given, settings
from hypothesis import strategies as st


def geomdl_curve(c: Nurbs) -> NURBS.Curve:
    crv = NURBS.Curve()
    crv.degree = c.degree
    crv.ctrlpts = c.points.tolist()
    crv.weights = c.weights.tolist()
    crv.knotvector = c.knots.tolist()
    return crv


@pytest.mark.parametrize("name", g.CONTOUR_NAMES)
@pytest.mark.parametrize("variant", ["corrected", "published"])
def test_paper_contours_match_geomdl(name, variant):
    c = contours.contour(name, variant)
    ref = geomdl_curve(c)
    u = np.linspace(0.0, 1.0, 1000)
    ours = c.evaluate(u)
    theirs = np.array(ref.evaluate_list(u.tolist()))
    scale = np.abs(c.points).max()
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("name", g.CONTOUR_NAMES)
def test_derivatives_match_geomdl(name):
    c = contours.contour(name)
    ref = geomdl_curve(c)
    # Stay off the knots: derivatives are one-sided there.
    knots = set(c.knots.tolist())
    us = [u for u in np.linspace(0.003, 0.997, 97) if all(abs(u - k) > 1e-6 for k in knots)]
    ours = c.derivatives(us, 2)
    for i, u in enumerate(us):
        d = np.array(ref.derivatives(u, order=2))
        for k in range(3):
            scale = max(1.0, np.abs(d[k]).max())
            np.testing.assert_allclose(ours[i, k], d[k], rtol=0, atol=1e-8 * scale)


def test_circle_radius_is_25000_everywhere():
    c = contours.circle()
    p = c.evaluate(np.linspace(0, 1, 10_001))
    r = np.hypot(p[:, 0] + 25_000.0, p[:, 1])
    np.testing.assert_allclose(r, 25_000.0, rtol=1e-12)
    assert math.isclose(c.arc_length(), 2 * math.pi * 25_000.0, rel_tol=1e-10)


def test_table2_fixes():
    bow_pub = contours.published("bow")
    bow_cor = contours.corrected("bow")
    assert bow_pub.points[2].tolist() == [-15_000.0, 1.5]
    assert bow_pub.points[5].tolist() == [15_000.0, 150_000.0]
    assert bow_cor.points[2].tolist() == [-15_000.0, 15_000.0]
    assert bow_cor.points[5].tolist() == [15_000.0, 15_000.0]
    star_pub = contours.published("star")
    star_cor = contours.corrected("star")
    assert star_pub.points[1].tolist() == [-2_500.0, -30_000.0]
    assert star_cor.points[1].tolist() == [-2_500.0, 30_000.0]
    assert star_cor.points[4].tolist() == [-10_000.0, 10_000.0]
    assert len(star_cor.weights) == 13 and (star_cor.weights == 1).all()
    heart = contours.heart()
    assert len(heart.weights) == 7 and (heart.weights == 1).all()


def test_invalid_curves_rejected_with_field_names():
    c = contours.circle()
    with pytest.raises(ContourError, match="weights"):
        Nurbs(2, c.points, c.knots, c.weights[:-1])
    with pytest.raises(ContourError, match="weights"):
        Nurbs(2, c.points, c.knots, np.where(np.arange(7) == 3, -1.0, c.weights))
    with pytest.raises(ContourError, match="knots"):
        Nurbs(2, c.points, c.knots[:-1], c.weights)
    bad = c.knots.copy()
    bad[4], bad[5] = 0.6, 0.4
    with pytest.raises(ContourError, match="non-decreasing"):
        Nurbs(2, c.points, bad, c.weights)
    unclamped = np.array([0, 0, 0.1, 0.25, 0.5, 0.5, 0.75, 1, 1, 1.0])
    with pytest.raises(ContourError, match="clamped"):
        Nurbs(2, c.points, unclamped, c.weights)
    with pytest.raises(ContourError, match="points"):
        Nurbs(2, [[0, 0], [1, 1]], [0, 0, 0, 1, 1], [1, 1])
    with pytest.raises(ContourError, match="points"):
        Nurbs(2, np.zeros((7, 3)), c.knots, c.weights)
    pts = c.points.copy()
    pts[2, 0] = np.nan
    with pytest.raises(ContourError, match="finite"):
        Nurbs(2, pts, c.knots, c.weights)
    with pytest.raises(ContourError, match="degree"):
        Nurbs(0, c.points, c.knots, c.weights)
    with pytest.raises(ContourError, match="unknown contour"):
        contours.contour("square")
    with pytest.raises(ContourError, match="variant"):
        contours.contour("star", "draft")
    with pytest.raises(ContourError, match="domain"):
        c.evaluate([1.5])
    assert issubclass(ContourError, ValueError)


def test_projection_matches_dense_sampling():
    rng = np.random.default_rng(3)
    for name in g.CONTOUR_NAMES:
        c = contours.contour(name)
        dense = c.evaluate(np.linspace(0, 1, 200_001))
        lo, hi = dense.min(axis=0) - 2000, dense.max(axis=0) + 2000
        q = rng.uniform(lo, hi, size=(200, 2))
        d, u = c.project(q)
        brute = np.sqrt(((q[:, None, :] - dense[None, ::4, :]) ** 2).sum(-1)).min(axis=1)
        # The projection is a true minimum: never above the dense sampling
        # (beyond its own resolution), and its point is at the stated distance.
        assert (d <= brute + 1e-6).all(), name
        assert (d >= brute - 20.0).all(), name
        np.testing.assert_allclose(np.hypot(*(c.evaluate(u) - q).T), d, atol=1e-6)


@st.composite
def random_curve(draw):
    d = draw(st.integers(1, 4))
    n = draw(st.integers(d + 1, d + 8))
    pts = draw(
        st.lists(st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4)), min_size=n, max_size=n)
    )
    w = draw(st.lists(st.floats(0.2, 5.0), min_size=n, max_size=n))
    inner = sorted(draw(st.lists(st.floats(0.05, 0.95), min_size=n - d - 1, max_size=n - d - 1)))
    knots = [0.0] * (d + 1) + inner + [1.0] * (d + 1)
    return d, pts, knots, w


def _distinct_enough(knots, d):
    # Interior multiplicity above d is rejected by design; skip those draws.
    inner = knots[d + 1 : len(knots) - d - 1]
    return all(inner.count(k) <= d for k in inner)


@settings(max_examples=60, deadline=None)
@given(random_curve(), st.lists(st.floats(0.0, 1.0), min_size=1, max_size=20))
def test_random_curves_match_geomdl(curve, us):
    d, pts, knots, w = curve
    if not _distinct_enough(knots, d):
        with pytest.raises(ContourError):
            Nurbs(d, pts, knots, w)
        return
    c = Nurbs(d, pts, knots, w)
    ref = geomdl_curve(c)
    ours = c.evaluate(us)
    theirs = np.array(ref.evaluate_list(list(us)))
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9 * 1e4)
    # Convex hull property of positive weights: inside the control box.
    assert (ours >= np.min(pts, axis=0) - 1e-6).all()
    assert (ours <= np.max(pts, axis=0) + 1e-6).all()
