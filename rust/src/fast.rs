//! The fast closed loop used for fitness evaluation.
//!
//! Same arithmetic as the reference path in `sim.rs` (the same operations in
//! the same order, so results are bit-identical; tests check it on random
//! parameters, contours and configs), with everything the sample loop
//! touches in fixed-size arrays: the plant order is a const generic (each
//! model is zero-padded to the largest order, which leaves its output
//! unchanged), the fractional operators' sections live inline, and the loop
//! allocates nothing.

use crate::config::Sync;
use crate::controller::{AxisController, Params};
use crate::error::Result;
use crate::fractional::{FracOp, MAX_INT_STAGES};
use crate::fuzzy::Fuzzy;
use crate::metrics::{Accumulator, Metrics};
use crate::plant::DiscreteSiso;
use crate::sim::{Scenario, Simulator};

/// Most sections a fast operator holds (2N+1 for N up to 10).
pub const MAX_SECTIONS: usize = 21;
/// Highest plant order the fast path handles.
pub const MAX_ORDER: usize = 4;

#[derive(Debug, Clone, Copy)]
struct Siso<const N: usize> {
    ad: [[f64; N]; N],
    bd: [f64; N],
    c: [f64; N],
}

impl<const N: usize> Siso<N> {
    fn from(d: &DiscreteSiso) -> Self {
        let mut s = Siso {
            ad: [[0.0; N]; N],
            bd: [0.0; N],
            c: [0.0; N],
        };
        for i in 0..d.n {
            for j in 0..d.n {
                s.ad[i][j] = d.ad[i * d.n + j];
            }
            s.bd[i] = d.bd[i];
            s.c[i] = d.c[i];
        }
        s
    }

    #[inline(always)]
    fn output(&self, x: &[f64; N]) -> f64 {
        let mut y = 0.0;
        for i in 0..N {
            y += self.c[i] * x[i];
        }
        y
    }

    #[inline(always)]
    fn advance(&self, x: &mut [f64; N], u: f64) {
        let mut t = [0.0; N];
        for i in 0..N {
            let mut acc = self.bd[i] * u;
            for j in 0..N {
                acc += self.ad[i][j] * x[j];
            }
            t[i] = acc;
        }
        *x = t;
    }
}

#[derive(Debug, Clone, Copy)]
struct Frac {
    int_order: i32,
    ts: f64,
    gain: f64,
    n: usize,
    b0: [f64; MAX_SECTIONS],
    b1: [f64; MAX_SECTIONS],
    a1: [f64; MAX_SECTIONS],
}

#[derive(Debug, Clone, Copy)]
struct FracSt {
    started: bool,
    prev_in: [f64; MAX_INT_STAGES],
    prev_out: [f64; MAX_INT_STAGES],
    s: [f64; MAX_SECTIONS],
}

impl FracSt {
    const ZERO: FracSt = FracSt {
        started: false,
        prev_in: [0.0; MAX_INT_STAGES],
        prev_out: [0.0; MAX_INT_STAGES],
        s: [0.0; MAX_SECTIONS],
    };
}

impl Frac {
    fn from(op: &FracOp) -> Option<Frac> {
        if op.sections.len() > MAX_SECTIONS {
            return None;
        }
        let mut f = Frac {
            int_order: op.int_order,
            ts: op.ts,
            gain: op.gain,
            n: op.sections.len(),
            b0: [0.0; MAX_SECTIONS],
            b1: [0.0; MAX_SECTIONS],
            a1: [0.0; MAX_SECTIONS],
        };
        for (k, s) in op.sections.iter().enumerate() {
            f.b0[k] = s.b0;
            f.b1[k] = s.b1;
            f.a1[k] = s.a1;
        }
        Some(f)
    }

