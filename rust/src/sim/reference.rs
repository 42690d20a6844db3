//! The reference closed loop: plain, one candidate on one contour, with an
//! optional full trace. Every fast path is tested against it bit for bit.

use super::scenario::Scenario;
use super::step::{self, Candidate};
use crate::config::Config;
use crate::controller::Params;
use crate::error::Result;
use crate::metrics::{Accumulator, Metrics};
use crate::plant::{DiscretePlant, PlantState};

/// Recorded signals of one run (the trace columns users rely on).
#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub t: Vec<f64>,
    pub rx: Vec<f64>,
    pub ry: Vec<f64>,
    pub x: Vec<f64>,
    pub ym: Vec<f64>,
    pub ys: Vec<f64>,
    pub ex: Vec<f64>,
    pub eym: Vec<f64>,
    pub eys: Vec<f64>,
    pub esync: Vec<f64>,
    pub ux: Vec<f64>,
    pub uym: Vec<f64>,
    pub uys: Vec<f64>,
}

pub const TRACE_COLUMNS: [&str; 13] = [
    "t", "rx", "ry", "x", "ym", "ys", "ex", "eym", "eys", "esync", "ux", "uym", "uys",
];

impl Trace {
    fn with_capacity(n: usize) -> Trace {
        let v = || Vec::with_capacity(n);
        Trace {
            t: v(),
            rx: v(),
            ry: v(),
            x: v(),
            ym: v(),
            ys: v(),
            ex: v(),
            eym: v(),
            eys: v(),
            esync: v(),
            ux: v(),
            uym: v(),
            uys: v(),
        }
    }

    /// The columns in [`TRACE_COLUMNS`] order.
    pub fn columns(&self) -> [(&'static str, &Vec<f64>); 13] {
        let c = [
            &self.t,
            &self.rx,
            &self.ry,
            &self.x,
            &self.ym,
            &self.ys,
            &self.ex,
            &self.eym,
            &self.eys,
            &self.esync,
            &self.ux,
            &self.uym,
            &self.uys,
        ];
        std::array::from_fn(|i| (TRACE_COLUMNS[i], c[i]))
    }

    fn push(&mut self, t: f64, r: [f64; 2], s: &step::Sample, u: [f64; 3]) {
        let values = [
            t, r[0], r[1], s.x, s.ym, s.ys, s.ex, s.em, s.es, s.esync, u[0], u[1], u[2],
        ];
        let cols = [
            &mut self.t,
            &mut self.rx,
            &mut self.ry,
            &mut self.x,
            &mut self.ym,
            &mut self.ys,
            &mut self.ex,
            &mut self.eym,
            &mut self.eys,
            &mut self.esync,
            &mut self.ux,
            &mut self.uym,
            &mut self.uys,
        ];
        for (col, v) in cols.into_iter().zip(values) {
            col.push(v);
        }
    }
}

/// One closed-loop run of `p` on `sc`. With `trace` the signals are recorded
/// and the contour errors computed; without it they are NaN.
pub fn run(
    cfg: &Config,
    plant: &DiscretePlant,
    p: &Params,
    sc: &Scenario,
    mut trace: Option<&mut Trace>,
) -> Result<Metrics> {
    let c = Candidate::new(cfg, p)?;
    let [cx, cm, cs] = &c.axes;
    let mut st = c.axes.each_ref().map(|a| a.state());
    let mut plant_state = PlantState::new(plant);
    let r = &sc.reference;
    let n = r.rx.len();
    let start = sc.start();
    if let Some(tr) = trace.as_deref_mut() {
        *tr = Trace::with_capacity(n);
    }
    let mut acc = Accumulator::new(cfg.u_max);
    let mut stopped = None;
    let real = &cfg.realism;
    let (measures, acts) = (real.measures(), real.acts());
    let noise = sc.noise.as_deref();
    let mut rst = crate::realism::RealismState::default();
    for k in 0..n {
        let t = k as f64 * cfg.ts;
        let rk = [r.rx[k], r.ry[k]];
        let (dx, dm, ds) = plant_state.outputs(plant);
        let p = step::positions(start, [dx, dm, ds]);
        let pm = if measures {
            step::measured(real, p, noise, k)
        } else {
            p
        };
        let s = step::sample_at(cfg.sync, c.kc, rk, pm);
        let u = [
            cx.step(&mut st[0], s.ex),
            cm.step(&mut st[1], s.in_m),
            cs.step(&mut st[2], s.in_s),
        ];
        if step::diverged(cfg.abort_error, &s, u) {
            stopped = Some(k);
            break;
        }
        acc.add(t, s.ex, s.em, s.es, s.esync, u);
        if let Some(tr) = trace.as_deref_mut() {
            tr.push(t, rk, &s, u);
        }
        let v = if acts {
            real.applied(u, &mut rst, t, p, cfg.u_max)
        } else {
            u
        };
        plant_state.advance(plant, v[0], v[1], v[2]);
    }
    if let Some(tr) = trace.as_deref() {
        let qs = (0..tr.t.len()).map(|i| [tr.x[i], 0.5 * (tr.ym[i] + tr.ys[i])]);
        for d in sc.contour_errors(qs) {
            acc.add_contour_error(d);
        }
    }
    Ok(acc.finish(cfg.ts, n, stopped, &cfg.objective))
}
