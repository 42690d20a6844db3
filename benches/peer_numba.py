"""A Numba peer: the same closed loop written the way a Python user would
(plain arrays, the 25-rule fuzzy controller, scipy for the plant's ZOH
matrices), cross-checked against gantry_rs and timed beside it.

    pip install numba scipy && python benches/peer_numba.py [--candidates 30]

Prints the metrics of both implementations for one parameter set, their
largest relative difference, and the time per contour of: plain Python (one
contour), Numba (one thread), gantry_rs on one and on all threads.
"""

from __future__ import annotations

import argparse
import time

import gantry_rs as g
import numpy as np
from gantry_rs import _core
from scipy import signal

try:
    from numba import njit
except ImportError:  # pragma: no cover
    raise SystemExit("this benchmark needs numba: pip install numba") from None


def zoh(num, den, ts):
    a, b, c, d = signal.tf2ss(num, den)
    ad, bd, cd, _, _ = signal.cont2discrete((a, b, c, d), ts, method="zoh")
    return ad, bd[:, 0], cd[0]


def oustaloup_tustin(f, wb, wh, n, ts):
    """Sections (b0, b1, a1) and gain of s^f, eq. 17-18, bilinear per section."""
    k = np.arange(-n, n + 1)
    wz = wb * (wh / wb) ** ((k + n + 0.5 * (1 - f)) / (2 * n + 1))
    wp = wb * (wh / wb) ** ((k + n + 0.5 * (1 + f)) / (2 * n + 1))
    c = 2.0 / ts
    return np.stack([(c + wz) / (c + wp), (wz - c) / (c + wp), (wp - c) / (c + wp)], 1), wh**f


def operator(q, cfg):
    """s^q split as in specification §4: (integer order, sections, gain)."""
    n = int(np.trunc(q))
    f = q - n
    o = cfg.oustaloup
    if f == 0.0:
        return n, np.zeros((0, 3)), 1.0
    sec, gain = oustaloup_tustin(f, o.wb, o.wh, o.n, cfg.ts)
    return n, sec, gain


@njit(cache=True)
def frac_step(n_int, sec, gain, st, ts, x, started):
    # st: [prev_in, prev_out, s_0 .. s_m-1]
    v = x
    if n_int > 0:
        prev = st[0] if started else v
        st[0] = v
        v = (v - prev) / ts
    elif n_int < 0:
        y = st[1] + 0.5 * ts * (v + st[0])
        st[0] = v
        st[1] = y
        v = y
    if sec.shape[0] > 0:
        v *= gain
        for k in range(sec.shape[0]):
            y = sec[k, 0] * v + st[2 + k]
            st[2 + k] = sec[k, 1] * v - sec[k, 2] * y
            v = y
    return v


@njit(cache=True)
def flc(e, de):
    e = min(1.0, max(-1.0, e))
    de = min(1.0, max(-1.0, de))
    mu = np.zeros(9)
    for i in range(5):
        a = max(0.0, 1.0 - abs(e - (-1.0 + 0.5 * i)) / 0.5)
        for j in range(5):
            b = max(0.0, 1.0 - abs(de - (-1.0 + 0.5 * j)) / 0.5)
            mu[i + j] = max(mu[i + j], min(a, b))
    num = 0.0
    den = 0.0
    for k in range(9):
        num += (-1.0 + 0.25 * k) * mu[k]
        den += mu[k]
    return num / den


@njit(cache=True)
def closed_loop(rx, ry, ad, bd, cd, gains, scales, nint, secs, fgain, ts, umax):
    """Parallel sync, specification §8 order. ad: (5, 3, 3) for x, mm, ms, ss, sm.
    gains: (3, 4) ke, kde, alpha, beta; scales: (3, 3); nint: (3, 2) for D
    and I; secs: (3, 2, m, 3); fgain: (3, 2). Returns the 4 ITAEs, ATE, TESD."""
    n = rx.shape[0]
    xs = np.zeros((5, 3))
    tmp = np.zeros(3)
    st = np.zeros((3, 2, 2 + secs.shape[2]))
    itae = np.zeros(4)
    es = np.zeros(n)
    u = np.zeros(3)
    for k in range(n):
        t = k * ts
        y = np.zeros(5)
        for m in range(5):
            for i in range(3):
                y[m] += cd[m, i] * xs[m, i]
        px = rx[0] + y[0]
        pm = ry[0] + (y[1] + y[4])
        ps = ry[0] + (y[2] + y[3])
        e = np.array([rx[k] - px, ry[k] - pm, ry[k] - ps])
        esync = pm - ps
        for a in range(3):
            de = frac_step(nint[a, 0], secs[a, 0], fgain[a, 0], st[a, 0], ts, e[a], k > 0)
            c = flc(gains[a, 0] * e[a] / scales[a, 0], gains[a, 1] * de / scales[a, 1])
            ic = frac_step(nint[a, 1], secs[a, 1], fgain[a, 1], st[a, 1], ts, c, k > 0)
            u[a] = min(umax, max(-umax, scales[a, 2] * (gains[a, 2] * c + gains[a, 3] * ic)))
        itae[0] += t * abs(e[0])
        itae[1] += t * abs(e[1])
        itae[2] += t * abs(e[2])
        itae[3] += t * abs(esync)
        es[k] = np.sqrt(e[0] ** 2 + (0.5 * (e[1] + e[2])) ** 2)
        uu = np.array([u[0], u[1], u[1], u[2], u[2]])
        for m in range(5):
            for i in range(3):
                acc = bd[m, i] * uu[m]
                for j in range(3):
                    acc += ad[m, i, j] * xs[m, j]
                tmp[i] = acc
            for i in range(3):
                xs[m, i] = tmp[i]
    return itae * ts, es.mean(), es.std()