    /// The reference `FracOp::step`, operation for operation.
    #[inline(always)]
    fn step(&self, st: &mut FracSt, x: f64) -> f64 {
        let mut v = x;
        if self.int_order > 0 {
            for i in 0..self.int_order as usize {
                let prev = if st.started { st.prev_in[i] } else { v };
                st.prev_in[i] = v;
                v = (v - prev) / self.ts;
            }
        } else if self.int_order < 0 {
            for i in 0..(-self.int_order) as usize {
                let y = st.prev_out[i] + 0.5 * self.ts * (v + st.prev_in[i]);
                st.prev_in[i] = v;
                st.prev_out[i] = y;
                v = y;
            }
        }
        st.started = true;
        if self.n > 0 {
            v *= self.gain;
            let n = self.n.min(MAX_SECTIONS);
            let coef = self.b0[..n].iter().zip(&self.b1[..n]).zip(&self.a1[..n]);
            for (((&b0, &b1), &a1), s) in coef.zip(&mut st.s[..n]) {
                let y = b0 * v + *s;
                *s = b1 * v - a1 * y;
                v = y;
            }
        }
        v
    }
}

#[derive(Debug, Clone, Copy)]
struct Axis {
    ke: f64,
    kde: f64,
    alpha: f64,
    beta: f64,
    e_scale: f64,
    de_scale: f64,
    u_scale: f64,
    u_max: f64,
    d: Frac,
    i: Frac,
    flc: Fuzzy,
}

impl Axis {
    fn from(c: &AxisController) -> Option<Axis> {
        Some(Axis {
            ke: c.ke,
            kde: c.kde,
            alpha: c.alpha,
            beta: c.beta,
            e_scale: c.scale.e_scale,
            de_scale: c.scale.de_scale,
            u_scale: c.scale.u_scale,
            u_max: c.u_max,
            d: Frac::from(&c.d_mu)?,
            i: Frac::from(&c.i_lambda)?,
            flc: c.flc,
        })
    }

    /// The reference `AxisController::step`, operation for operation.
    #[inline(always)]
    fn step(&self, d: &mut FracSt, i: &mut FracSt, e: f64) -> f64 {
        let de = self.d.step(d, e);
        let en = self.ke * e / self.e_scale;
        let den = self.kde * de / self.de_scale;
        let c = self.flc.eval(en, den);
        let ic = self.i.step(i, c);
        let u = self.u_scale * (self.alpha * c + self.beta * ic);
        if u.is_nan() {
            u
        } else {
            u.clamp(-self.u_max, self.u_max)
        }
    }
}

/// A candidate prepared for the fast loop; `run` allocates nothing.
#[derive(Debug, Clone)]
pub struct FastLoop<const N: usize> {
    plant: [Siso<N>; 5],
    axes: [Axis; 3],
    sync: Sync,
    kc: f64,
    ts: f64,
    abort: f64,
}

impl<const N: usize> FastLoop<N> {
    /// `None` when the config or params need the reference path (a plant
    /// order above N, or more than [`MAX_SECTIONS`] sections).
    pub fn new(sim: &Simulator, p: &Params) -> Result<Option<Self>> {
        let cfg = &sim.cfg;
        let pl = &sim.plant;
        let orders = [pl.x.n, pl.mm.n, pl.ms.n, pl.ss.n, pl.sm.n];
        if orders.iter().any(|&n| n > N) {
            return Ok(None);
        }
        let ctl = [
            AxisController::new(&p.axes[0], cfg.axes.x, cfg, "x")?,
            AxisController::new(&p.axes[1], cfg.axes.ym, cfg, "ym")?,
            AxisController::new(&p.axes[2], cfg.axes.ys, cfg, "ys")?,
        ];
        let (Some(ax), Some(am), Some(asl)) = (
            Axis::from(&ctl[0]),
            Axis::from(&ctl[1]),
            Axis::from(&ctl[2]),
        ) else {
            return Ok(None);
        };
        Ok(Some(FastLoop {
            plant: [
                Siso::from(&pl.x),
                Siso::from(&pl.mm),
                Siso::from(&pl.ms),
                Siso::from(&pl.ss),
                Siso::from(&pl.sm),
            ],
            axes: [ax, am, asl],
            sync: cfg.sync,
            kc: p.kc.unwrap_or(cfg.kc),
            ts: cfg.ts,
            abort: cfg.abort_error,
        }))
    }

