"""The report's figures, drawn from data handed in (no simulation here):
the contours (Figure 8 analog), learning curves (Figure 9), and one run's
tracking errors, path and motor voltages (Figures 10-17, with the voltages
the paper does not show)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Dict, Sequence, Tuple

import numpy as np

from ..contours import contour
from ..results import SimResult, verdict
from ..study import RunResult
from .tables import display_name

#: Titles at the axes' top edge (plus the usual pad), where matplotlib puts
#: them anyway when no tick labels sit on top: given explicitly, the title
#: is not re-positioned on every draw, which measures every tick label
#: (about a tenth of a tracking figure's time).
_TOP = {"y": 1.0}

#: The three motors' colours in the voltage panels: X, master, slave.
COLOURS = ("C2", "C0", "C1")


def save_png(fig: Any, path: Any, dpi: int) -> None:
    """``fig`` as a PNG at ``path``, whole or not at all (the package's one
    atomic writer)."""
    import io

    from .. import _core

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    _core.write_atomic(path, buf.getvalue())


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _pyplot():
    """pyplot with the backend the user's session chose (a script's
    default, Jupyter's inline), for the figures a user gets back."""
    import matplotlib.pyplot as plt

    return plt


def decimate(t: np.ndarray, y: np.ndarray, columns: int) -> Tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` thinned to what ``columns`` pixel columns show: in each of
    ``columns`` equal runs of samples, its least and greatest value, in time
    order (the envelope a line of every sample draws, so the look is kept;
    a chattering signal still fills its band). Short lines are returned as
    they are."""
    n = len(t)
    if columns < 1 or n <= 4 * columns:
        return t, y
    k = n // columns
    m = k * columns
    blocks = y[:m].reshape(columns, k)
    lo = np.argmin(blocks, axis=1)
    hi = np.argmax(blocks, axis=1)
    base = np.arange(columns) * k
    idx = np.empty(2 * columns, dtype=np.int64)
    idx[0::2] = base + np.minimum(lo, hi)
    idx[1::2] = base + np.maximum(lo, hi)
    idx = np.concatenate([idx, np.arange(m, n)])
    return t[idx], y[idx]


def fig_contours(path: Path, variant: str) -> None:
    """Figure 8 analog: the four reference contours and their control points."""
    plt = _plt()
    fig, axs = plt.subplots(2, 2, figsize=(9, 8))
    for ax, name in zip(axs.ravel(), ("star", "bow", "circle", "heart")):
        c = contour(name, variant)
        p = c.evaluate(np.linspace(0, 1, 2001))
        ax.plot(p[:, 0], p[:, 1], "b-", lw=1.5, label="NURBS")
        ax.plot(
            c.points[:, 0], c.points[:, 1], "o--", color="0.5", ms=4, lw=0.8, label="control points"
        )
        ax.set_title(name, **_TOP)
        ax.set_aspect("equal", adjustable="datalim")
        from matplotlib.ticker import MaxNLocator

        # Five-digit um labels overlap at the default tick density.
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.set_xlabel("x (µm)")
        ax.set_ylabel("y (µm)")
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=8)
    fig.suptitle(f"Reference contours ({variant} Table 2)")
    # Fixed margins (about what tight_layout chose for either variant):
    # tight_layout draws the figure an extra time to measure it, half the
    # figure's time.
    fig.subplots_adjust(left=0.11, right=0.975, bottom=0.075, top=0.915, wspace=0.33, hspace=0.27)
    save_png(fig, path, 90)
    plt.close(fig)


def fig_learning(
    path: Path,
    results: Sequence[RunResult],
    budget: int,
    ylabel: str = "best fitness: mean ITAE (µm·s²)",
) -> None:
    """Figure 9 analog: best fitness vs evaluations, log y; with several
    seeds the median and the inter-quartile band over them."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    for alg in dict.fromkeys(r.algorithm for r in results):
        runs = [r for r in results if r.algorithm == alg]
        # From the first evaluation count at which every run has a value.
        grid = np.linspace(max(r.history["evaluations"][0] for r in runs), budget, 300)
        curves = []
        for r in runs:
            ev = np.asarray(r.history["evaluations"], dtype=float)
            best = np.asarray(r.history["best"], dtype=float)
            idx = np.searchsorted(ev, grid, side="right") - 1
            curves.append(np.where(idx >= 0, best[np.clip(idx, 0, None)], np.nan))
        c = np.array(curves)
        med = np.nanmedian(c, axis=0)
        (line,) = ax.plot(grid, med, label=f"{display_name(alg)} (n={len(curves)})")
        if len(curves) > 1:
            q1, q3 = np.nanpercentile(c, [25, 75], axis=0)
            ax.fill_between(grid, q1, q3, color=line.get_color(), alpha=0.2)
    ax.set_yscale("log")
    ax.set_xlabel("fitness evaluations")
    ax.set_ylabel(ylabel)
    n = max(sum(r.algorithm == a for r in results) for a in {r.algorithm for r in results})
    ax.set_title(
        "Learning curves (one seed per algorithm)"
        if n == 1
        else f"Learning curves (median over {n} seeds; band: inter-quartile range)",
        **_TOP,
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    # Fixed margins, with room for a log axis's minor labels ("2x10^3").
    fig.subplots_adjust(left=0.13, right=0.98, bottom=0.11, top=0.93)
    save_png(fig, path, 90)
    plt.close(fig)


def learning_figure(history: Any, label: str, path: Any = None, ylabel: str = "fitness") -> Any:
    """:meth:`TuneResult.plot`: the best fitness and the population's mean
    (log scale) against the evaluations, from a run's ``history``; a new
    pyplot figure (``plt.show()`` shows it), saved to ``path`` if given."""
    fig = _pyplot().figure(figsize=(7, 4.2))
    ax = fig.subplots()
    ev = history["evaluations"].to_numpy()
    ax.plot(ev, history["best"].to_numpy(), lw=1.4, label="best so far")
    mean = history["mean"].to_numpy()
    ok = np.isfinite(mean)
    if ok.any():
        ax.plot(ev[ok], mean[ok], lw=0.8, alpha=0.7, label="population mean (finite values)")
    ax.set_yscale("log")
    ax.set_xlabel("fitness evaluations")
    ax.set_ylabel(ylabel)
    ax.set_title(f"Learning curve: {label}")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.12, top=0.91)
    if path is not None:
        save_png(fig, path, 100)
    return fig


class _TrackingCanvas:
    """The tracking figure's artists, built once per thread and redrawn with
    each run's data: building the figure, its axes and ticks is about 45 %
    of drawing one (0.36 s fresh against 0.20 s reused, measured)."""

    def __init__(self, pyplot: bool = False) -> None:
        # Outside pyplot by default: a figure kept for reuse must not show up
        # among the caller's open figures. SimResult.plot() asks for one that
        # pyplot manages, so that plt.show() shows it.
        if pyplot:
            fig = _pyplot().figure(figsize=(11, 11.5))
        else:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(11, 11.5))
        axs = fig.subplots(3, 2)
        self.fig, self.axs = fig, axs
        (self.ex,) = axs[0, 0].plot([], [], lw=0.8)
        axs[0, 0].set_title("(a) X tracking error", **_TOP)
        axs[0, 0].set_ylabel("e_x (µm)")
        (self.eym,) = axs[0, 1].plot([], [], lw=0.8, label="master")
        (self.eys,) = axs[0, 1].plot([], [], lw=0.8, label="slave")
        axs[0, 1].set_title("(b) Y tracking errors", **_TOP)
        axs[0, 1].set_ylabel("e_y (µm)")
        axs[0, 1].legend(fontsize=8)
        (self.esync,) = axs[1, 0].plot([], [], lw=0.8, color="C3")
        axs[1, 0].set_title("(c) synchronisation error y_M - y_S", **_TOP)
        axs[1, 0].set_ylabel("e_sync (µm)")
        # (e), (f): the voltages, whole run and a 60 ms window, with the
        # saturation limit: a chattering controller shows as a solid band.
        self.u = []
        self.u_zoom = []
        for lbl, col in zip(("u_X", "u_M (master)", "u_S (slave)"), COLOURS):
            (line,) = axs[2, 0].plot([], [], lw=0.6, color=col, label=lbl, alpha=0.85)
            (zoom,) = axs[2, 1].plot([], [], lw=0.8, color=col, marker=".", ms=2.5, label=lbl)
            self.u.append(line)
            self.u_zoom.append(zoom)
        self.limits = [
            ax.axhline(v, color="k", ls="--", lw=0.8)
            for ax in (axs[2, 0], axs[2, 1])
            for v in (-1.0, 1.0)
        ]
        axs[2, 0].set_title("(e) motor voltages and the saturation limit (dashed)", **_TOP)
        axs[2, 0].set_ylabel("u (V)")
        axs[2, 0].legend(fontsize=8, loc="lower right", ncol=3)
        axs[2, 1].set_title("(f) the voltages over 60 ms, sample by sample", **_TOP)
        axs[2, 1].set_ylabel("u (V)")
        for ax in (axs[0, 0], axs[0, 1], axs[1, 0], axs[2, 0], axs[2, 1]):
            ax.set_xlabel("t (s)")
            ax.grid(alpha=0.3)
        ax = axs[1, 1]
        (self.ref,) = ax.plot([], [], color="0.6", lw=2.5, label="reference")
        self.actual = ax.scatter([0.0], [0.0], c=[0.0], s=3, cmap="viridis", label="actual")
        self.colorbar = fig.colorbar(self.actual, ax=ax, label="contour error (µm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title("(d) X-Y: reference and actual", **_TOP)
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(4))  # five-digit labels overlap otherwise
        ax.set_xlabel("x (µm)")
        ax.set_ylabel("(y_M + y_S)/2 (µm)")
        # The scatter's legend marker in the colour of zero error (a legend
        # made from the scatter would keep the colour it had when built).
        from matplotlib.lines import Line2D

        marker = Line2D(
            [], [], ls="", marker="o", ms=2, color=self.actual.cmap(0.0), label="actual"
        )
        ax.legend(handles=[self.ref, marker], fontsize=8, loc="upper right")
        self.title = fig.suptitle("", fontsize=11)
        # Fixed margins: tight_layout would draw each figure an extra time
        # to measure it.
        fig.subplots_adjust(left=0.08, right=0.97, bottom=0.05, top=0.915, wspace=0.28, hspace=0.32)


_CANVASES: Dict[int, _TrackingCanvas] = {}


def _path_error(res: SimResult, points: int) -> Tuple[int, np.ndarray, np.ndarray]:
    """The run's XY path (x, (y_M + y_S)/2) at about ``points`` samples and
    each one's contour error: (the sample step, the points, the distances)."""
    t = res.trace
    xs = t["x"].to_numpy()
    ys = 0.5 * (t["ym"].to_numpy() + t["ys"].to_numpy())
    step = max(1, len(xs) // points)
    pts = np.column_stack([xs[::step], ys[::step]])
    dist, _ = res.contour.project(pts)
    return step, pts, dist


def fig_tracking(path: Path, alg: str, name: str, res: SimResult) -> None:
    """Figures 10-17 analog of one run: X error, Y errors, sync error, the
    XY path coloured by its contour error, and the motor voltages (whole run
    and a 60 ms window) with the saturation limit; the title says whether
    the controller could go to a drive. The figure is kept per thread and
    redrawn by the next call."""
    cv = _CANVASES.get(threading.get_ident())
    if cv is None:
        cv = _CANVASES[threading.get_ident()] = _TrackingCanvas()
    _fill_tracking(cv, f"{display_name(alg)} on the {name}", res)
    save_png(cv.fig, path, 80)


def tracking_figure(res: SimResult, path: Any = None) -> Any:
    """:meth:`SimResult.plot`: the tracking figure of ``res`` as a new
    pyplot figure of its own (six axes; ``plt.show()`` shows it), saved to
    ``path`` if given."""
    cv = _TrackingCanvas(pyplot=True)
    _fill_tracking(cv, f"The {res.contour.name}", res)
    if path is not None:
        save_png(cv.fig, path, 100)
    return cv.fig


def _fill_tracking(cv: _TrackingCanvas, head: str, res: SimResult) -> None:
    t = res.trace
    tt = t["t"].to_numpy()
    cv.ex.set_data(tt, t["ex"].to_numpy())
    cv.eym.set_data(tt, t["eym"].to_numpy())
    cv.eys.set_data(tt, t["eys"].to_numpy())
    cv.esync.set_data(tt, t["esync"].to_numpy())
    u_max = res.config.u_max
    us = [t[c].to_numpy() for c in ("ux", "uym", "uys")]
    # The 60 ms window in the middle of the run (where the contour is
    # tracked at speed, not at rest).
    mid = len(tt) // 2
    w = slice(max(0, mid - 30), min(len(tt), mid + 30))
    for line, zoom, u in zip(cv.u, cv.u_zoom, us):
        line.set_data(tt, u)
        zoom.set_data(tt[w], u[w])
    for k, line in enumerate(cv.limits):
        line.set_ydata([u_max if k % 2 else -u_max] * 2)
    for ax in (cv.axs[0, 0], cv.axs[0, 1], cv.axs[1, 0], cv.axs[2, 0], cv.axs[2, 1]):
        ax.relim()
        ax.autoscale_view()
    for ax in (cv.axs[2, 0], cv.axs[2, 1]):
        ax.set_ylim(-1.08 * u_max, 1.08 * u_max)
    c = res.contour
    _, pts, dist = _path_error(res, 2000)
    ref = c.evaluate(np.linspace(0, 1, 2001))
    cv.ref.set_data(ref[:, 0], ref[:, 1])
    cv.actual.set_offsets(pts)
    cv.actual.set_array(dist)
    cv.actual.set_clim(float(np.min(dist)), float(np.max(dist)))
    cv.colorbar.update_normal(cv.actual)
    ax = cv.axs[1, 1]
    # This run's data only (the artists were drawn with earlier runs').
    ax.ignore_existing_data_limits = True
    ax.update_datalim(ref)
    ax.update_datalim(pts)
    ax.autoscale_view()
    m = res.metrics
    cv.title.set_text(
        f"{head}: ITAE {m['itae']:.1f} µm·s², ATE {m['ate']:.2f} µm, "
        f"max sync {m['max_sync']:.1f} µm, mean contour error {m['contour_error_mean']:.2f} µm\n"
        f"RMS du x/ym/ys {m['du_rms_x']:.3f}/{m['du_rms_ym']:.3f}/{m['du_rms_ys']:.3f} V/sample, "
        f"saturated {100 * m['saturation_fraction']:.1f} %: {verdict(m)}"
    )


def fig_published(
    path: Path,
    runs: Dict[str, Dict[str, SimResult]],
    published: Dict,
    conventions: str = "the study's conventions",
) -> None:
    """The paper's own gains under the study's conventions: for each gain
    set (rows) and contour (columns), the tracking error sqrt(e_x^2 + e_y^2)
    and the contour error over time, titled with their means beside the
    paper's ATE for that cell. ``runs``: algorithm -> contour -> run;
    ``published``: contour -> algorithm -> (ATE, TESD, ITAE)."""
    plt = _plt()
    algs = list(runs)
    contours = list(next(iter(runs.values())))
    fig, axs = plt.subplots(
        len(algs), len(contours), figsize=(3.2 * len(contours), 2.3 * len(algs)), squeeze=False
    )
    for i, a in enumerate(algs):
        for j, name in enumerate(contours):
            res, ax = runs[a][name], axs[i, j]
            t = res.trace
            tt = t["t"].to_numpy()
            ey = 0.5 * (t["eym"].to_numpy() + t["eys"].to_numpy())
            track = np.hypot(t["ex"].to_numpy(), ey)
            step, _, dist = _path_error(res, 1000)
            ax.plot(tt[::step], track[::step], lw=0.7, label="tracking error")
            ax.plot(tt[::step], dist, lw=0.7, label="contour error")
            pub = published.get(name, {}).get(a)
            if pub:
                ax.axhline(pub[0], color="k", ls="--", lw=0.8, label="paper ATE")
            m = res.metrics
            head = f"{display_name(a)}, {name}: {m['ate']:.3g} / {m['contour_error_mean']:.3g}"
            ax.set_title(head + (f" (paper {pub[0]:.3g})" if pub else ""), fontsize=8, **_TOP)
            ax.set_ylim(bottom=0.0)
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=7)
            if j == 0:
                ax.set_ylabel("error (µm)", fontsize=8)
            if i == len(algs) - 1:
                ax.set_xlabel("t (s)", fontsize=8)
    axs[0, 0].legend(fontsize=7)
    fig.suptitle(
        f"The paper's Table 4 gains under {conventions}: mean tracking / contour "
        "error (µm) beside the paper's ATE (dashed)"
    )
    # Fixed margins: tight_layout would draw the 16 panels an extra time.
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.06, top=0.92, wspace=0.25, hspace=0.45)
    save_png(fig, path, 80)
    plt.close(fig)


#: Columns of a line the report's figures keep (min and max per column):
#: about two per pixel of a panel at the report's size.
_COLUMNS = 400


class _CompareCanvas:
    """The contour comparison's figure for ``rows`` algorithms, built once
    per thread and redrawn with each contour's runs (building its 4 x rows
    axes and their ticks is most of drawing one)."""

    HEADS = (
        "(a) X and Y tracking errors",
        "(b) synchronisation error y_M - y_S",
        "(c) contour error (distance to the path)",
        "(d) voltages over 60 ms at mid-run",
    )

    def __init__(self, rows: int) -> None:
        from matplotlib.figure import Figure
        from matplotlib.ticker import MaxNLocator

        fig = Figure(figsize=(12.5, 1.9 * rows + 0.9))
        axs = fig.subplots(rows, 4, sharex="col", sharey="col", squeeze=False)
        self.fig, self.axs = fig, axs
        self.errors: list = []
        self.sync: list = []
        self.contour: list = []
        self.u: list = []
        self.limits: list = []
        self.titles: list = []
        for row in axs:
            # X, master, slave in the same colours in (a) and (d).
            self.errors.append(
                [
                    row[0].plot([], [], lw=0.7, color=c, label=lbl)[0]
                    for lbl, c in zip(("X", "Y master", "Y slave"), COLOURS)
                ]
            )
            self.sync.append(row[1].plot([], [], lw=0.7, color="C3")[0])
            self.contour.append(row[2].plot([], [], lw=0.7, color="C4")[0])
            self.u.append(
                [row[3].plot([], [], lw=0.8, marker=".", ms=2, color=c)[0] for c in COLOURS]
            )
            self.limits.append([row[3].axhline(v, color="k", ls="--", lw=0.7) for v in (-1, 1)])
            self.titles.append(row[0].set_title("", loc="left", fontsize=9, **_TOP))
            for ax, yl in zip(row, ("e (µm)", "e_sync (µm)", "contour error (µm)", "u (V)")):
                ax.grid(alpha=0.3)
                ax.tick_params(labelsize=7)
                ax.yaxis.set_major_locator(MaxNLocator(4))
                ax.xaxis.set_major_locator(MaxNLocator(5))
                ax.set_ylabel(yl, fontsize=8)
        for ax, xl in zip(axs[-1], ("t (s)", "t (s)", "t (s)", "t (ms)")):
            ax.set_xlabel(xl, fontsize=8)
        height = fig.get_figheight()
        fig.legend(
            handles=self.errors[0],
            loc="upper right",
            ncol=3,
            fontsize=8,
            frameon=False,
            bbox_to_anchor=(0.99, 1 - 0.12 / height),
        )
        fig.subplots_adjust(
            left=0.055,
            right=0.99,
            bottom=0.55 / height,
            top=1 - 1.1 / height,
            wspace=0.25,
            hspace=0.55,
        )
        self.title = fig.suptitle("", fontsize=11, y=1 - 0.2 / height)
        for ax, head in zip(axs[0], self.HEADS):
            box = ax.get_position()
            fig.text((box.x0 + box.x1) / 2, 1 - 0.55 / height, head, ha="center", fontsize=9)


_COMPARE: Dict[Tuple[int, int], _CompareCanvas] = {}


def warm_up(rows: int) -> None:
    """Import matplotlib and build this thread's comparison canvas for
    ``rows`` algorithms, as :func:`fig_compare` would on its first call
    (about half a second): work a study's pool worker does while it would
    otherwise wait for the last runs. Writes nothing."""
    _plt()
    key = (threading.get_ident(), rows)
    if key not in _COMPARE:
        _COMPARE[key] = _CompareCanvas(rows)


def fig_compare(path: Path, name: str, runs: Dict[str, SimResult]) -> None:
    """One contour, every algorithm's best gains (rows), on common scales
    (each column shares its axes): (a) the X and Y tracking errors, (b) the
    synchronisation error, (c) the contour error, (d) the three motor
    voltages over 60 ms at mid-run, sample by sample, with the saturation
    limit. Each row's title gives the run's metrics and whether its
    controller could go to a drive. Lines are thinned to their envelope
    per pixel column (:func:`decimate`)."""
    key = (threading.get_ident(), len(runs))
    cv = _COMPARE.get(key)
    if cv is None:
        cv = _COMPARE[key] = _CompareCanvas(len(runs))
    u_max = 1.0
    for i, (a, res) in enumerate(runs.items()):
        t = res.trace
        tt = t["t"].to_numpy()
        for line, col in zip(cv.errors[i], ("ex", "eym", "eys")):
            line.set_data(*decimate(tt, t[col].to_numpy(), _COLUMNS))
        cv.sync[i].set_data(*decimate(tt, t["esync"].to_numpy(), _COLUMNS))
        step, _, dist = _path_error(res, 1000)
        cv.contour[i].set_data(tt[::step][: len(dist)], dist)
        mid = len(tt) // 2
        w = slice(max(0, mid - 30), min(len(tt), mid + 30))
        u_max = res.config.u_max
        for line, col in zip(cv.u[i], ("ux", "uym", "uys")):
            line.set_data(1e3 * tt[w], t[col].to_numpy()[w])
        for line, v in zip(cv.limits[i], (-u_max, u_max)):
            line.set_ydata([v, v])
        m = res.metrics
        du, axis = max((float(m[f"du_rms_{x}"]), x) for x in ("x", "ym", "ys"))
        cv.titles[i].set_text(
            f"{display_name(a)}:  ITAE {m['itae']:.1f} µm·s²,  ATE {m['ate']:.2f} µm,  "
            f"contour error {m['contour_error_mean']:.2f} µm,  max sync {m['max_sync']:.1f} µm,  "
            f"worst RMS du {du:.3f} V/sample ({axis}):  {verdict(m)}"
        )
    for row in cv.axs:
        for ax in row[:3]:
            ax.relim()
    for ax in cv.axs[0][:3]:
        ax.autoscale_view()
    cv.axs[0][3].relim()
    cv.axs[0][3].autoscale_view(scaley=False)
    cv.axs[0][3].set_ylim(-1.1 * u_max, 1.1 * u_max)
    cv.title.set_text(f"The {name}: each algorithm's best gains, on common scales per column")
    save_png(cv.fig, path, 80)


def fig_summary(path: Path, rows: Sequence[Dict], ate_label: str) -> None:
    """The verdict's chart: per algorithm, the average ITAE and ATE of the
    paper's Table 5, of the paper's own gains run here and of the gains
    tuned here; bars from zero (a log scale only when the values span more
    than 50 times). Series with no value (the paper has none for DE and
    CMA-ES) are left out. ``rows``: the summary table's rows."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(10, 3.6))
    algs = [r["algorithm"] for r in rows]
    x = np.arange(len(algs))

    def published(r: Dict, k: str) -> Any:
        ratio = r[f"published_{k}_ratio"]
        return None if ratio is None else ratio * r[f"paper_{k}"]

    series = (
        ("the paper's Table 5", "0.55", lambda r, k: r[f"paper_{k}"]),
        ("the paper's gains here", "C1", published),
        ("tuned here", "C0", lambda r, k: r["itae" if k == "itae" else "ate_compared"]),
    )
    for ax, key, ylabel in zip(axs, ("itae", "ate"), ("ITAE (µm·s²)", f"{ate_label} (µm)")):
        present = []
        for lbl, colour, get in series:
            vals = [get(r, key) for r in rows]
            if any(v is not None for v in vals):
                present.append((lbl, colour, [np.nan if v is None else v for v in vals]))
        width = 0.8 / max(len(present), 1)
        finite = [v for _, _, vs in present for v in vs if np.isfinite(v) and v > 0]
        for j, (lbl, colour, vals) in enumerate(present):
            offset = (j - (len(present) - 1) / 2) * width
            ax.bar(x + offset, vals, width=width, color=colour, label=lbl)
        ax.set_xticks(x, algs)
        if finite and max(finite) > 50 * min(finite):
            ax.set_yscale("log")
        ax.set_ylabel(ylabel, fontsize=9)
        ax.grid(alpha=0.3, axis="y", which="both")
        ax.tick_params(labelsize=8)
    axs[0].set_title("average ITAE over the four contours", fontsize=10, **_TOP)
    axs[1].set_title(
        f"average {ate_label}" + ("" if ate_label == "ATE" else " (read as the paper's ATE)"),
        fontsize=10,
        **_TOP,
    )
    handles, labels = axs[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="lower center", ncol=3, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.99, bottom=0.2, top=0.9, wspace=0.25)
    save_png(fig, path, 80)
    plt.close(fig)


def fig_loops(path: Path, entries: Dict[str, Tuple[Sequence[float], str]]) -> None:
    """Each algorithm's best gains as linearised loops (``loop_response``):
    the Bode magnitude and the Nyquist plot of the X loop and the Y
    master's. ``entries``: ``{algorithm: (vector, config as TOML)}``."""
    from ..config import SimConfig
    from ..diagnostics import loop_response

    plt = _plt()
    fig, axs = plt.subplots(2, 2, figsize=(10, 7))
    # Per loop, the algorithms whose curve never enters the Nyquist window.
    outside: Dict[int, list] = {0: [], 1: []}
    for k, (alg, (v, toml)) in enumerate(entries.items()):
        cfg = SimConfig.from_toml(toml)
        # 400 log-spaced frequencies up to just below Nyquist draw as smooth
        # a curve as 2000, in a fifth of the time.
        w = np.geomspace(0.1, 0.999 * np.pi / cfg.ts, 400)
        r = loop_response(list(v), cfg, w)
        hz = r["w"] / (2 * np.pi)
        for col, loop in enumerate(("x", "ym")):
            L = r[loop]
            colour = f"C{k}"
            axs[0, col].semilogx(hz, 20 * np.log10(np.abs(L)), color=colour, lw=1, label=alg)
            axs[1, col].plot(L.real, L.imag, color=colour, lw=1, label=alg)
            inside = (L.real > -4) & (L.real < 2) & (np.abs(L.imag) < 3)
            if not inside.any():
                outside[col].append(f"{alg}: |L| >= {np.abs(L).min():.0f}")
    for col, loop in enumerate(("X", "Y master")):
        if outside[col]:
            axs[1, col].text(
                0.03,
                0.97,
                "outside this window at every frequency:\n" + "\n".join(outside[col]),
                transform=axs[1, col].transAxes,
                va="top",
                fontsize=8,
            )
        top, bottom = axs[0, col], axs[1, col]
        top.axhline(0.0, color="0.3", lw=0.8)
        top.set_title(f"{loop} loop: |L| (return ratio)", fontsize=10, **_TOP)
        top.set_xlabel("frequency (Hz)", fontsize=9)
        top.set_ylabel("|L| (dB)", fontsize=9)
        bottom.plot([-1], [0], "k+", ms=10, mew=1.5)
        circle = np.exp(1j * np.linspace(0, 2 * np.pi, 200))
        bottom.plot(circle.real, circle.imag, color="0.6", lw=0.6, ls="--")
        bottom.set_xlim(-4, 2)
        bottom.set_ylim(-3, 3)
        bottom.set_aspect("equal")
        bottom.set_title(f"{loop} loop: Nyquist near -1 (+), unit circle dashed", fontsize=10)
        bottom.set_xlabel("Re L", fontsize=9)
        bottom.set_ylabel("Im L", fontsize=9)
        for ax in (top, bottom):
            ax.grid(alpha=0.3, which="both")
            ax.tick_params(labelsize=8)
    axs[0, 0].legend(fontsize=8, frameon=False)
    fig.subplots_adjust(left=0.08, right=0.98, bottom=0.07, top=0.95, wspace=0.25, hspace=0.3)
    save_png(fig, path, 80)
    plt.close(fig)
