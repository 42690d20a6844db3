//! Plant sets: the plants a controller should survive besides the one it
//! was tuned on.
//!
//! [`perturbed`] draws seeded relative perturbations of a gantry's five
//! models: each model's numerator (its gain `K`) times `g` and its poles
//! times `f`, `g` and
//! `f` drawn uniformly in `[1 - gain, 1 + gain]` and `[1 - poles, 1 +
//! poles]` for each model of each plant. Scaling every pole by `f` scales
//! the denominator's coefficient of `s^(n-k)` by `f^k` (the integrator stays
//! at the origin, a complex pair keeps its damping ratio): the bandwidth of
//! the motor and its load changes, its structure does not. A model that is
//! zero (the paper's cross-coupling models) stays zero.
//!
//! [`PlantSetConfig`] (the config's `[plant_set]`) makes the tuning robust:
//! the fitness is then each member plant's own fitness (eq. 29 on that
//! plant) combined over the set ([`Aggregate`]).

use crate::error::{Error, Result};
use crate::optim::Rng;
use crate::plant::{PlantConfig, TransferFunction};
use serde::{Deserialize, Serialize};

/// How a plant set's per-plant fitnesses combine into the fitness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Aggregate {
    /// Their mean, summed in member order.
    #[default]
    Mean,
    /// The largest.
    Worst,
    /// The conditional value at risk at `cvar_level`: the mean of the
    /// `K - floor(level K)` largest of the `K` (summed from the largest
    /// down; all `K` are the mean, summed in member order): the mean at
    /// level 0, the largest as the level nears 1.
    Cvar,
}

impl Aggregate {
    /// Its name in a config.
    pub fn name(self) -> &'static str {
        match self {
            Aggregate::Mean => "mean",
            Aggregate::Worst => "worst",
            Aggregate::Cvar => "cvar",
        }
    }
}

/// The plants a tuning must do well on (the config's `[plant_set]`): off
/// (the config's `plant` alone) unless it has members. Its members, in
/// order: the config's `plant` when `nominal`, the `plants` given, then
/// `perturbed` draws of [`perturbed`] around the config's `plant` (spreads
/// `gain_spread` and `pole_spread`, seed `seed`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantSetConfig {
    pub aggregate: Aggregate,
    /// CVaR's level in [0, 1) (with `aggregate = "cvar"`).
    pub cvar_level: f64,
    /// The config's own plant is the set's first member.
    pub nominal: bool,
    /// Plants given as they are (an identification's draws, say); left out
    /// of a written config when empty, so that `[[plant_set.plants]]`
    /// tables can be appended to it.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub plants: Vec<PlantConfig>,
    /// How many seeded perturbations of the config's plant join the set.
    pub perturbed: usize,
    pub gain_spread: f64,
    pub pole_spread: f64,
    pub seed: u64,
}

impl Default for PlantSetConfig {
    fn default() -> Self {
        PlantSetConfig {
            aggregate: Aggregate::Mean,
            cvar_level: 0.0,
            nominal: true,
            plants: Vec::new(),
            perturbed: 0,
            gain_spread: 0.2,
            pole_spread: 0.2,
            seed: 0,
        }
    }
}

impl PlantSetConfig {
    /// Whether the set is on: it has plants of its own (given or drawn).
    pub fn is_on(&self) -> bool {
        !self.plants.is_empty() || self.perturbed > 0
    }

    pub fn validate(&self) -> Result<()> {
        let l = self.cvar_level;
        if !(l.is_finite() && (0.0..1.0).contains(&l)) {
            return Err(Error::config(
                "plant_set.cvar_level",
                format!("must be in [0, 1), got {l:?}"),
            ));
        }
        if self.perturbed > MAX_PLANTS {
            return Err(Error::config(
                "plant_set.perturbed",
                format!("at most {MAX_PLANTS}, got {}", self.perturbed),
            ));
        }
        let n = self.plants.len() + self.perturbed + self.nominal as usize;
        if n > MAX_PLANTS {
            return Err(Error::config(
                "plant_set",
                format!(
                    "at most {MAX_PLANTS} members, got {n} ({}{} given, {} perturbed)",
                    if self.nominal {
                        "the nominal plant, "
                    } else {
                        ""
                    },
                    self.plants.len(),
                    self.perturbed
                ),
            ));
        }
        if !self.nominal && !self.is_on() {
            return Err(Error::config(
                "plant_set.nominal",
                "false leaves the set without a plant; give plants or perturbed (or keep it true)",
            ));
        }
        for (i, p) in self.plants.iter().enumerate() {
            p.validate().map_err(|e| {
                Error::plant(
                    format!(
                        "plant_set.plants[{i}].{}",
                        e.field.trim_start_matches("plant.")
                    ),
                    e.message,
                )
            })?;
        }
        for (field, v) in [
            ("plant_set.gain_spread", self.gain_spread),
            ("plant_set.pole_spread", self.pole_spread),
        ] {
            if !(v.is_finite() && (0.0..=0.9).contains(&v)) {
                return Err(Error::config(
                    field,
                    format!("a relative spread must be in [0, 0.9], got {v:?}"),
                ));
            }
        }
        Ok(())
    }

