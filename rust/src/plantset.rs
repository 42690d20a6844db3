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

use crate::error::{Error, Result};
use crate::optim::Rng;
use crate::plant::{PlantConfig, TransferFunction};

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
