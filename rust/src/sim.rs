//! The sampled-data closed loop of the three-motor gantry (SPEC section 8).

use crate::config::{Config, Sync};
use crate::controller::{AxisController, Params};
use crate::error::Result;
use crate::metrics::{Accumulator, Metrics};
use crate::nurbs::{Nurbs, Projector};
use crate::plant::{DiscretePlant, PlantState};
use crate::trajectory::{build_reference, Reference, TimeLawSpec};
use rayon::prelude::*;

/// One contour, sampled for one config: the reference and a projector for
/// contour errors. Built once, shared by every candidate.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub curve: Nurbs,
    pub reference: Reference,
    pub ts: f64,
    projector: Projector,
}

impl Scenario {
    pub fn new(name: &str, curve: &Nurbs, cfg: &Config) -> Result<Scenario> {
        let spec = TimeLawSpec {
            law: cfg.time_law,
            duration: cfg.duration,
            feed: cfg.feed,
            ramp: cfg.ramp,
        };
        let reference = build_reference(curve, &spec, cfg.ts)?;
        Ok(Scenario {
            name: name.to_string(),
            curve: curve.clone(),
            reference,
            ts: cfg.ts,
            projector: Projector::new(curve, 128),
        })
    }

    /// Build the paper's contour `name` in the config's variant.
    pub fn named(name: &str, cfg: &Config) -> Result<Scenario> {
        let c = crate::contours::contour(name, cfg.contour_variant)?;
        Scenario::new(name, &c, cfg)
    }

    pub fn n(&self) -> usize {
        self.reference.rx.len()
    }

    /// Distance from `q` to the curve.
    pub fn contour_error(&self, q: [f64; 2]) -> f64 {
        self.projector.project(q).0
    }
}

/// Recorded signals of one run (SPEC section 12 column names).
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

    pub fn columns(&self) -> [(&'static str, &Vec<f64>); 13] {
        [
            ("t", &self.t),
            ("rx", &self.rx),
            ("ry", &self.ry),
            ("x", &self.x),
            ("ym", &self.ym),
            ("ys", &self.ys),
            ("ex", &self.ex),
            ("eym", &self.eym),
            ("eys", &self.eys),
            ("esync", &self.esync),
            ("ux", &self.ux),
            ("uym", &self.uym),
            ("uys", &self.uys),
        ]
    }
}

/// Config plus the discretised plant; cheap to share across threads.
#[derive(Debug, Clone)]
pub struct Simulator {
    pub cfg: Config,
    pub plant: DiscretePlant,
}

impl Simulator {
    pub fn new(cfg: &Config) -> Result<Simulator> {
        cfg.validate()?;
        Ok(Simulator {
            cfg: cfg.clone(),
            plant: cfg.plant.discretise(cfg.ts),
        })
    }

    /// Scenarios for the named paper contours.
    pub fn scenarios(&self, names: &[&str]) -> Result<Vec<Scenario>> {
        names
            .iter()
            .map(|n| Scenario::named(n, &self.cfg))
            .collect()
    }

