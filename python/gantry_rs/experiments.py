"""The paper's machine experiments (its Table 6, section 5.4) as a held-out
test of the simulator with the realism options (docs/realism.md).

The paper ran its four published gain sets on the real gantry. Under the
conventions recovered from its Tables 4 and 5 (``SimConfig.preset("paper")``)
those gains are simulated here with the encoders' 1 um quantisation fixed,
and the realism amplitudes the paper does not give (measurement noise, the
cogging force, Coulomb friction, a one-sample computation delay) are fitted to Table 6's ATE
and TESD on two contours; the other two are reported as held out, with the
ranking of the four gain sets against the machine's (GWO best and IWO worst
on average, though IWO was best in the paper's simulation).

``python -m gantry_rs calibrate-paper --experiments`` runs it.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import polars as pl

from . import _core
from .config import Realism, SimConfig
from .contours import contour
from .paper import TABLE6

__all__ = ["ExperimentFit", "fit_experiments", "simulate_experiments", "TRAIN", "HELD_OUT"]

#: The contours fitted and the contours held out (as the Table 5 calibration).
TRAIN: Tuple[str, ...] = ("circle", "star")
HELD_OUT: Tuple[str, ...] = ("heart", "bow")
ALGORITHMS: Tuple[str, ...] = ("PSO", "IWO", "BBO", "GWO")
#: The encoders' resolution (um), the paper's section 5: fixed, not fitted.
ENCODER_UM = 1.0
#: The fitted amplitudes' boxes, in decades: noise std (um), cogging and
#: friction (V).
NOISE_DECADES = (-2.0, 1.0)
COGGING_DECADES = (-3.0, 0.0)
FRICTION_DECADES = (-3.0, 0.0)
_NAMES = list(_core.METRIC_NAMES)


def _realism(noise: float, cogging: float, friction: float, delay: int) -> Realism:
    return Realism(
        encoder_resolution=ENCODER_UM,
        noise_std=noise,
        delay=delay,
        cogging=(cogging, cogging, cogging),
        friction=(friction, friction, friction),
    )


def _rows_and_base(config: Optional[SimConfig]) -> Tuple[np.ndarray, SimConfig]:
    """The four published gain sets read as the preset reads them, and the
    conventions they run under."""
    from .calibration import paper_case, read_table4, table4_reading

    if config is None:
        rows = [paper_case(a)[0].to_vector()[:18] for a in ALGORITHMS]
        base = paper_case("GWO")[1]
    else:
        from .params import Params

        reading = table4_reading(config)
        rows = [read_table4(Params.paper(a), reading).to_vector()[:18] for a in ALGORITHMS]
        base = config
    return np.ascontiguousarray(np.stack(rows)), base


def simulate_experiments(
    realism: Realism,
    contours: Sequence[str] = TRAIN + HELD_OUT,
    config: Optional[SimConfig] = None,
) -> np.ndarray:
    """ATE and TESD (um) of the four published gain sets on each contour
    under ``config`` (default: the paper preset) with ``realism``: an array
    (algorithms PSO, IWO, BBO, GWO; contours; 2)."""
    rows, base = _rows_and_base(config)
    cfg = base.replace(realism=realism)
    handles = [contour(c, cfg.contour_variant)._curve for c in contours]
    m = _core.metrics_batch(rows, handles, cfg._sim)  # type: ignore[attr-defined]
    return np.stack([m[..., _NAMES.index("ate")], m[..., _NAMES.index("tesd")]], axis=-1)


def _machine(contours: Sequence[str]) -> np.ndarray:
    return np.array([[TABLE6[c][a][:2] for c in contours] for a in ALGORITHMS])


def _error(sim: np.ndarray, machine: np.ndarray) -> float:
    """RMS of the natural-log ratios simulated / machine over the cells (a
    diverged or non-finite cell counts as a factor of 1e6)."""
    s = np.where(np.isfinite(sim) & (sim > 0), sim, 1e6 * machine)
    return float(np.sqrt(np.mean(np.log(s / machine) ** 2)))


def _ranking(ate: np.ndarray) -> Tuple[str, ...]:
    """Gain sets from the lowest average ATE over the contours to the highest."""
    return tuple(ALGORITHMS[i] for i in np.argsort(ate.mean(axis=1), kind="stable"))


@dataclass(frozen=True)
class ExperimentFit:
    """The realism fitted to Table 6 and what it predicts.

    Attributes
    ----------
    realism : Realism
        The fitted options (encoder 1 um fixed; noise, and cogging and
        friction the same on all three motors, delay fitted).
    cells : polars.DataFrame
        algorithm, contour, split ("train" | "held-out"), metric ("ate" |
        "tesd"), simulated, machine, ratio; for the fit and for the ideal loop
        (``loop`` "realism" | "ideal").
    train_factor, held_out_factor : float
        The typical factor (exp of the RMS log ratio) by which a simulated
        ATE or TESD misses Table 6, on the fitted and the held-out contours.
    ideal_train_factor, ideal_held_out_factor : float
        The same for the ideal loop (every realism option off).
    ranking, ideal_ranking, machine_ranking : tuple of str
        The gain sets from the lowest average ATE over the four contours to
        the highest: simulated with the fit, simulated ideal, on the machine.
    evaluations : int
        Realism settings simulated by the fit.
    """

    realism: Realism
    cells: pl.DataFrame
    train_factor: float
    held_out_factor: float
    ideal_train_factor: float
    ideal_held_out_factor: float
    ranking: Tuple[str, ...]
    ideal_ranking: Tuple[str, ...]
    machine_ranking: Tuple[str, ...]
    evaluations: int

    @property
    def ranking_matches(self) -> bool:
        """Whether the fitted simulation ranks the four gain sets as the
        machine did."""
        return self.ranking == self.machine_ranking

    def summary(self) -> str:
        r = self.realism
        best, worst = self.machine_ranking[0], self.machine_ranking[-1]
        lines = [
            f"fitted realism: encoder {r.encoder_resolution:g} um (fixed), noise "
            f"{r.noise_std:.3g} um, cogging {r.cogging[0]:.3g} V (each motor, pitch "
            f"{r.cogging_pitch / 1000:g} mm), friction {r.friction[0]:.3g} V, delay "
            f"{r.delay} sample(s)",
            f"typical factor to Table 6 (ATE, TESD): train {self.train_factor:.2f}, held out "
            f"{self.held_out_factor:.2f} (ideal loop: {self.ideal_train_factor:.2f}, "
            f"{self.ideal_held_out_factor:.2f})",
            f"ranking by average ATE: machine {' < '.join(self.machine_ranking)}; "
            f"simulated with the fit {' < '.join(self.ranking)}; ideal "
            f"{' < '.join(self.ideal_ranking)}",
            f"the fit {'reproduces' if self.ranking_matches else 'does not reproduce'} the "
            f"machine's ranking ({best} best, {worst} worst: "
            f"{best} is {self.ranking.index(best) + 1} and {worst} is "
            f"{self.ranking.index(worst) + 1} of 4 simulated)",
        ]
        return "\n".join(lines)


def _cells_frame(
    sim: np.ndarray, contours: Sequence[str], loop: str, train: Sequence[str]
) -> List[Dict[str, Any]]:
    machine = _machine(contours)
    rows = []
    for i, a in enumerate(ALGORITHMS):
        for j, c in enumerate(contours):
            for k, metric in enumerate(("ate", "tesd")):
                rows.append(
                    {
                        "loop": loop,
                        "algorithm": a,
                        "contour": c,
                        "split": "train" if c in train else "held-out",
                        "metric": metric,
                        "simulated": float(sim[i, j, k]),
                        "machine": float(machine[i, j, k]),
                        "ratio": float(sim[i, j, k] / machine[i, j, k]),
                    }
                )
    return rows


def fit_experiments(
    config: Optional[SimConfig] = None,
    train: Sequence[str] = TRAIN,
    budget: int = 90,
    seed: int = 0,
    delays: Sequence[int] = (0, 1),
    progress: Union[bool, Any] = False,
) -> ExperimentFit:
    """Fit the realism amplitudes to Table 6 on ``train`` and report the
    other contours as held out.

    For each delay in ``delays`` the noise std, the cogging amplitude and
    the Coulomb friction (log10, over ``NOISE_DECADES``, ``COGGING_DECADES``
    and ``FRICTION_DECADES``) are fitted by
    CMA-ES with ``budget`` settings, minimising the RMS log ratio of the
    simulated ATE and TESD to Table 6's over the train contours' cells; the
    best delay's fit is kept. ``config``: the conventions (default: the
    paper preset, with the gains read its way).
    """
    from .optim import optimize

    train = tuple(train)
    held = tuple(c for c in ("circle", "heart", "star", "bow") if c not in train)
    if not train or not set(train) <= set(TABLE6) - {"average"}:
        raise ValueError(f"train: need some of circle, heart, star, bow, got {train!r}")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 6:
        raise ValueError(f"budget: need a whole number >= 6, got {budget!r}")
    target = _machine(train)
    count = [0]

    def objective(delay: int):
        def fn(pop: np.ndarray) -> np.ndarray:
            out = []
            for z in pop:
                r = _realism(10.0 ** z[0], 10.0 ** z[1], 10.0 ** z[2], delay)
                out.append(_error(simulate_experiments(r, train, config), target))
                count[0] += 1
                if progress:
                    print(
                        f"\rexperiments fit: {count[0]} settings",
                        end="",
                        flush=True,
                        file=sys.stderr,
                    )
            return np.array(out)

        return fn

    best: Optional[Tuple[float, Realism]] = None
    for d in delays:
        res = optimize(
            objective(int(d)),
            [NOISE_DECADES, COGGING_DECADES, FRICTION_DECADES],
            "cmaes",
            max_evaluations=budget,
            seed=seed,
        )
        z = np.asarray(res.x)
        if best is None or res.fun < best[0]:
            best = (float(res.fun), _realism(10.0 ** z[0], 10.0 ** z[1], 10.0 ** z[2], int(d)))
    if progress:
        print(file=sys.stderr)
    assert best is not None
    realism = best[1]
    every = train + held
    fitted = simulate_experiments(realism, every, config)
    ideal = simulate_experiments(Realism(), every, config)
    nt = len(train)
    machine = _machine(every)
    cells = pl.DataFrame(
        _cells_frame(fitted, every, "realism", train) + _cells_frame(ideal, every, "ideal", train)
    )
    return ExperimentFit(
        realism=realism,
        cells=cells,
        train_factor=math.exp(_error(fitted[:, :nt], machine[:, :nt])),
        held_out_factor=math.exp(_error(fitted[:, nt:], machine[:, nt:])),
        ideal_train_factor=math.exp(_error(ideal[:, :nt], machine[:, :nt])),
        ideal_held_out_factor=math.exp(_error(ideal[:, nt:], machine[:, nt:])),
        ranking=_ranking(fitted[..., 0]),
        ideal_ranking=_ranking(ideal[..., 0]),
        machine_ranking=_ranking(machine[..., 0]),
        evaluations=count[0],
    )