    /// The members around `base` (the config's plant), in order; empty when
    /// the set is off.
    pub fn members(&self, base: &PlantConfig) -> Result<Vec<PlantConfig>> {
        if !self.is_on() {
            return Ok(Vec::new());
        }
        let mut out = Vec::new();
        if self.nominal {
            out.push(base.clone());
        }
        out.extend(self.plants.iter().cloned());
        if self.perturbed > 0 {
            out.extend(
                perturbed(
                    base,
                    self.perturbed,
                    self.gain_spread,
                    self.pole_spread,
                    self.seed,
                )
                .map_err(|e| Error::plant(format!("plant_set.{}", e.field), e.message))?,
            );
        }
        Ok(out)
    }

    /// The per-plant fitnesses `f` (member order) combined (a NaN makes it
    /// NaN).
    pub fn aggregate(&self, f: &[f64]) -> f64 {
        aggregate(self.aggregate, self.cvar_level, f)
    }
}

/// `f` combined by `how` (CVaR at `level`); see [`Aggregate`].
///
/// Each aggregate is monotone in every member's value in IEEE arithmetic
/// (raising one member never lowers the result), which makes a lower bound
/// of each member's value a lower bound of the aggregate: what early
/// abandoning on a set relies on. The mean sums in member order; CVaR
/// below level `1/K` is that mean; above it CVaR sums its members from the
/// largest down, since a sum over whichever members are largest, taken in
/// member order, could round the other way.
pub fn aggregate(how: Aggregate, level: f64, f: &[f64]) -> f64 {
    if f.is_empty() || f.iter().any(|v| v.is_nan()) {
        return f64::NAN;
    }
    let k = f.len();
    let mean = || {
        let mut sum = 0.0;
        for v in f {
            sum += v;
        }
        sum / k as f64
    };
    match how {
        Aggregate::Mean => mean(),
        Aggregate::Worst => f.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        Aggregate::Cvar => {
            let m = cvar_count(level, k);
            if m == k {
                return mean();
            }
            // The m largest, from the largest down.
            let mut sorted = f.to_vec();
            sorted.sort_by(|a, b| b.total_cmp(a));
            let mut sum = 0.0;
            for v in &sorted[..m] {
                sum += v;
            }
            sum / m as f64
        }
    }
}

/// How many of `k` members CVaR at `level` keeps: `K - floor(level K)`,
/// which is `ceil((1 - level) K)` without the rounding of `1 - level`
/// (`1 - 0.7` is 0.30000000000000004).
pub fn cvar_count(level: f64, k: usize) -> usize {
    k.saturating_sub((level * k as f64).floor() as usize)
        .clamp(1, k.max(1))
}

/// The most plants one set holds.
pub const MAX_PLANTS: usize = 10_000;

/// `n` plants around `base`: see the module docs. Plant `k`'s draws are the
/// `10 k`-th to `(10 k + 9)`-th uniforms of the seed's stream (two per
/// model, in the order x, mm, ms, ss, sm), so a larger set begins with a
/// smaller one.
pub fn perturbed(
    base: &PlantConfig,
    n: usize,
    gain: f64,
    poles: f64,
    seed: u64,
) -> Result<Vec<PlantConfig>> {
    if !(1..=MAX_PLANTS).contains(&n) {
        return Err(Error::plant(
            "n",
            format!("must be from 1 to {MAX_PLANTS}, got {n}"),
        ));
    }
    for (field, v) in [("gain", gain), ("poles", poles)] {
        if !(v.is_finite() && (0.0..=0.9).contains(&v)) {
            return Err(Error::plant(
                field,
                format!("a relative spread must be in [0, 0.9], got {v}"),
            ));
        }
    }
    base.validate()?;
    let mut rng = Rng::new(seed);
    let mut draw = |spread: f64| 1.0 + spread * (2.0 * rng.uniform() - 1.0);
    let mut out = Vec::with_capacity(n);
    for _ in 0..n {
        let mut model = |tf: &TransferFunction| {
            let (g, f) = (draw(gain), draw(poles));
            scaled(tf, g, f)
        };
        let p = PlantConfig {
            x: model(&base.x),
            mm: model(&base.mm),
            ms: model(&base.ms),
            ss: model(&base.ss),
            sm: model(&base.sm),
        };
        p.validate()?;
        out.push(p);
    }
    Ok(out)
}