    /// Closed-loop run on one contour. With `trace` the signals are recorded
    /// and the contour error computed; without it only the fitness-relevant
    /// metrics are (contour errors are NaN).
    pub fn run(&self, p: &Params, sc: &Scenario, mut trace: Option<&mut Trace>) -> Result<Metrics> {
        let cfg = &self.cfg;
        let ctl = [
            AxisController::new(&p.axes[0], cfg.axes.x, cfg, "x")?,
            AxisController::new(&p.axes[1], cfg.axes.ym, cfg, "ym")?,
            AxisController::new(&p.axes[2], cfg.axes.ys, cfg, "ys")?,
        ];
        let mut st = [ctl[0].state(), ctl[1].state(), ctl[2].state()];
        let kc = p.kc.unwrap_or(cfg.kc);
        let mut plant = PlantState::new(&self.plant);
        let r = &sc.reference;
        let n = r.rx.len();
        let (x0, y0) = (r.rx[0], r.ry[0]);
        let ts = cfg.ts;
        let abort = cfg.abort_error;
        let want_ce = trace.is_some();
        if let Some(tr) = trace.as_deref_mut() {
            *tr = Trace::with_capacity(n);
        }
        let mut acc = Accumulator::new();
        let mut stopped = None;
        for k in 0..n {
            let t = k as f64 * ts;
            // 1. measure
            let (dx, dm, ds) = plant.outputs(&self.plant);
            let (x, ym, ys) = (x0 + dx, y0 + dm, y0 + ds);
            // 2. errors and controller inputs
            let (rx, ry) = (r.rx[k], r.ry[k]);
            let ex = rx - x;
            let em = ry - ym;
            let es = ry - ys;
            let esync = ym - ys;
            let (in_m, in_s) = match cfg.sync {
                Sync::Parallel => (em, es),
                Sync::MasterSlave => (em, esync),
                Sync::CrossCoupled => (em - kc * esync, es + kc * esync),
            };
            // 3. controllers
            let ux = ctl[0].step(&mut st[0], ex);
            let um = ctl[1].step(&mut st[1], in_m);
            let us = ctl[2].step(&mut st[2], in_s);
            let bad = !(ex.abs() <= abort
                && em.abs() <= abort
                && es.abs() <= abort
                && esync.abs() <= abort)
                || !(ux.is_finite() && um.is_finite() && us.is_finite());
            if bad {
                stopped = Some(k);
                break;
            }
            // 4. record
            acc.add(t, ex, em, es, esync);
            if let Some(tr) = trace.as_deref_mut() {
                tr.t.push(t);
                tr.rx.push(rx);
                tr.ry.push(ry);
                tr.x.push(x);
                tr.ym.push(ym);
                tr.ys.push(ys);
                tr.ex.push(ex);
                tr.eym.push(em);
                tr.eys.push(es);
                tr.esync.push(esync);
                tr.ux.push(ux);
                tr.uym.push(um);
                tr.uys.push(us);
            }
            // 5. advance the plant with u held
            plant.advance(&self.plant, ux, um, us);
        }
        if want_ce {
            if let Some(tr) = trace.as_deref() {
                for i in 0..tr.t.len() {
                    let q = [tr.x[i], 0.5 * (tr.ym[i] + tr.ys[i])];
                    acc.add_contour_error(sc.contour_error(q));
                }
            }
        }
        Ok(acc.finish(ts, n, stopped))
    }

    /// Fitness of eq. 29: mean contour ITAE over `scenarios`, on the fast
    /// path ([`crate::fast`]) where the config allows; bit-identical to
    /// [`Simulator::fitness_reference`].
    pub fn fitness(&self, v: &[f64], scenarios: &[Scenario]) -> Result<f64> {
        crate::fast::fitness(self, v, scenarios)
    }

    /// Fitness of eq. 29 by the plain reference loop ([`Simulator::run`]).
    pub fn fitness_reference(&self, v: &[f64], scenarios: &[Scenario]) -> Result<f64> {
        let p = Params::from_vector(v)?;
        let mut sum = 0.0;
        for sc in scenarios {
            sum += self.run(&p, sc, None)?.itae;
        }
        Ok(sum / scenarios.len() as f64)
    }

    /// Fitness of every row of a row-major `(rows, dim)` population, in
    /// parallel with rayon's order-preserving map (deterministic for any
    /// thread count: each value is computed by the same sequential code),
    /// on the lane-batched fast path ([`crate::fast::fitness_batch`]).
    pub fn fitness_batch(
        &self,
        pop: &[f64],
        dim: usize,
        scenarios: &[Scenario],
    ) -> Vec<Result<f64>> {
        crate::fast::fitness_batch(self, pop, dim, scenarios)
    }

    /// [`Simulator::fitness_batch`] by the reference loop, row by row.
    pub fn fitness_batch_reference(
        &self,
        pop: &[f64],
        dim: usize,
        scenarios: &[Scenario],
    ) -> Vec<Result<f64>> {
        pop.par_chunks(dim)
            .map(|v| self.fitness_reference(v, scenarios))
            .collect()
    }
}
