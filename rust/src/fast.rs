//! The fast closed loops used for fitness evaluation.
//!
//! Same arithmetic as the reference path in `sim.rs` (per candidate and
//! axis, the same IEEE operations in the same order, so results are
//! bit-identical; tests check it on random parameters, contours and
//! configs), arranged for speed:
//!
//! - everything the sample loop touches lives in fixed-size arrays: the
//!   plant order is a const generic (each model is zero-padded to the
//!   largest order, which leaves its output unchanged), the fractional
//!   operators' sections live inline, and the loop allocates nothing;
//! - the axis controllers run as lanes of one structure-of-arrays [`Bank`]:
//!   the three axes of one candidate in [`FastLoop`], the three axes of
//!   [`LANES`] candidates in [`LaneLoop`]; the fuzzy controller and the
//!   integer stages are branch-free so the lanes vectorise;
//! - each loop is compiled for the baseline target and again with AVX2, and
//!   the best the CPU runs is chosen at run time ([`Isa`]).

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

/// A plant model for L lanes: the same coefficients, each repeated across
/// the lanes, so every product takes its coefficient as a vector operand
/// (one load) rather than a broadcast the compiler keeps in a register.
#[derive(Debug, Clone, Copy)]
struct SisoL<const N: usize, const L: usize> {
    ad: [[[f64; L]; N]; N],
    bd: [[f64; L]; N],
    c: [[f64; L]; N],
}

impl<const N: usize, const L: usize> SisoL<N, L> {
    fn from(p: &Siso<N>) -> Self {
        SisoL {
            ad: p.ad.map(|row| row.map(|a| [a; L])),
            bd: p.bd.map(|b| [b; L]),
            c: p.c.map(|c| [c; L]),
        }
    }

    /// [`Siso::output`] per lane.
    #[inline(always)]
    fn output(&self, x: &[[f64; L]; N]) -> [f64; L] {
        let mut y = [0.0; L];
        for i in 0..N {
            for l in 0..L {
                y[l] += self.c[i][l] * x[i][l];
            }
        }
        y
    }

    /// [`Siso::advance`] per lane.
    #[inline(always)]
    fn advance(&self, x: &mut [[f64; L]; N], u: &[f64; L]) {
        let mut t = [[0.0; L]; N];
        for (i, ti) in t.iter_mut().enumerate() {
            let mut acc: [f64; L] = std::array::from_fn(|l| self.bd[i][l] * u[l]);
            for (j, xj) in x.iter().enumerate() {
                for l in 0..L {
                    acc[l] += self.ad[i][j][l] * xj[l];
                }
            }
            *ti = acc;
        }
        *x = t;
    }
}

/// One fractional operator's data, as `FracOp` holds it, inline.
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
}

/// One axis's controller data, as `AxisController` holds it.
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
}

// ------------------------------------------------------------ instruction sets

/// The instruction set the fast loops run with. The loops are compiled
/// twice, for the baseline target and with AVX2 enabled, and the faster one
/// available is chosen at run time. Both execute the same IEEE operations
/// (Rust never fuses a multiply and an add into an FMA on its own), so the
/// results are bit-identical whichever runs; the AVX2 build only packs four
/// lanes in one register where the baseline packs two.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// The target's baseline (SSE2 on x86_64).
    Baseline,
    /// x86_64 with AVX2.
    Avx2,
}

impl Isa {
    /// The best instruction set this CPU runs, unless the environment
    /// variable `GANTRY_RS_ISA=baseline` asks for the baseline. Read once.
    pub fn detect() -> Isa {
        static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *ISA.get_or_init(|| {
            let forced = std::env::var("GANTRY_RS_ISA").ok();
            if forced.as_deref() != Some("baseline") && Isa::Avx2.available() {
                Isa::Avx2
            } else {
                Isa::Baseline
            }
        })
    }

    /// Whether this CPU runs code compiled for `self`.
    pub fn available(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Avx2 => false,
        }
    }
}

/// Whether to take the AVX2 copy of a loop.
#[inline]
fn use_avx2(isa: Isa) -> bool {
    isa == Isa::Avx2 && Isa::Avx2.available()
}