    /// Closed loop on one contour: the reference `Simulator::run` without a
    /// trace (contour errors NaN), bit for bit.
    pub fn run(&self, sc: &Scenario) -> Metrics {
        let [px, pmm, pms, pss, psm] = &self.plant;
        let mut x = [[0.0f64; N]; 5];
        let mut fs = [FracSt::ZERO; 6];
        let r = &sc.reference;
        let n = r.rx.len();
        let (x0, y0) = (r.rx[0], r.ry[0]);
        let ts = self.ts;
        let abort = self.abort;
        let kc = self.kc;
        let mut acc = Accumulator::new();
        let mut stopped = None;
        for (k, (&rx, &ry)) in r.rx.iter().zip(&r.ry).enumerate() {
            let t = k as f64 * ts;
            let dx = px.output(&x[0]);
            let dm = pmm.output(&x[1]) + psm.output(&x[4]);
            let ds = pms.output(&x[2]) + pss.output(&x[3]);
            let (xx, ym, ys) = (x0 + dx, y0 + dm, y0 + ds);
            let ex = rx - xx;
            let em = ry - ym;
            let es = ry - ys;
            let esync = ym - ys;
            let (in_m, in_s) = match self.sync {
                Sync::Parallel => (em, es),
                Sync::MasterSlave => (em, esync),
                Sync::CrossCoupled => (em - kc * esync, es + kc * esync),
            };
            let [f0, f1, f2, f3, f4, f5] = &mut fs;
            let ux = self.axes[0].step(f0, f1, ex);
            let um = self.axes[1].step(f2, f3, in_m);
            let us = self.axes[2].step(f4, f5, in_s);
            let bad = !(ex.abs() <= abort
                && em.abs() <= abort
                && es.abs() <= abort
                && esync.abs() <= abort)
                || !(ux.is_finite() && um.is_finite() && us.is_finite());
            if bad {
                stopped = Some(k);
                break;
            }
            acc.add(t, ex, em, es, esync);
            let [sx, smm, sms, sss, ssm] = &mut x;
            px.advance(sx, ux);
            pmm.advance(smm, um);
            pms.advance(sms, um);
            pss.advance(sss, us);
            psm.advance(ssm, us);
        }
        acc.finish(ts, n, stopped)
    }
}

/// Eq. 29's fitness of one vector on the fast path when the config allows,
/// the reference path otherwise. Bit-identical either way.
pub fn fitness(sim: &Simulator, v: &[f64], scenarios: &[Scenario]) -> Result<f64> {
    let p = Params::from_vector(v)?;
    let max_order = [
        sim.plant.x.n,
        sim.plant.mm.n,
        sim.plant.ms.n,
        sim.plant.ss.n,
        sim.plant.sm.n,
    ]
    .into_iter()
    .max()
    .unwrap_or(0);
    macro_rules! go {
        ($n:literal) => {
            if let Some(fl) = FastLoop::<$n>::new(sim, &p)? {
                let mut sum = 0.0;
                for sc in scenarios {
                    sum += fl.run(sc).itae;
                }
                return Ok(sum / scenarios.len() as f64);
            }
        };
    }
    match max_order {
        0..=2 => go!(2),
        3 => go!(3),
        4 => go!(4),
        _ => {}
    }
    sim.fitness_reference(v, scenarios)
}

// ------------------------------------------------------------ lane batching

/// Candidates evaluated together by [`LaneLoop`].
pub const LANES: usize = 4;

/// One fractional operator for L candidates, structure of arrays. Lanes
/// without a fractional part get identity sections (b0 = 1, b1 = a1 = 0,
/// gain 1), which leave every value unchanged, so each lane computes exactly
/// what its scalar operator does.
#[derive(Debug, Clone, Copy)]
struct FracL<const L: usize> {
    /// Per stage and lane: 0 none, 1 backward difference, -1 trapezoid.
    mode: [[i8; L]; MAX_INT_STAGES],
    ts: f64,
    gain: [f64; L],
    n: usize,
    b0: [[f64; L]; MAX_SECTIONS],
    b1: [[f64; L]; MAX_SECTIONS],
    a1: [[f64; L]; MAX_SECTIONS],
}

#[derive(Debug, Clone, Copy)]
struct FracStL<const L: usize> {
    started: bool,
    prev_in: [[f64; L]; MAX_INT_STAGES],
    prev_out: [[f64; L]; MAX_INT_STAGES],
    s: [[f64; L]; MAX_SECTIONS],
}

