"""The report's figures, drawn from data handed in (no simulation here):
the contours (Figure 8 analog), learning curves (Figure 9), and one run's
tracking errors, path and motor voltages (Figures 10-17, with the voltages
the paper does not show)."""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Dict, Sequence, Tuple

import numpy as np

from ..config import SimConfig
from ..contours import contour
from ..diagnostics import loop_response
from ..plots import (
    _TOP,
    COLOURS,
    _fill_tracking,
    _path_error,
    _plt,
    _TrackingCanvas,
    display_name,
    save_png,
)
from ..results import SimResult, verdict
from ..study import RunResult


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


_CANVASES: Dict[int, _TrackingCanvas] = {}


def fig_tracking(path: Path, alg: str, name: str, res: SimResult) -> None:
    """Figures 10-17 analog of one run: X error, Y errors, sync error, the
    XY path coloured by its contour error, and the motor voltages (whole run
    and a 60 ms window) with the saturation limit; the title says whether
    the controller could go to a drive. The figure is kept per thread and
    redrawn by the next call."""
    cv = _CANVASES.get(threading.get_ident())
    if cv is None:
        cv = _CANVASES[threading.get_ident()] = _TrackingCanvas()
    _fill_tracking(cv, f"{display_name(alg)} on the {name}", res, verdict(res.metrics))
    save_png(cv.fig, path, 80)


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