// ------------------------------------------------------------ controller banks

/// All ones when `b`, else zero: a mask for [`select`].
#[inline(always)]
fn mask(b: bool) -> u64 {
    (b as u64).wrapping_neg()
}

/// `a` where `m` is all ones, `b` where it is zero: a bitwise select, which
/// keeps every bit of the chosen value (NaNs and signed zeros included) and
/// vectorises where a branch per lane would not.
#[inline(always)]
fn select(m: u64, a: f64, b: f64) -> f64 {
    f64::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}

/// [`select`] when `SEL`, a branch otherwise: the same value either way.
/// Selects suit the lane-batched loop (throughput-bound, they vectorise);
/// branches suit the scalar loop (latency-bound, and the conditions are
/// predictable, so a branch adds no latency where a select does).
#[inline(always)]
fn choose<const SEL: bool>(m: u64, a: f64, b: f64) -> f64 {
    if SEL {
        select(m, a, b)
    } else if m != 0 {
        a
    } else {
        b
    }
}

/// L fractional operators in structure-of-arrays form. Every lane computes
/// exactly what its scalar operator (and the reference `FracOp::step`)
/// computes: each integer stage evaluates both the backward difference and
/// the trapezoid and keeps the one the lane's stage uses (or neither), and a
/// lane without a fractional part keeps its input of the sections.
#[derive(Debug, Clone, Copy)]
struct FracL<const L: usize> {
    /// Per stage and lane, as select masks (all ones or zero): backward
    /// difference / trapezoid (neither: the stage passes its input).
    diff: [[u64; L]; MAX_INT_STAGES],
    trap: [[u64; L]; MAX_INT_STAGES],
    /// Stages some lane uses (a prefix of the stages).
    stages: usize,
    ts: f64,
    /// Select mask: the lane has a fractional part.
    has_sec: [u64; L],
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
            diff: [[0; L]; MAX_INT_STAGES],
            trap: [[0; L]; MAX_INT_STAGES],
            stages: 0,
            ts: ops[0].ts,
            has_sec: [0; L],
            gain: [1.0; L],
            n,
            b0: [[1.0; L]; MAX_SECTIONS],
            b1: [[0.0; L]; MAX_SECTIONS],
            a1: [[0.0; L]; MAX_SECTIONS],
        };
        for (l, o) in ops.iter().enumerate() {
            let stages = (o.int_order.unsigned_abs() as usize).min(MAX_INT_STAGES);
            f.stages = f.stages.max(stages);
            for st in 0..stages {
                f.diff[st][l] = mask(o.int_order > 0);
                f.trap[st][l] = mask(o.int_order < 0);
            }
            if o.n > 0 {
                f.has_sec[l] = u64::MAX;
                f.gain[l] = o.gain;
                // Fewer sections than the widest lane: identity sections
                // (b0 = 1, b1 = a1 = 0) after this lane's own.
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
    fn step<const SEL: bool>(&self, st: &mut FracStL<L>, x: [f64; L]) -> [f64; L] {
        let mut v = x;
        let started = mask(st.started);
        let half_ts = 0.5 * self.ts;
        for s in 0..self.stages.min(MAX_INT_STAGES) {
            let (pin, pout) = (&mut st.prev_in[s], &mut st.prev_out[s]);
            let (diff, trap) = (&self.diff[s], &self.trap[s]);
            for l in 0..L {
                let x = v[l];
                let prev = choose::<SEL>(started, pin[l], x);
                let d = (x - prev) / self.ts;
                let y = pout[l] + half_ts * (x + pin[l]);
                pin[l] = x;
                pout[l] = y;
                v[l] = choose::<SEL>(diff[l], d, choose::<SEL>(trap[l], y, x));
            }
        }
        st.started = true;
        if self.n > 0 {
            let pre = v;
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
            for l in 0..L {
                v[l] = choose::<SEL>(self.has_sec[l], v[l], pre[l]);
            }
        }
        v
    }
}

/// L independent axis controllers (the reference `AxisController::step`,
/// operation for operation, per lane), structure of arrays: the three axes
/// of one candidate in the scalar loop (`Bank<4>`, one spare lane), the
/// three axes of [`LANES`] candidates in the lane-batched loop (`Bank<12>`).
#[derive(Debug, Clone, Copy)]
struct Bank<const L: usize> {
    ke: [f64; L],
    kde: [f64; L],
    alpha: [f64; L],
    beta: [f64; L],
    e_scale: [f64; L],
    de_scale: [f64; L],
    u_scale: [f64; L],
    u_max: [f64; L],
    d: FracL<L>,
    i: FracL<L>,
    flc: Fuzzy,
}

#[derive(Debug, Clone, Copy)]
struct BankSt<const L: usize> {
    d: FracStL<L>,
    i: FracStL<L>,
}

impl<const L: usize> BankSt<L> {
    const ZERO: Self = BankSt {
        d: FracStL::ZERO,
        i: FracStL::ZERO,
    };
}

impl<const L: usize> Bank<L> {
    /// The fuzzy configuration is the run's, shared by every lane.
    fn from(axes: [&Axis; L]) -> Bank<L> {
        Bank {
            ke: axes.map(|a| a.ke),
            kde: axes.map(|a| a.kde),
            alpha: axes.map(|a| a.alpha),
            beta: axes.map(|a| a.beta),
            e_scale: axes.map(|a| a.e_scale),
            de_scale: axes.map(|a| a.de_scale),
            u_scale: axes.map(|a| a.u_scale),
            u_max: axes.map(|a| a.u_max),
            d: FracL::from(axes.map(|a| &a.d)),
            i: FracL::from(axes.map(|a| &a.i)),
            flc: axes[0].flc,
        }
    }

    #[inline(always)]
    fn step<const SEL: bool>(&self, st: &mut BankSt<L>, e: [f64; L]) -> [f64; L] {
        let de = self.d.step::<SEL>(&mut st.d, e);
        let mut en = [0.0; L];
        let mut den = [0.0; L];
        for l in 0..L {
            en[l] = self.ke[l] * e[l] / self.e_scale[l];
            den[l] = self.kde[l] * de[l] / self.de_scale[l];
        }
        let c = self.flc.eval_lanes(&en, &den);
        let ic = self.i.step::<SEL>(&mut st.i, c);
        let mut u = [0.0; L];
        for l in 0..L {
            let v = self.u_scale[l] * (self.alpha[l] * c[l] + self.beta[l] * ic[l]);
            // The reference's `clamp` as two choices; a NaN fails both
            // comparisons and passes through, as there.
            let (lo, hi) = (-self.u_max[l], self.u_max[l]);
            let w = choose::<SEL>(mask(v < lo), lo, v);
            u[l] = choose::<SEL>(mask(w > hi), hi, w);
        }
        u
    }
}

// ------------------------------------------------------------ scalar loop

/// A candidate prepared for the fast loop; `run` allocates nothing.
#[derive(Debug, Clone)]
pub struct FastLoop<const N: usize> {
    plant: [Siso<N>; 5],
    axes: [Axis; 3],
    /// The three axes as lanes 0..3 of one bank (lane 3 repeats X and is
    /// ignored).
    bank: Bank<4>,
    sync: Sync,
    kc: f64,
    ts: f64,
    abort: f64,
    isa: Isa,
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
            bank: Bank::from([&ax, &am, &asl, &ax]),
            sync: cfg.sync,
            kc: p.kc.unwrap_or(cfg.kc),
            ts: cfg.ts,
            abort: cfg.abort_error,
            isa: Isa::detect(),
        }))
    }

    /// The same loop run with instruction set `isa` (where the CPU has it);
    /// the results are the same bits.
    pub fn with_isa(mut self, isa: Isa) -> Self {
        self.isa = isa;
        self
    }

    /// Closed loop on one contour: the reference `Simulator::run` without a
    /// trace (contour errors NaN), bit for bit.
    pub fn run(&self, sc: &Scenario) -> Metrics {
        #[cfg(target_arch = "x86_64")]
        if use_avx2(self.isa) {
            // SAFETY: the CPU reports AVX2.
            return unsafe { self.run_avx2(sc) };
        }
        self.run_baseline(sc)
    }

    // Each copy of the loop is its own function: inlined into callers, the
    // loop body made release builds of the tests and benches take minutes.
    #[inline(never)]
    fn run_baseline(&self, sc: &Scenario) -> Metrics {
        self.run_impl(sc)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    fn run_avx2(&self, sc: &Scenario) -> Metrics {
        self.run_impl(sc)
    }

    #[inline(always)]
    fn run_impl(&self, sc: &Scenario) -> Metrics {
        let [px, pmm, pms, pss, psm] = &self.plant;
        let mut x = [[0.0f64; N]; 5];
        let mut bs = BankSt::<4>::ZERO;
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
            let [ux, um, us, _] = self.bank.step::<false>(&mut bs, [ex, in_m, in_s, ex]);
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

/// Eq. 29's fitness of one vector: its contours run side by side as the
/// lanes of one [`LaneLoop`] where the config allows, on the reference path
/// otherwise. Bit-identical either way.
pub fn fitness(sim: &Simulator, v: &[f64], scenarios: &[Scenario]) -> Result<f64> {
    if v.is_empty() || scenarios.is_empty() {
        return sim.fitness_reference(v, scenarios);
    }
    batch(sim, v, v.len(), scenarios, false)
        .pop()
        .expect("one row gives one result")
}

// ------------------------------------------------------------ lane batching

/// Candidates evaluated together by [`LaneLoop`].
pub const LANES: usize = 4;
const L: usize = LANES;
/// Controller lanes of a [`LaneLoop`]: three axes per candidate.
const BANK: usize = 3 * LANES;

/// L candidates in one closed loop (structure of arrays across candidates,
/// so the compiler vectorises the plant, the filters and the fuzzy
/// controllers), all on one contour ([`LaneLoop::run`]) or each on its own
/// ([`LaneLoop::run_each`]). Each lane computes exactly what
/// [`FastLoop::run`] computes for its candidate and contour.
#[derive(Debug, Clone)]
pub struct LaneLoop<const N: usize> {
    plant: [SisoL<N, L>; 5],
    /// The three axes of the `LANES` candidates as one bank: lanes
    /// `a * LANES + c` hold axis `a` (x, ym, ys) of candidate `c`.
    bank: Bank<BANK>,
    sync: Sync,
    kc: [f64; L],
    ts: f64,
    abort: f64,
    isa: Isa,
}

impl<const N: usize> LaneLoop<N> {
    pub fn new(loops: [&FastLoop<N>; L]) -> LaneLoop<N> {
        let f = loops[0];
        LaneLoop {
            plant: f.plant.map(|p| SisoL::from(&p)),
            bank: Bank::from(std::array::from_fn(|j| &loops[j % L].axes[j / L])),
            sync: f.sync,
            kc: loops.map(|l| l.kc),
            ts: f.ts,
            abort: f.abort,
            isa: f.isa,
        }
    }

    /// The same loop run with instruction set `isa` (where the CPU has it);
    /// the results are the same bits.
    pub fn with_isa(mut self, isa: Isa) -> Self {
        self.isa = isa;
        self
    }

    /// Every metric (but contour errors) of each lane, all on contour `sc`.
    pub fn run(&self, sc: &Scenario) -> [Metrics; L] {
        self.run_each([sc; L])
    }

    /// Every metric (but contour errors) of each lane, lane `l` on contour
    /// `scs[l]` (the contours may differ in length: a lane that reaches the
    /// end of its reference stops accumulating, as its scalar run would end).
    pub fn run_each(&self, scs: [&Scenario; L]) -> [Metrics; L] {
        self.run_isa::<true>(scs)
    }

    /// Only each lane's contour ITAE (the fitness's term), bit-identical to
    /// `run(sc)[l].itae`; skips the ATE/TESD and maxima accumulators.
    pub fn run_itae(&self, sc: &Scenario) -> [f64; L] {
        self.run_itae_each([sc; L])
    }

    /// [`LaneLoop::run_itae`] with lane `l` on contour `scs[l]`.
    pub fn run_itae_each(&self, scs: [&Scenario; L]) -> [f64; L] {
        self.run_isa::<false>(scs).map(|m| m.itae)
    }

    fn run_isa<const FULL: bool>(&self, scs: [&Scenario; L]) -> [Metrics; L] {
        // Lanes on one contour (most groups of a population) broadcast its
        // reference; lanes on several gather theirs.
        if scs.iter().all(|s| std::ptr::eq(*s, scs[0])) {
            self.run_on::<FULL, true>(scs)
        } else {
            self.run_on::<FULL, false>(scs)
        }
    }

    fn run_on<const FULL: bool, const SAME: bool>(&self, scs: [&Scenario; L]) -> [Metrics; L] {
        #[cfg(target_arch = "x86_64")]
        if use_avx2(self.isa) {
            // SAFETY: the CPU reports AVX2.
            return unsafe { self.run_avx2::<FULL, SAME>(scs) };
        }
        self.run_baseline::<FULL, SAME>(scs)
    }

    #[inline(never)]
    fn run_baseline<const FULL: bool, const SAME: bool>(
        &self,
        scs: [&Scenario; L],
    ) -> [Metrics; L] {
        self.run_k::<FULL, SAME>(scs)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    fn run_avx2<const FULL: bool, const SAME: bool>(&self, scs: [&Scenario; L]) -> [Metrics; L] {
        self.run_k::<FULL, SAME>(scs)
    }

    /// The loop; with `SAME`, every lane is on `scs[0]`.
    #[inline(always)]
    fn run_k<const FULL: bool, const SAME: bool>(&self, scs: [&Scenario; L]) -> [Metrics; L] {
        let [px, pmm, pms, pss, psm] = &self.plant;
        let mut x = [[[0.0f64; L]; N]; 5];
        let mut bs = BankSt::<BANK>::ZERO;
        let refs = scs.map(|sc| &sc.reference);
        // Samples per lane (every reference has at least one).
        let len = refs.map(|r| r.rx.len().min(r.ry.len()));
        let last = len.map(|n| n - 1);
        let n_max = if SAME {
            len[0]
        } else {
            len.into_iter().max().unwrap_or(0)
        };
        let x0 = refs.map(|r| r.rx[0]);
        let y0 = refs.map(|r| r.ry[0]);
        let ts = self.ts;
        let abort = self.abort;
        let mut acc: [Accumulator; L] = std::array::from_fn(|_| Accumulator::new());
        // ITAE sums of the fitness-only run, per error and lane.
        let mut itae = [[0.0f64; L]; 4];
        // Select masks: all ones while the lane runs (it has neither stopped
        // nor reached the end of its reference).
        let mut live = [u64::MAX; L];
        let mut stopped: [Option<usize>; L] = [None; L];
        let mut alive = L;
        // The next sample at which some lane's reference has ended.
        let mut next_end = len.into_iter().min().unwrap_or(0);
        for k in 0..n_max {
            if k == next_end {
                for l in 0..L {
                    if len[l] == k && live[l] != 0 {
                        live[l] = 0;
                        alive -= 1;
                    }
                }
                if alive == 0 {
                    break;
                }
                next_end = len.into_iter().filter(|&n| n > k).min().unwrap_or(n_max);
            }
            let (rx, ry) = if SAME {
                let r = refs[0];
                ([r.rx[k]; L], [r.ry[k]; L])
            } else {
                // A lane past its end repeats its last sample (its results
                // are no longer recorded).
                let at: [usize; L] = std::array::from_fn(|l| k.min(last[l]));
                // SAFETY: at[l] <= last[l] < the length of both of lane l's
                // reference arrays.
                unsafe {
                    (
                        std::array::from_fn(|l| *refs[l].rx.get_unchecked(at[l])),
                        std::array::from_fn(|l| *refs[l].ry.get_unchecked(at[l])),
                    )
                }
            };
            let t = k as f64 * ts;
            let dx = px.output(&x[0]);
            let (dm1, dm2) = (pmm.output(&x[1]), psm.output(&x[4]));
            let (ds1, ds2) = (pms.output(&x[2]), pss.output(&x[3]));
            let mut ex = [0.0; L];
            let mut em = [0.0; L];
            let mut es = [0.0; L];
            let mut esync = [0.0; L];
            let mut in_m = [0.0; L];
            let mut in_s = [0.0; L];
            for l in 0..L {
                let (xx, ym, ys) = (
                    x0[l] + dx[l],
                    y0[l] + (dm1[l] + dm2[l]),
                    y0[l] + (ds1[l] + ds2[l]),
                );
                ex[l] = rx[l] - xx;
                em[l] = ry[l] - ym;
                es[l] = ry[l] - ys;
                esync[l] = ym - ys;
                (in_m[l], in_s[l]) = match self.sync {
                    Sync::Parallel => (em[l], es[l]),
                    Sync::MasterSlave => (em[l], esync[l]),
                    Sync::CrossCoupled => {
                        (em[l] - self.kc[l] * esync[l], es[l] + self.kc[l] * esync[l])
                    }
                };
            }
            let mut e = [0.0; BANK];
            e[..L].copy_from_slice(&ex);
            e[L..2 * L].copy_from_slice(&in_m);
            e[2 * L..].copy_from_slice(&in_s);
            let u = self.bank.step::<true>(&mut bs, e);
            let ux: [f64; L] = std::array::from_fn(|l| u[l]);
            let um: [f64; L] = std::array::from_fn(|l| u[L + l]);
            let us: [f64; L] = std::array::from_fn(|l| u[2 * L + l]);
            let mut bad = [false; L];
            let mut any_bad = false;
            for l in 0..L {
                bad[l] = !(ex[l].abs() <= abort
                    && em[l].abs() <= abort
                    && es[l].abs() <= abort
                    && esync[l].abs() <= abort)
                    || !(ux[l].is_finite() && um[l].is_finite() && us[l].is_finite());
                any_bad |= bad[l] & (live[l] != 0);
            }
            if any_bad {
                for l in 0..L {
                    if bad[l] && live[l] != 0 {
                        live[l] = 0;
                        stopped[l] = Some(k);
                        alive -= 1;
                    }
                }
                if alive == 0 {
                    break;
                }
            }
            if FULL {
                for l in 0..L {
                    if live[l] != 0 {
                        acc[l].add(t, ex[l], em[l], es[l], esync[l]);
                    }
                }
            } else {
                // The accumulator's ITAE sums, lane-wise; a stopped lane adds
                // nothing (selected, not multiplied, so a NaN stays out).
                for (sum, e) in itae.iter_mut().zip([&ex, &em, &es, &esync]) {
                    for l in 0..L {
                        let w = t * e[l].abs();
                        sum[l] += select(live[l], w, 0.0);
                    }
                }
            }
            let [sx, smm, sms, sss, ssm] = &mut x;
            px.advance(sx, &ux);
            pmm.advance(smm, &um);
            pms.advance(sms, &um);
            pss.advance(sss, &us);
            psm.advance(ssm, &us);
        }
        std::array::from_fn(|l| {
            if !FULL {
                // The loop only ends early once every lane has stopped or
                // ended, so a lane that never stopped recorded all its samples.
                let samples = stopped[l].unwrap_or(len[l]);
                acc[l] = Accumulator::from_itae([0, 1, 2, 3].map(|j| itae[j][l]), samples);
            }
            acc[l].finish(ts, len[l], stopped[l])
        })
    }
}

fn max_order(sim: &Simulator) -> usize {
    let p = &sim.plant;
    [p.x.n, p.mm.n, p.ms.n, p.ss.n, p.sm.n]
        .into_iter()
        .max()
        .unwrap_or(0)
}

/// `f` on each `size`-chunk of `items`, in order; with rayon's
/// order-preserving map when `par`.
fn map_chunks<T: std::marker::Sync, R: Send>(
    items: &[T],
    size: usize,
    par: bool,
    f: impl Fn(&[T]) -> R + std::marker::Sync + Send,
) -> Vec<R> {
    use rayon::prelude::*;
    if par {
        items.par_chunks(size).map(f).collect()
    } else {
        items.chunks(size).map(f).collect()
    }
}

/// Eq. 29's fitness of each row of a row-major `(rows, dim)` population.
fn batch(
    sim: &Simulator,
    pop: &[f64],
    dim: usize,
    scenarios: &[Scenario],
    par: bool,
) -> Vec<Result<f64>> {
    match max_order(sim) {
        0..=2 => batch_n::<2>(sim, pop, dim, scenarios, par),
        3 => batch_n::<3>(sim, pop, dim, scenarios, par),
        4 => batch_n::<4>(sim, pop, dim, scenarios, par),
        _ => map_chunks(pop, dim, par, |v| sim.fitness_reference(v, scenarios)),
    }
}

/// [`batch`] for plant order `N`. The work items are the (row, contour)
/// pairs, contour by contour, run [`LANES`] at a time on the lane loop (so a
/// group needs no padding unless rows x contours is not a multiple of
/// `LANES`; the last group repeats its last pair, whose result is dropped).
/// Each row's contour ITAEs are then summed in contour order and divided by
/// their number, as [`Simulator::fitness_reference`] does. A row the fast
/// loop cannot take (too many sections) runs on the reference path; a row
/// with invalid parameters gives its error.
fn batch_n<const N: usize>(
    sim: &Simulator,
    pop: &[f64],
    dim: usize,
    scenarios: &[Scenario],
    par: bool,
) -> Vec<Result<f64>> {
    let loops: Vec<Result<Option<FastLoop<N>>>> = map_chunks(pop, dim, par, |v| {
        FastLoop::<N>::new(sim, &Params::from_vector(v)?)
    });
    // Rows on the fast path, and each row's index among them.
    let mut fast: Vec<&FastLoop<N>> = Vec::with_capacity(loops.len());
    let index: Vec<Option<usize>> = loops
        .iter()
        .map(|l| match l {
            Ok(Some(f)) => {
                fast.push(f);
                Some(fast.len() - 1)
            }
            _ => None,
        })
        .collect();
    let m = fast.len();
    // Pair p = j * m + i: contour j of fast row i.
    let pairs: Vec<(usize, usize)> = (0..scenarios.len())
        .flat_map(|j| (0..m).map(move |i| (i, j)))
        .collect();
    let itae: Vec<[f64; LANES]> = map_chunks(&pairs, LANES, par, |g| {
        let pick = |l: usize| g[l.min(g.len() - 1)];
        let lanes = LaneLoop::new(std::array::from_fn(|l| fast[pick(l).0]));
        lanes.run_itae_each(std::array::from_fn(|l| &scenarios[pick(l).1]))
    });
    let mut sums = vec![0.0f64; m];
    for j in 0..scenarios.len() {
        for (i, sum) in sums.iter_mut().enumerate() {
            let p = j * m + i;
            *sum += itae[p / LANES][p % LANES];
        }
    }
    let count = scenarios.len() as f64;
    let rows: Vec<(usize, &[f64])> = pop.chunks(dim).enumerate().collect();
    map_chunks(&rows, 1, par, |r| {
        let (row, v) = r[0];
        match (&loops[row], index[row]) {
            (Err(e), _) => Err(e.clone()),
            (Ok(_), Some(i)) => Ok(sums[i] / count),
            (Ok(None), None) => sim.fitness_reference(v, scenarios),
            (Ok(Some(_)), None) => unreachable!("every fast row has an index"),
        }
    })
}

/// Eq. 29's fitness of every row of a row-major population on the
/// lane-batched loop, in parallel with rayon's order-preserving maps
/// (deterministic for any thread count). Bit-identical to evaluating each
/// row with [`Simulator::fitness_reference`].
pub fn fitness_batch(
    sim: &Simulator,
    pop: &[f64],
    dim: usize,
    scenarios: &[Scenario],
) -> Vec<Result<f64>> {
    if dim == 0 || scenarios.is_empty() {
        return map_chunks(pop, dim.max(1), true, |v| {
            sim.fitness_reference(v, scenarios)
        });
    }
    batch(sim, pop, dim, scenarios, true)
}
