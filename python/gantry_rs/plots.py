"""Figures of one result, for a user's own results (``SimResult.plot``,
``TuneResult.plot``, the calibration's figure) and the report alike: drawn
from data handed in, matplotlib imported when a figure is first drawn.
Nothing here imports the rest of the package but the core's writer."""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, Tuple

import numpy as np

from . import _core

if TYPE_CHECKING:
    from .results import SimResult

#: Titles at the axes' top edge (plus the usual pad), where matplotlib puts
#: them anyway when no tick labels sit on top: given explicitly, the title
#: is not re-positioned on every draw, which measures every tick label
#: (about a tenth of a tracking figure's time).
_TOP = {"y": 1.0}

#: The three motors' colours in the voltage panels: X, master, slave.
COLOURS = ("C2", "C0", "C1")


def display_name(algorithm: str) -> str:
    """An algorithm's name as tables and figures print it (the paper's own
    four in capitals, as its tables; CMA-ES hyphenated)."""
    return {"cmaes": "CMA-ES"}.get(algorithm.lower(), algorithm.upper())


def save_png(fig: Any, path: Any, dpi: int) -> None:
    """``fig`` as a PNG at ``path``, whole or not at all (the package's one
    atomic writer)."""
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


def tracking_figure(res: SimResult, said: str, path: Any = None) -> Any:
    """:meth:`SimResult.plot`: the tracking figure of ``res`` as a new
    pyplot figure of its own (six axes; ``plt.show()`` shows it), saved to
    ``path`` if given; ``said``: whether the controller could go to a
    drive (:func:`gantry_rs.results.verdict`), for the title."""
    cv = _TrackingCanvas(pyplot=True)
    _fill_tracking(cv, f"The {res.contour.name}", res, said)
    if path is not None:
        save_png(cv.fig, path, 100)
    return cv.fig


def _fill_tracking(cv: _TrackingCanvas, head: str, res: SimResult, said: str) -> None:
    """Redraw ``cv`` with ``res``: ``head`` and ``said`` (whether the
    controller could go to a drive) in its title."""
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
        f"saturated {100 * m['saturation_fraction']:.1f} %: {said}"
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