impl<const L: usize> FracStL<L> {
    const ZERO: Self = FracStL {
        started: false,
        prev_in: [[0.0; L]; MAX_INT_STAGES],
        prev_out: [[0.0; L]; MAX_INT_STAGES],
        s: [[0.0; L]; MAX_SECTIONS],
    };
}

impl<const L: usize> FracL<L> {
    fn from(ops: [&Frac; L]) -> FracL<L> {
        let n = ops.iter().map(|o| o.n).max().unwrap_or(0);
        let mut f = FracL {
            mode: [[0; L]; MAX_INT_STAGES],
            ts: ops[0].ts,
            gain: [1.0; L],
            n,
            b0: [[1.0; L]; MAX_SECTIONS],
            b1: [[0.0; L]; MAX_SECTIONS],
            a1: [[0.0; L]; MAX_SECTIONS],
        };
        for (l, o) in ops.iter().enumerate() {
            let stages = o.int_order.unsigned_abs() as usize;
            for st in 0..stages.min(MAX_INT_STAGES) {
                f.mode[st][l] = o.int_order.signum() as i8;
            }
            if o.n > 0 {
                f.gain[l] = o.gain;
                for k in 0..o.n {
                    f.b0[k][l] = o.b0[k];
                    f.b1[k][l] = o.b1[k];
                    f.a1[k][l] = o.a1[k];
                }
            }
        }
        f
    }

    #[inline(always)]
    fn step(&self, st: &mut FracStL<L>, x: [f64; L]) -> [f64; L] {
        let mut v = x;
        for s in 0..MAX_INT_STAGES {
            for l in 0..L {
                let m = self.mode[s][l];
                if m > 0 {
                    let prev = if st.started { st.prev_in[s][l] } else { v[l] };
                    st.prev_in[s][l] = v[l];
                    v[l] = (v[l] - prev) / self.ts;
                } else if m < 0 {
                    let y = st.prev_out[s][l] + 0.5 * self.ts * (v[l] + st.prev_in[s][l]);
                    st.prev_in[s][l] = v[l];
                    st.prev_out[s][l] = y;
                    v[l] = y;
                }
            }
        }
        st.started = true;
        if self.n > 0 {
            for l in 0..L {
                v[l] *= self.gain[l];
            }
            let n = self.n.min(MAX_SECTIONS);
            for k in 0..n {
                let (b0, b1, a1, s) = (&self.b0[k], &self.b1[k], &self.a1[k], &mut st.s[k]);
                for l in 0..L {
                    let y = b0[l] * v[l] + s[l];
                    s[l] = b1[l] * v[l] - a1[l] * y;
                    v[l] = y;
                }
            }
        }
        v
    }
}

#[derive(Debug, Clone, Copy)]
struct AxisL<const L: usize> {
    ke: [f64; L],
    kde: [f64; L],
    alpha: [f64; L],
    beta: [f64; L],
    e_scale: f64,
    de_scale: f64,
    u_scale: f64,
    u_max: f64,
    d: FracL<L>,
    i: FracL<L>,
    flc: Fuzzy,
}

impl<const L: usize> AxisL<L> {
    fn from(axes: [&Axis; L]) -> AxisL<L> {
        AxisL {
            ke: axes.map(|a| a.ke),
            kde: axes.map(|a| a.kde),
            alpha: axes.map(|a| a.alpha),
            beta: axes.map(|a| a.beta),
            e_scale: axes[0].e_scale,
            de_scale: axes[0].de_scale,
            u_scale: axes[0].u_scale,
            u_max: axes[0].u_max,
            d: FracL::from(axes.map(|a| &a.d)),
            i: FracL::from(axes.map(|a| &a.i)),
            flc: axes[0].flc,
        }
    }

    #[inline(always)]
    fn step(&self, d: &mut FracStL<L>, i: &mut FracStL<L>, e: [f64; L]) -> [f64; L] {
        let de = self.d.step(d, e);
        let mut c = [0.0; L];
        for l in 0..L {
            let en = self.ke[l] * e[l] / self.e_scale;
            let den = self.kde[l] * de[l] / self.de_scale;
            c[l] = self.flc.eval(en, den);
        }
        let ic = self.i.step(i, c);
        let mut u = [0.0; L];
        for l in 0..L {
            let v = self.u_scale * (self.alpha[l] * c[l] + self.beta[l] * ic[l]);
            u[l] = if v.is_nan() {
                v
            } else {
                v.clamp(-self.u_max, self.u_max)
            };
        }
        u
    }
}

