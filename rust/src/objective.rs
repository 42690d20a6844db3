//! What the optimisers minimise: the paper's ITAE (eq. 29, the default), or
//! ITAE plus the control effort, or ITAE under effort and sync constraints
//! (docs/objectives.md).
//!
//! Every objective is a contour term `J_c` computed from the running sums of
//! one run ([`Sums`]), and the fitness is the mean of `J_c` over the
//! contours, as eq. 29 is the mean of the contour ITAEs. Each term of `J_c`
//! is a non-decreasing function of sums that only grow, with the contour's
//! full sample count `n` as the denominator, so `J_c` evaluated on the sums
//! of the first samples bounds the final value from below, and early
//! abandoning stays exact under every objective ([`Objective::bound`]).

use crate::error::{Error, Result};
use crate::metrics::{contour_itae, divergence_penalty, Sums, PENALTY_FLOOR};
use serde::{Deserialize, Serialize};

/// The largest contour term of a run that ends under the effort and
/// constrained objectives: below [`PENALTY_FLOOR`], the least divergence
/// penalty.
pub const FINISHED_CAP: f64 = 0.999 * PENALTY_FLOOR;

/// Which terms the contour objective has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ObjectiveKind {
    /// The paper's contour ITAE (eq. 20 and 29) alone.
    #[default]
    Itae,
    /// ITAE plus `du_weight` times the sum over the axes of RMS du, plus
    /// `u_weight` times the sum over the axes of RMS u.
    Effort,
    /// [`ObjectiveKind::Effort`] plus `penalty` times the relative violation
    /// of each limit (`max_du_rms`, `max_saturation` per axis; `max_sync`).
    Constrained,
}

impl ObjectiveKind {
    /// The names users write, in the order documented.
    pub const NAMES: [&'static str; 3] = ["itae", "effort", "constrained"];

    pub fn name(self) -> &'static str {
        match self {
            ObjectiveKind::Itae => "itae",
            ObjectiveKind::Effort => "effort",
            ObjectiveKind::Constrained => "constrained",
        }
    }

    /// The kind named `s` (one of [`ObjectiveKind::NAMES`]).
    /// An objective by name, in any case (`Effort` is `effort`).
    pub fn parse(s: &str) -> Result<ObjectiveKind> {
        match s.trim().to_ascii_lowercase().as_str() {
            "itae" => Ok(ObjectiveKind::Itae),
            "effort" => Ok(ObjectiveKind::Effort),
            "constrained" => Ok(ObjectiveKind::Constrained),
            other => Err(Error::config(
                "objective.kind",
                format!(
                    "unknown objective {other:?}; valid: {}",
                    ObjectiveKind::NAMES.join(", ")
                ),
            )),
        }
    }
}

/// The default limits of `constrained` are 0.8 times the chatter
/// thresholds ([`crate::metrics::CHATTER_DU_RMS`],
/// [`crate::metrics::CHATTER_SATURATION`]): a static penalty's optimum sits
/// on its limit, a hair to either side, so limits at the thresholds
/// themselves leave about half the tuned controllers just past them; the
/// margin makes a tuned controller clear the deployability check.
pub const DEFAULT_MAX_DU_RMS: f64 = 0.04;
/// See [`DEFAULT_MAX_DU_RMS`].
pub const DEFAULT_MAX_SATURATION: f64 = 0.008;

/// The objective and its weights and limits (the config's `[objective]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Objective {
    pub kind: ObjectiveKind,
    /// Weight of the summed per-axis RMS du (per V per sample).
    pub du_weight: f64,
    /// Weight of the summed per-axis RMS u (per V).
    pub u_weight: f64,
    /// Largest RMS du of each axis (V per sample); 0: no limit.
    pub max_du_rms: f64,
    /// Largest fraction of samples at which each axis saturates; 0: no limit.
    pub max_saturation: f64,
    /// Largest |e_sync| (um); 0: no limit.
    pub max_sync: f64,
    /// Penalty per unit of relative violation, `max(0, g / g_max - 1)`.
    pub penalty: f64,
}

