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
    /// The measurement noise of every run on this contour (x, ym, ys; um),
    /// when the config's realism has noise.
    pub noise: Option<Arc<[Vec<f64>; 3]>>,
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
        let n = reference.rx.len().min(reference.ry.len());
        Ok(Scenario {
            name: name.to_string(),
            curve: curve.clone(),
            reference: Arc::new(reference),
            ts: cfg.ts,
            noise: cfg.realism.noise(curve, n).map(Arc::new),
            projector: Arc::new(Projector::new(curve, 128)),
        })
    }

    /// The paper's contour `name` (any case) in the config's variant; the
    /// scenario carries the canonical lower-case name.
    pub fn named(name: &str, cfg: &Config) -> Result<Scenario> {
        let c = crate::contours::contour(name, cfg.contour_variant)?;
        Scenario::new(&name.trim().to_ascii_lowercase(), &c, cfg)
    }

    /// Samples of the reference.
    pub fn n(&self) -> usize {
        self.reference.rx.len().min(self.reference.ry.len())
    }

    /// The start point, where every carriage rests at k = 0.
    pub fn start(&self) -> [f64; 2] {
        [self.reference.rx[0], self.reference.ry[0]]
    }

    /// Distance from each point of a trajectory to the curve: the same
    /// distances as projecting point by point, each search seeded by the
    /// previous point's answer.
    pub fn contour_errors<'a>(
        &'a self,
        qs: impl IntoIterator<Item = [f64; 2]> + 'a,
    ) -> impl Iterator<Item = f64> + 'a {
        self.projector.project_sequence(qs).map(|(d, _)| d)
    }
}

/// Scenarios kept for reuse, keyed by the identity of their curve (an
/// `Arc<Nurbs>`, held by the entry so that its address is not reused), all
/// under one config. Bounded: at most `max_entries` entries, and all stores
/// together at most [`STORE_BYTES`] of sampled references; a scenario past
/// either bound is built and returned but not kept.
#[derive(Debug)]
pub struct ScenarioStore {
    entries: std::sync::Mutex<Vec<StoreEntry>>,
    max_entries: usize,
}

#[derive(Debug)]
struct StoreEntry {
    curve: Arc<Nurbs>,
    scenario: Scenario,
    bytes: usize,
}

/// Bytes of sampled references all stores may keep together.
pub const STORE_BYTES: usize = 512 << 20;

static STORED_BYTES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

impl ScenarioStore {
    pub fn new(max_entries: usize) -> ScenarioStore {
        ScenarioStore {
            entries: std::sync::Mutex::new(Vec::new()),
            max_entries,
        }
    }

    /// The scenario of `curve` under `cfg` (which must be the config every
    /// call on this store passes), named `name`; built on first use.
    pub fn get(&self, curve: &Arc<Nurbs>, name: &str, cfg: &Config) -> Result<Scenario> {
        let found = self.entries.lock().ok().and_then(|e| {
            e.iter()
                .find(|x| Arc::ptr_eq(&x.curve, curve))
                .map(|x| x.scenario.clone())
        });
        let mut sc = match found {
            Some(sc) => sc,
            None => {
                let sc = Scenario::new(name, curve, cfg)?;
                self.keep(curve, &sc);
                sc
            }
        };
        sc.name = name.to_string();
        Ok(sc)
    }

    fn keep(&self, curve: &Arc<Nurbs>, sc: &Scenario) {
        use std::sync::atomic::Ordering::SeqCst;
        let r = &sc.reference;
        let bytes = 8 * (r.u.len() + r.rx.len() + r.ry.len());
        let Ok(mut e) = self.entries.lock() else {
            return;
        };
        if e.len() >= self.max_entries {
            return;
        }
        if STORED_BYTES.fetch_add(bytes, SeqCst) + bytes > STORE_BYTES {
            STORED_BYTES.fetch_sub(bytes, SeqCst);
            return;
        }
        e.push(StoreEntry {
            curve: curve.clone(),
            scenario: sc.clone(),
            bytes,
        });
    }

    /// Scenarios kept.
    pub fn len(&self) -> usize {
        self.entries.lock().map(|e| e.len()).unwrap_or(0)
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes all stores keep together.
    pub fn stored_bytes() -> usize {
        STORED_BYTES.load(std::sync::atomic::Ordering::SeqCst)
    }
}

impl Drop for ScenarioStore {
    fn drop(&mut self) {
        if let Ok(e) = self.entries.get_mut() {
            let bytes: usize = e.iter().map(|x| x.bytes).sum();
            STORED_BYTES.fetch_sub(bytes, std::sync::atomic::Ordering::SeqCst);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn store_reuses_by_curve_identity_and_stays_bounded() {
        let cfg = Config {
            duration: 0.5,
            ..Config::default()
        };
        let star = Arc::new(crate::contours::contour("star", cfg.contour_variant).unwrap());
        let copy = Arc::new((*star).clone());
        let store = ScenarioStore::new(2);
        let before = ScenarioStore::stored_bytes();
        let a = store.get(&star, "a", &cfg).unwrap();
        let b = store.get(&star, "b", &cfg).unwrap();
        assert_eq!(store.len(), 1);
        assert!(
            Arc::ptr_eq(&a.reference, &b.reference),
            "reused, not rebuilt"
        );
        assert_eq!((a.name.as_str(), b.name.as_str()), ("a", "b"));
        let c = store.get(&copy, "c", &cfg).unwrap();
        assert_eq!(store.len(), 2);
        assert_eq!(c.reference.rx, a.reference.rx);
        let circle = Arc::new(crate::contours::contour("circle", cfg.contour_variant).unwrap());
        store.get(&circle, "d", &cfg).unwrap();
        assert_eq!(store.len(), 2, "past max_entries: built, not kept");
        assert!(ScenarioStore::stored_bytes() >= before + 2 * 8 * 3 * 501);
        drop(store);
        // No other test in this binary keeps scenarios: the count is exact.
        assert_eq!(ScenarioStore::stored_bytes(), before, "released on drop");
    }
}
