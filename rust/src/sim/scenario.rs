//! One contour sampled for one config: what every closed-loop run on it
//! shares.

use crate::config::Config;
use crate::error::Result;
use crate::nurbs::{Nurbs, Projector};
use crate::trajectory::{build_reference, Reference, TimeLawSpec};
use std::sync::Arc;

/// The reference of one contour under one config and a projector for
/// contour errors. Built once, shared by every candidate; a clone shares the
/// sampled reference and the projector.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub curve: Nurbs,
    pub reference: Arc<Reference>,
    pub ts: f64,
    projector: Arc<Projector>,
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
            reference: Arc::new(reference),
            ts: cfg.ts,
            projector: Arc::new(Projector::new(curve, 128)),
        })
    }

    /// The paper's contour `name` in the config's variant.
    pub fn named(name: &str, cfg: &Config) -> Result<Scenario> {
        let c = crate::contours::contour(name, cfg.contour_variant)?;
        Scenario::new(name, &c, cfg)
    }

    /// Samples of the reference.
    pub fn n(&self) -> usize {
        self.reference.rx.len().min(self.reference.ry.len())
    }

    /// The start point, where every carriage rests at k = 0.
    pub fn start(&self) -> [f64; 2] {
        [self.reference.rx[0], self.reference.ry[0]]
    }

    /// Distance from `q` to the curve.
    pub fn contour_error(&self, q: [f64; 2]) -> f64 {
        self.projector.project(q).0
    }
}
