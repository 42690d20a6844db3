//! The controller side of the closed loop, one sample at a time: what a
//! servo loop (or a user's own plant model, or a hardware-in-the-loop rig)
//! runs around its measurements. It is the loop's own step ([`super::step`])
//! without the plant: the same operations in the same order, so replaying a
//! simulated run's references and measured positions gives its voltages to
//! the bit.

use super::step::{self, Candidate};
use crate::config::{Config, Sync};
use crate::controller::{AxisState, Params};
use crate::error::Result;

/// The three axis controllers of one parameter vector under one config,
/// with their running state.
#[derive(Debug, Clone)]
pub struct Stream {
    cand: Candidate,
    state: [AxisState; 3],
    sync: Sync,
    abort: f64,
    /// Samples stepped since the last reset.
    samples: u64,
    /// The first sample at which the divergence rule tripped, if any.
    tripped: Option<u64>,
}

impl Stream {
    /// The controllers of `p` under `cfg`, in the state every simulated
    /// run starts from.
    pub fn new(cfg: &Config, p: &Params) -> Result<Stream> {
        let cand = Candidate::new(cfg, p)?;
        Ok(Stream {
            state: cand.axes.each_ref().map(|a| a.state()),
            cand,
            sync: cfg.sync,
            abort: cfg.abort_error,
            samples: 0,
            tripped: None,
        })
    }

    /// Back to the state a run starts from.
    pub fn reset(&mut self) {
        self.state = self.cand.axes.each_ref().map(|a| a.state());
        self.samples = 0;
        self.tripped = None;
    }

    /// One sample: the references `r = (rx, ry)` and the measured positions
    /// `y = (x, y_M, y_S)` (um) give the saturated voltages (x, master,
    /// slave) and whether the simulator's divergence rule trips here (some
    /// error beyond the config's `abort_error`, a NaN, or a voltage that is
    /// not finite: the simulator stops at such a sample, a real loop should
    /// switch its drives off).
    #[inline]
    pub fn step(&mut self, r: [f64; 2], y: [f64; 3]) -> ([f64; 3], bool) {
        let s = step::sample_at(self.sync, self.cand.kc, r, y);
        let [cx, cm, cs] = &self.cand.axes;
        let [sx, sm, ss] = &mut self.state;
        let u = [cx.step(sx, s.ex), cm.step(sm, s.in_m), cs.step(ss, s.in_s)];
        let tripped = step::diverged(self.abort, &s, u);
        if tripped && self.tripped.is_none() {
            self.tripped = Some(self.samples);
        }
        self.samples += 1;
        (u, tripped)
    }

    pub fn samples(&self) -> u64 {
        self.samples
    }

    pub fn tripped(&self) -> Option<u64> {
        self.tripped
    }

    /// The cross-coupling gain the controllers mix the Y errors with.
    pub fn kc(&self) -> f64 {
        self.cand.kc
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::{Scenario, Simulator, Trace};

    #[test]
    fn replaying_a_run_gives_its_voltages_to_the_bit() {
        for sync in [Sync::Parallel, Sync::MasterSlave, Sync::CrossCoupled] {
            let cfg = Config {
                sync,
                duration: 2.0,
                ..Config::default()
            };
            let sim = Simulator::new(&cfg).unwrap();
            let p = crate::presets::paper("GWO").unwrap();
            let sc = Scenario::named("heart", &cfg).unwrap();
            let mut tr = Trace::default();
            sim.run(&p, &sc, Some(&mut tr)).unwrap();
            let mut s = Stream::new(&cfg, &p).unwrap();
            for pass in 0..2 {
                for k in 0..tr.t.len() {
                    let (u, tripped) = s.step([tr.rx[k], tr.ry[k]], [tr.x[k], tr.ym[k], tr.ys[k]]);
                    let want = [tr.ux[k], tr.uym[k], tr.uys[k]];
                    assert_eq!(u.map(f64::to_bits), want.map(f64::to_bits), "{sync:?} {k}");
                    assert!(!tripped);
                }
                assert_eq!(s.samples(), tr.t.len() as u64, "pass {pass}");
                s.reset();
            }
        }
    }

    #[test]
    fn the_divergence_rule_trips_at_its_first_sample_and_stays_said() {
        let cfg = Config::default();
        let p = crate::presets::paper("IWO").unwrap();
        let mut s = Stream::new(&cfg, &p).unwrap();
        assert!(!s.step([0.0, 0.0], [0.0; 3]).1);
        assert!(s.step([cfg.abort_error * 2.0, 0.0], [0.0; 3]).1);
        assert!(!s.step([0.0, 0.0], [0.0; 3]).1);
        assert!(s.step([0.0, 0.0], [f64::NAN, 0.0, 0.0]).1);
        assert_eq!((s.tripped(), s.samples()), (Some(1), 4));
        s.reset();
        assert_eq!((s.tripped(), s.samples()), (None, 0));
    }
}