impl Default for Objective {
    fn default() -> Self {
        Objective {
            kind: ObjectiveKind::Itae,
            du_weight: 300.0,
            u_weight: 0.0,
            max_du_rms: DEFAULT_MAX_DU_RMS,
            max_saturation: DEFAULT_MAX_SATURATION,
            max_sync: 0.0,
            penalty: 1000.0,
        }
    }
}

impl Objective {
    /// The paper's objective with the other fields at their defaults.
    pub fn itae() -> Objective {
        Objective::default()
    }

    /// Whether the objective reads the effort sums (`u`, `du`, saturation,
    /// max sync): the fitness-only loop accumulates them only then.
    #[inline]
    pub fn needs_effort(&self) -> bool {
        self.kind != ObjectiveKind::Itae
    }

    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("du_weight", self.du_weight),
            ("u_weight", self.u_weight),
            ("max_du_rms", self.max_du_rms),
            ("max_saturation", self.max_saturation),
            ("max_sync", self.max_sync),
            ("penalty", self.penalty),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(Error::config(
                    format!("objective.{name}"),
                    format!("must be finite and >= 0, got {v:?}"),
                ));
            }
        }
        if self.max_saturation > 1.0 {
            return Err(Error::config(
                "objective.max_saturation",
                format!(
                    "is a fraction of samples, in [0, 1] (0: no limit), got {:?}",
                    self.max_saturation
                ),
            ));
        }
        Ok(())
    }

    /// The contour term `J_c` of a run of `n` samples with sums `s`, or
    /// the divergence penalty when it stopped at sample `k`
    /// (`stopped = Some(k)`). Under [`ObjectiveKind::Itae`] the same bits
    /// as the contour ITAE.
    #[inline]
    pub fn contour(&self, s: &Sums, n: usize, ts: f64, stopped: Option<usize>) -> f64 {
        if let Some(k) = stopped {
            return divergence_penalty(k, n);
        }
        let itae = contour_itae(s.itae, ts);
        // A run that ends is capped below every divergence penalty, so that
        // no weight (up to 1e308, or an infinite product) ranks a finished
        // run behind a diverged one.
        match self.kind {
            ObjectiveKind::Itae => itae,
            ObjectiveKind::Effort => (itae + self.effort_term(s, n)).min(FINISHED_CAP),
            ObjectiveKind::Constrained => {
                (itae + self.effort_term(s, n) + self.penalty_term(s, n)).min(FINISHED_CAP)
            }
        }
    }

    /// A lower bound on the final `J_c` of a run of `n` samples from the
    /// sums `partial` of its first samples (a run that has not stopped):
    /// the sums only grow and every term is non-decreasing in them, or the
    /// run diverges later and its penalty is at least [`PENALTY_FLOOR`].
    #[inline]
    pub fn bound(&self, partial: &Sums, n: usize, ts: f64) -> f64 {
        self.contour(partial, n, ts, None).min(PENALTY_FLOOR)
    }

    /// `du_weight * sum_a RMS du_a + u_weight * sum_a RMS u_a`.
    fn effort_term(&self, s: &Sums, n: usize) -> f64 {
        let n = n as f64;
        let mut e = 0.0;
        for a in 0..3 {
            e += self.du_weight * (s.du2[a] / n).sqrt() + self.u_weight * (s.u2[a] / n).sqrt();
        }
        e
    }

    /// `penalty` times the summed relative violations of the limits set.
    fn penalty_term(&self, s: &Sums, n: usize) -> f64 {
        let n = n as f64;
        let over = |g: f64, max: f64| {
            if max > 0.0 {
                (g / max - 1.0).max(0.0)
            } else {
                0.0
            }
        };
        let mut v = 0.0;
        for a in 0..3 {
            v += over((s.du2[a] / n).sqrt(), self.max_du_rms);
            v += over(s.sat[a] / n, self.max_saturation);
        }
        v += over(s.max_sync, self.max_sync);
        self.penalty * v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_limits_sit_below_the_chatter_thresholds() {
        let o = Objective::default();
        let (du, sat) = (
            crate::metrics::CHATTER_DU_RMS,
            crate::metrics::CHATTER_SATURATION,
        );
        assert!((o.max_du_rms / du - 0.8).abs() < 1e-12 && o.max_du_rms < du);
        assert!((o.max_saturation / sat - 0.8).abs() < 1e-12 && o.max_saturation < sat);
    }

    fn sums(scale: f64) -> Sums {
        Sums {
            itae: [1.0, 2.0, 3.0, 4.0].map(|v| v * scale),
            u2: [4.0, 9.0, 16.0].map(|v| v * scale),
            du2: [0.01, 0.04, 0.09].map(|v| v * scale),
            sat: [0.0, 5.0, 1.0].map(|v| v * scale),
            max_sync: 20.0 * scale,
        }
    }

    #[test]
    fn closed_forms() {
        let s = sums(1.0);
        let (n, ts) = (100, 0.5);
        let itae = (1.0 + 2.0 + 3.0 + 4.0) * ts / 4.0;
        let o = Objective::itae();
        assert_eq!(o.contour(&s, n, ts, None), itae);
        let o = Objective {
            kind: ObjectiveKind::Effort,
            du_weight: 10.0,
            u_weight: 1.0,
            ..Objective::default()
        };
        // RMS du: 0.01, 0.02, 0.03; RMS u: 0.2, 0.3, 0.4.
        let want = itae + 10.0 * 0.06 + 0.9;
        assert!((o.contour(&s, n, ts, None) - want).abs() < 1e-12);
        let o = Objective {
            kind: ObjectiveKind::Constrained,
            du_weight: 0.0,
            u_weight: 0.0,
            max_du_rms: 0.015,
            max_saturation: 0.02,
            max_sync: 10.0,
            penalty: 100.0,
        };
        // du: (0.02/0.015 - 1) + (0.03/0.015 - 1); saturation 5 % of 2 %
        // allowed: 1.5; sync 20 of 10: 1.
        let v = (0.02 / 0.015 - 1.0) + (0.03 / 0.015 - 1.0) + 1.5 + 1.0;
        assert!((o.contour(&s, n, ts, None) - (itae + 100.0 * v)).abs() < 1e-9);
        assert_eq!(o.contour(&s, n, ts, Some(10)), divergence_penalty(10, n));
    }

    #[test]
    fn bound_grows_with_the_sums() {
        for kind in [
            ObjectiveKind::Itae,
            ObjectiveKind::Effort,
            ObjectiveKind::Constrained,
        ] {
            let o = Objective {
                kind,
                ..Objective::default()
            };
            let mut last = 0.0;
            for k in 0..50 {
                let b = o.bound(&sums(k as f64 * 0.3), 100, 1e-3);
                assert!(b >= last, "{kind:?}");
                last = b;
            }
        }
    }

    #[test]
    fn huge_weights_never_rank_a_finished_run_behind_a_diverged_one() {
        let o = Objective {
            kind: ObjectiveKind::Effort,
            du_weight: 1e308,
            ..Objective::default()
        };
        let j = o.contour(&sums(1.0), 100, 1e-3, None);
        assert_eq!(j, FINISHED_CAP);
        assert!(j < o.contour(&sums(1.0), 100, 1e-3, Some(99)));
        assert!(o.bound(&sums(0.5), 100, 1e-3) <= j);
    }

    #[test]
    fn invalid_fields_named() {
        let o = Objective {
            du_weight: -1.0,
            ..Objective::default()
        };
        assert_eq!(o.validate().unwrap_err().field, "objective.du_weight");
        let o = Objective {
            max_saturation: 2.0,
            ..Objective::default()
        };
        assert_eq!(o.validate().unwrap_err().field, "objective.max_saturation");
        assert!(ObjectiveKind::parse("efort").is_err());
        assert_eq!(
            ObjectiveKind::parse(" Effort").unwrap(),
            ObjectiveKind::Effort
        );
    }
}