/// L candidates in one closed loop (structure of arrays across candidates,
/// so the compiler vectorises the plant and the filter sections). Each lane
/// computes exactly what [`FastLoop::run`] computes for its candidate.
#[derive(Debug, Clone)]
pub struct LaneLoop<const N: usize, const L: usize> {
    plant: [Siso<N>; 5],
    axes: [AxisL<L>; 3],
    sync: Sync,
    kc: [f64; L],
    ts: f64,
    abort: f64,
}

impl<const N: usize, const L: usize> LaneLoop<N, L> {
    pub fn new(loops: [&FastLoop<N>; L]) -> LaneLoop<N, L> {
        let f = loops[0];
        LaneLoop {
            plant: f.plant,
            axes: [0, 1, 2].map(|a| AxisL::from(loops.map(|l| &l.axes[a]))),
            sync: f.sync,
            kc: loops.map(|l| l.kc),
            ts: f.ts,
            abort: f.abort,
        }
    }

    /// Every metric (but contour errors) of each lane.
    pub fn run(&self, sc: &Scenario) -> [Metrics; L] {
        self.run_k::<true>(sc)
    }

    /// Only each lane's contour ITAE (the fitness's term), bit-identical to
    /// `run(sc)[l].itae`; skips the ATE/TESD and maxima accumulators.
    pub fn run_itae(&self, sc: &Scenario) -> [f64; L] {
        self.run_k::<false>(sc).map(|m| m.itae)
    }

    fn run_k<const FULL: bool>(&self, sc: &Scenario) -> [Metrics; L] {
        let [px, pmm, pms, pss, psm] = &self.plant;
        let mut x = [[[0.0f64; L]; N]; 5];
        let mut fs = [FracStL::<L>::ZERO; 6];
        let r = &sc.reference;
        let n = r.rx.len();
        let (x0, y0) = (r.rx[0], r.ry[0]);
        let ts = self.ts;
        let abort = self.abort;
        let mut acc: [Accumulator; L] = std::array::from_fn(|_| Accumulator::new());
        let mut stopped: [Option<usize>; L] = [None; L];
        let mut alive = L;
        let out = |p: &Siso<N>, s: &[[f64; L]; N]| {
            let mut y = [0.0; L];
            for i in 0..N {
                for l in 0..L {
                    y[l] += p.c[i] * s[i][l];
                }
            }
            y
        };
        let adv = |p: &Siso<N>, s: &mut [[f64; L]; N], u: &[f64; L]| {
            let mut t = [[0.0; L]; N];
            for (i, ti) in t.iter_mut().enumerate() {
                // One row for all lanes in a register-sized accumulator.
                let mut acc: [f64; L] = std::array::from_fn(|l| p.bd[i] * u[l]);
                for (j, sj) in s.iter().enumerate() {
                    let a = p.ad[i][j];
                    for l in 0..L {
                        acc[l] += a * sj[l];
                    }
                }
                *ti = acc;
            }
            *s = t;
        };
        for (k, (&rx, &ry)) in r.rx.iter().zip(&r.ry).enumerate() {
            let t = k as f64 * ts;
            let dx = out(px, &x[0]);
            let (dm1, dm2) = (out(pmm, &x[1]), out(psm, &x[4]));
            let (ds1, ds2) = (out(pms, &x[2]), out(pss, &x[3]));
            let mut ex = [0.0; L];
            let mut em = [0.0; L];
            let mut es = [0.0; L];
            let mut esync = [0.0; L];
            let mut in_m = [0.0; L];
            let mut in_s = [0.0; L];
            for l in 0..L {
                let (xx, ym, ys) = (x0 + dx[l], y0 + (dm1[l] + dm2[l]), y0 + (ds1[l] + ds2[l]));
                ex[l] = rx - xx;
                em[l] = ry - ym;
                es[l] = ry - ys;
                esync[l] = ym - ys;
                (in_m[l], in_s[l]) = match self.sync {
                    Sync::Parallel => (em[l], es[l]),
                    Sync::MasterSlave => (em[l], esync[l]),
                    Sync::CrossCoupled => {
                        (em[l] - self.kc[l] * esync[l], es[l] + self.kc[l] * esync[l])
                    }
                };
            }
            let [f0, f1, f2, f3, f4, f5] = &mut fs;
            let ux = self.axes[0].step(f0, f1, ex);
            let um = self.axes[1].step(f2, f3, in_m);
            let us = self.axes[2].step(f4, f5, in_s);
            for l in 0..L {
                if stopped[l].is_some() {
                    continue;
                }
                let bad = !(ex[l].abs() <= abort
                    && em[l].abs() <= abort
                    && es[l].abs() <= abort
                    && esync[l].abs() <= abort)
                    || !(ux[l].is_finite() && um[l].is_finite() && us[l].is_finite());
                if bad {
                    stopped[l] = Some(k);
                    alive -= 1;
                } else {
                    if FULL {
                        acc[l].add(t, ex[l], em[l], es[l], esync[l]);
                    } else {
                        acc[l].add_itae(t, ex[l], em[l], es[l], esync[l]);
                    }
                }
            }
            if alive == 0 {
                break;
            }
            let [sx, smm, sms, sss, ssm] = &mut x;
            adv(px, sx, &ux);
            adv(pmm, smm, &um);
            adv(pms, sms, &um);
            adv(pss, sss, &us);
            adv(psm, ssm, &us);
        }
        std::array::from_fn(|l| acc[l].finish(ts, n, stopped[l]))
    }
}

