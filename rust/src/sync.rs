//! Synchronisation architectures: how the three axis errors become the two
//! Y controllers' inputs. Adding an architecture is a variant here and its
//! arm in [`Sync::inputs`].

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Sync {
    /// Both Y carriages track r_y with their own FOFPID (the paper's scheme).
    #[default]
    Parallel,
    /// The slave's controller acts on `y_M - y_S`.
    MasterSlave,
    /// Master input `e_M - kc e_sync`, slave input `e_S + kc e_sync`.
    CrossCoupled,
}

impl Sync {
    /// The master's and the slave's controller inputs from the master and
    /// slave tracking errors and the sync error `e_sync = y_M - y_S`; `kc`
    /// is the cross-coupling gain (unused by the other architectures).
    #[inline(always)]
    pub fn inputs(self, kc: f64, em: f64, es: f64, esync: f64) -> (f64, f64) {
        match self {
            Sync::Parallel => (em, es),
            Sync::MasterSlave => (em, esync),
            Sync::CrossCoupled => (em - kc * esync, es + kc * esync),
        }
    }
}