/// `tf` with its numerator times `g` (the gain `K` of `K / (s (s^2 + a1 s
/// + a0))`, zeros kept) and every pole times `f`.
fn scaled(tf: &TransferFunction, g: f64, f: f64) -> TransferFunction {
    TransferFunction {
        num: tf.num.iter().map(|b| g * b).collect(),
        den: tf
            .den
            .iter()
            .enumerate()
            .map(|(k, a)| a * f.powi(k as i32))
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cvar_runs_from_the_mean_to_the_worst() {
        let f = [3.0, 9.5, 1.25, 9.5, 7.0, 0.1, 2.0];
        let mean = aggregate(Aggregate::Mean, 0.0, &f);
        assert_eq!(mean.to_bits(), (f.iter().sum::<f64>() / 7.0).to_bits());
        assert_eq!(
            aggregate(Aggregate::Cvar, 0.0, &f).to_bits(),
            mean.to_bits()
        );
        assert_eq!(aggregate(Aggregate::Worst, 0.0, &f), 9.5);
        assert_eq!(aggregate(Aggregate::Cvar, 0.99, &f), 9.5);
        // ceil(0.5 * 7) = 4 largest, from the largest down: 9.5, 9.5, 7, 3.
        assert_eq!(
            aggregate(Aggregate::Cvar, 0.5, &f),
            (9.5 + 9.5 + 7.0 + 3.0) / 4.0
        );
        assert_eq!(cvar_count(0.7, 10), 3);
        assert_eq!(cvar_count(0.0, 10), 10);
        assert_eq!(cvar_count(0.95, 10), 1);
        assert!(aggregate(Aggregate::Worst, 0.0, &[1.0, f64::NAN]).is_nan());
        assert_eq!(
            aggregate(Aggregate::Worst, 0.0, &[1.0, f64::INFINITY]),
            f64::INFINITY
        );
        let one = [4.5];
        for how in [Aggregate::Mean, Aggregate::Worst, Aggregate::Cvar] {
            assert_eq!(aggregate(how, 0.7, &one), 4.5);
        }
    }

    #[test]
    fn every_aggregate_is_monotone_in_each_member() {
        // Raising members never lowers the aggregate, rounding included:
        // the bound early abandoning takes on a set. Values of mixed
        // magnitudes so that the order of a sum matters.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..20_000 {
            let k = 1 + (next() * 9.0) as usize;
            let v: Vec<f64> = (0..k)
                .map(|_| next() * 10f64.powf(8.0 * next() - 4.0))
                .collect();
            let b: Vec<f64> = v
                .iter()
                .map(|&x| if next() < 0.5 { x * next() } else { x })
                .collect();
            let level = next();
            for how in [Aggregate::Mean, Aggregate::Worst, Aggregate::Cvar] {
                assert!(
                    aggregate(how, level, &b) <= aggregate(how, level, &v),
                    "{how:?} at {level}: {b:?} against {v:?}"
                );
            }
        }
    }

    #[test]
    fn the_set_is_its_members_in_order() {
        let base = PlantConfig::default();
        let mut set = PlantSetConfig::default();
        assert!(!set.is_on() && set.members(&base).unwrap().is_empty());
        set.perturbed = 3;
        set.seed = 5;
        let m = set.members(&base).unwrap();
        assert_eq!(m.len(), 4);
        assert_eq!(m[0], base);
        assert_eq!(m[1..], perturbed(&base, 3, 0.2, 0.2, 5).unwrap()[..]);
        set.nominal = false;
        set.plants = vec![m[2].clone()];
        let n = set.members(&base).unwrap();
        assert_eq!((n.len(), &n[0]), (4, &m[2]));
        set.cvar_level = 1.0;
        assert_eq!(set.validate().unwrap_err().field, "plant_set.cvar_level");
    }

    #[test]
    fn poles_scale_and_the_gain_moves_as_drawn() {
        let base = PlantConfig::default();
        let set = perturbed(&base, 50, 0.2, 0.3, 7).unwrap();
        assert_eq!(set.len(), 50);
        assert_eq!(perturbed(&base, 50, 0.2, 0.3, 7).unwrap(), set);
        assert_ne!(perturbed(&base, 50, 0.2, 0.3, 8).unwrap(), set);
        // A larger set begins with the smaller one.
        assert_eq!(perturbed(&base, 60, 0.2, 0.3, 7).unwrap()[..50], set[..]);
        for p in &set {
            let (b, q) = (&base.x, &p.x);
            // s^3 + a1 s^2 + a0 s: a1 by f, a0 by f^2, the integrator kept.
            let f = q.den[1] / b.den[1];
            assert!((0.7..=1.3).contains(&f));
            assert!((q.den[2] / b.den[2] / (f * f) - 1.0).abs() < 1e-12);
            assert_eq!((q.den[0], q.den[3]), (1.0, 0.0));
            // The numerator: g K.
            let g = q.num[0] / b.num[0];
            assert!((0.8..=1.2).contains(&g), "{g}");
        }
        let zero = PlantConfig {
            ms: TransferFunction::new(vec![0.0], base.ms.den.clone()),
            ..base.clone()
        };
        assert!(perturbed(&zero, 5, 0.2, 0.2, 1)
            .unwrap()
            .iter()
            .all(|p| p.ms.num == vec![0.0]));
        let none = perturbed(&base, 3, 0.0, 0.0, 1).unwrap();
        assert!(none.iter().all(|p| *p == base));
        assert!(perturbed(&base, 0, 0.1, 0.1, 1).is_err());
        assert!(perturbed(&base, 3, 1.5, 0.1, 1).is_err());
        assert!(perturbed(&base, 3, 0.1, f64::NAN, 1).is_err());
    }
}