def prepare(cfg, v):
    pl = cfg.plant
    mats = [zoh(tf.num, tf.den, cfg.ts) for tf in (pl.x, pl.mm, pl.ms, pl.ss, pl.sm)]
    ad = np.array([m[0] for m in mats])
    bd = np.array([m[1] for m in mats])
    cd = np.array([m[2] for m in mats])
    p = v.reshape(3, 6)
    gains = p[:, :4].copy()
    scales = np.array(
        [[s.e_scale, s.de_scale, s.u_scale] for s in (cfg.axes.x, cfg.axes.ym, cfg.axes.ys)]
    )
    m = 2 * cfg.oustaloup.n + 1
    nint = np.zeros((3, 2), dtype=np.int64)
    secs = np.zeros((3, 2, m, 3))
    fgain = np.ones((3, 2))
    for a in range(3):
        for j, q in enumerate((p[a, 4], -p[a, 5])):
            ni, sec, gain = operator(q, cfg)
            nint[a, j] = ni
            fgain[a, j] = gain
            if len(sec):
                secs[a, j] = sec
            else:  # identity sections
                secs[a, j, :, 0] = 1.0
    return ad, bd, cd, gains, scales, nint, secs, fgain


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--candidates", type=int, default=30)
    args = ap.parse_args()
    cfg = g.SimConfig()
    curve = g.contours.star()
    t_, u_, rx, ry, _ = _core.reference(curve._curve, cfg._sim)
    # A stable parameter set (a short GWO tune's result), so the comparison
    # is not dominated by limit cycles that amplify rounding differences.
    best = g.tune(
        "gwo", ["star"], cfg.replace(duration=3.0), iterations=10, population=10, seed=3
    ).best
    v = best.to_vector()
    args_nb = prepare(cfg, v)
    itae, ate, tesd = closed_loop(rx, ry, *args_nb, cfg.ts, cfg.u_max)
    ours = g.simulate(best, "star", cfg).metrics
    theirs = {
        "itae_x": itae[0],
        "itae_ym": itae[1],
        "itae_ys": itae[2],
        "itae_sync": itae[3],
        "itae": itae.mean(),
        "ate": ate,
        "tesd": tesd,
    }
    rel = max(abs(theirs[k] - ours[k]) / abs(ours[k]) for k in theirs)
    for k in theirs:
        print(f"{k:>10}: gantry_rs {ours[k]:.12g}  numba {theirs[k]:.12g}")
    print(f"largest relative difference: {rel:.2e}")

    rng = np.random.default_rng(0)
    pop = np.clip(v + rng.normal(0, 0.02, (args.candidates, 18)), 0.1, 1.9)
    prepared = [prepare(cfg, row) for row in pop]
    t0 = time.perf_counter()
    for a in prepared:
        closed_loop(rx, ry, *a, cfg.ts, cfg.u_max)
    t_numba = (time.perf_counter() - t0) / len(prepared)
    t0 = time.perf_counter()
    closed_loop.py_func(rx, ry, *prepared[0], cfg.ts, cfg.u_max)
    t_python = time.perf_counter() - t0

    def best_of(fn, repeats=5):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t0)
        return min(times)

    g.evaluate(pop, ["star"], cfg, threads=1)  # warm the reference cache
    t_rs1 = best_of(lambda: g.evaluate(pop, ["star"], cfg, threads=1)) / len(pop)
    t_rs = best_of(lambda: g.evaluate(pop, ["star"], cfg)) / len(pop)
    print(f"per contour (10 s at 1 kHz, the star), {args.candidates} candidates:")
    print(f"  plain Python (one contour): {1e3 * t_python:9.2f} ms")
    print(f"  Numba, one thread         : {1e3 * t_numba:9.3f} ms")
    for label, t in (("one thread", t_rs1), ("all threads", t_rs)):
        ratio = t_numba / t
        print(f"  gantry_rs, {label:<15}: {1e3 * t:9.3f} ms   (Numba / gantry_rs = {ratio:.1f}x)")


if __name__ == "__main__":
    main()