fn max_order(sim: &Simulator) -> usize {
    let p = &sim.plant;
    [p.x.n, p.mm.n, p.ms.n, p.ss.n, p.sm.n]
        .into_iter()
        .max()
        .unwrap_or(0)
}

/// Fitness of `LANES` rows together; `None` when a row needs another path.
fn lanes_fitness<const N: usize>(
    sim: &Simulator,
    rows: &[f64],
    dim: usize,
    scenarios: &[Scenario],
) -> Result<Option<[f64; LANES]>> {
    let mut loops = Vec::with_capacity(LANES);
    for v in rows.chunks(dim) {
        let p = Params::from_vector(v)?;
        match FastLoop::<N>::new(sim, &p)? {
            Some(f) => loops.push(f),
            None => return Ok(None),
        }
    }
    let refs: [&FastLoop<N>; LANES] = std::array::from_fn(|l| &loops[l]);
    let lanes = LaneLoop::<N, LANES>::new(refs);
    let mut sum = [0.0; LANES];
    for sc in scenarios {
        let itae = lanes.run_itae(sc);
        for l in 0..LANES {
            sum[l] += itae[l];
        }
    }
    Ok(Some(sum.map(|s| s / scenarios.len() as f64)))
}

/// Eq. 29's fitness of every row of a row-major population: groups of
/// [`LANES`] rows on the lane-batched loop, the rest one by one; in
/// parallel with rayon's order-preserving map. Bit-identical to evaluating
/// each row with [`Simulator::fitness_reference`].
pub fn fitness_batch(
    sim: &Simulator,
    pop: &[f64],
    dim: usize,
    scenarios: &[Scenario],
) -> Vec<Result<f64>> {
    use rayon::prelude::*;
    let order = max_order(sim);
    pop.par_chunks(LANES * dim)
        .flat_map_iter(|chunk| {
            let lanes = if chunk.len() == LANES * dim {
                match order {
                    0..=2 => lanes_fitness::<2>(sim, chunk, dim, scenarios),
                    3 => lanes_fitness::<3>(sim, chunk, dim, scenarios),
                    4 => lanes_fitness::<4>(sim, chunk, dim, scenarios),
                    _ => Ok(None),
                }
            } else {
                Ok(None)
            };
            let out: Vec<Result<f64>> = match lanes {
                Ok(Some(f)) => f.into_iter().map(Ok).collect(),
                _ => chunk
                    .chunks(dim)
                    .map(|v| fitness(sim, v, scenarios))
                    .collect(),
            };
            out
        })
        .collect()
}
