"""Reference contours: NURBS curves, the paper's four shapes (Table 2).

Two variants of each paper contour exist: ``"corrected"`` (the default,
misprints of Table 2 fixed) and ``"published"`` (verbatim wherever the printed
data form a valid NURBS). docs/conventions.md lists every fix.
"""

from __future__ import annotations

from functools import cache
from typing import Any, Optional, Sequence, Tuple, Union

import numpy as np

from . import _core
from ._core import CONTOUR_NAMES, ContourError

__all__ = [
    "Nurbs",
    "CONTOUR_NAMES",
    "contour",
    "corrected",
    "published",
    "circle",
    "heart",
    "bow",
    "star",
]


class Nurbs:
    """A planar NURBS curve, clamped, on the parameter domain ``[knots[0], knots[-1]]``.

    Parameters
    ----------
    degree : int
        Polynomial degree d (1 to 7).
    points : array-like, shape (n, 2)
        Control points (um).
    knots : array-like, length n + d + 1
        Non-decreasing, clamped (first and last d+1 knots equal).
    weights : array-like, length n, optional
        Positive weights; all ones (a B-spline) when omitted.
    name : str, optional

    Invalid input raises :class:`ContourError` naming the field. The curve
    is validated and built once, in the Rust core; the arrays are read-only.
    """

    def __init__(
        self,
        degree: int,
        points: Any,
        knots: Any,
        weights: Optional[Any] = None,
        name: str = "custom",
    ) -> None:
        if isinstance(degree, bool) or not isinstance(degree, (int, np.integer)):
            raise ContourError(f"degree: must be an integer, got {degree!r}")
        pts = _array(points, "points")
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise ContourError(f"points: expected shape (n, 2), got {pts.shape}")
        kn = _array(knots, "knots")
        if kn.ndim != 1:
            raise ContourError(f"knots: expected a 1-D sequence, got shape {kn.shape}")
        w = np.ones(len(pts)) if weights is None else _array(weights, "weights")
        if w.ndim != 1:
            raise ContourError(f"weights: expected a 1-D sequence, got shape {w.shape}")
        if degree < 0:
            raise ContourError(f"degree: must be >= 1, got {degree}")
        self.degree = int(degree)
        self.points = pts
        self.knots = kn
        self.weights = w
        self.name = name
        for a in (self.points, self.knots, self.weights):
            a.setflags(write=False)
        self._curve = _core.Curve(self.degree, pts.tolist(), kn.tolist(), w.tolist())

    @classmethod
    def _of(cls, curve: _core.Curve, degree: int, p: Any, k: Any, w: Any, name: str) -> Nurbs:
        """A Nurbs around an already validated core curve."""
        self = cls.__new__(cls)
        self.degree = degree
        self.points, self.knots, self.weights = (np.array(a, dtype=float) for a in (p, k, w))
        for a in (self.points, self.knots, self.weights):
            a.setflags(write=False)
        self.name = name
        self._curve = curve
        return self

    @property
    def domain(self) -> Tuple[float, float]:
        return float(self.knots[0]), float(self.knots[-1])

    def evaluate(self, u: Union[float, Sequence[float], np.ndarray]) -> np.ndarray:
        """Curve points at ``u``: shape (m, 2) for an array, (2,) for a scalar."""
        scalar = np.ndim(u) == 0
        d = self.derivatives(u, 0)
        return d[0, 0] if scalar else d[:, 0]

    def derivatives(
        self, u: Union[float, Sequence[float], np.ndarray], order: int = 2
    ) -> np.ndarray:
        """Point and derivatives with respect to ``u`` up to ``order`` (0-2).

        Returns shape (m, order + 1, 2): ``[:, 0]`` points, ``[:, 1]`` C'(u),
        ``[:, 2]`` C''(u).
        """
        uu = np.atleast_1d(np.asarray(u, dtype=float)).ravel()
        flat = self._curve.evaluate(np.ascontiguousarray(uu), int(order))
        return flat.reshape(len(uu), order + 1, 2)

    def project(self, points: Any) -> Tuple[np.ndarray, np.ndarray]:
        """Nearest curve point of each row of ``points`` (m, 2): (distance, u)."""
        q = np.ascontiguousarray(np.atleast_2d(np.asarray(points, dtype=float)))
        return self._curve.project(q)

    def arc_length(self) -> float:
        """Total arc length (um), Gauss-Legendre quadrature per knot span."""
        return float(_core.reference(self._curve)[4])

    def __repr__(self) -> str:
        return f"Nurbs(name={self.name!r}, degree={self.degree}, points={len(self.points)})"


def _array(v: Any, name: str) -> np.ndarray:
    try:
        a = np.array(v, dtype=float)
    except (TypeError, ValueError):
        raise ContourError(f"{name}: must be numeric, got {v!r}") from None
    return a


def contour(name: str, variant: str = "corrected") -> Nurbs:
    """A paper contour by name: 'circle', 'heart', 'bow' or 'star' (any
    case: 'Star' is the star)."""
    if not isinstance(name, str):
        raise ContourError(f"contour: expected a name or Nurbs, got {name!r}")
    key = name.strip().lower()
    if key not in CONTOUR_NAMES:
        raise ContourError(
            f"contour: unknown contour {name!r}; valid names are {', '.join(CONTOUR_NAMES)}"
        )
    name = key
    # One core curve per paper contour: runs on it share their sampled
    # reference (each simulator keeps it per curve).
    curve, (d, p, k, w) = _paper_curve(name, variant)
    return Nurbs._of(curve, d, p, k, w, name)


@cache
def _paper_curve(name: str, variant: str) -> Tuple[_core.Curve, Tuple[int, list, list, list]]:
    definition = _core.contour_definition(name, variant)
    return _core.Curve(*definition), definition


def corrected(name: str) -> Nurbs:
    return contour(name, "corrected")


def published(name: str) -> Nurbs:
    return contour(name, "published")


def circle(variant: str = "corrected") -> Nurbs:
    return contour("circle", variant)


def heart(variant: str = "corrected") -> Nurbs:
    return contour("heart", variant)


def bow(variant: str = "corrected") -> Nurbs:
    return contour("bow", variant)


def star(variant: str = "corrected") -> Nurbs:
    return contour("star", variant)
