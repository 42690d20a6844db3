//! The 5 x 5 Mamdani fuzzy controller of the paper (eq. 14-16, Table 1).
//!
//! Inputs are saturated to [-1, 1]; five triangular sets NB..PB with peaks at
//! -1, -0.5, 0, 0.5, 1 and half-width 0.5; nine output singletons at -1, -0.75,
//! ..., 1; rule (i, j) fires output label i + j. [`Fuzzy::eval_plain`] is the
//! reference 25-rule evaluation; [`Fuzzy::eval`] visits only the (at most four)
//! rules that can fire and gives bit-identical results.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TNorm {
    /// max-min inference (the paper's).
    #[default]
    Min,
    Product,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Aggregation {
    /// Max over the rules sharing an output label (eq. 15).
    #[default]
    Max,
    Sum,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FuzzyConfig {
    pub t_norm: TNorm,
    pub aggregation: Aggregation,
}

/// Peaks of the five input sets.
pub const INPUT_PEAKS: [f64; 5] = [-1.0, -0.5, 0.0, 0.5, 1.0];
/// Output singletons NVB, NB, NM, NS, Z, PS, PM, PB, PVB.
pub const OUTPUT_SINGLETONS: [f64; 9] = [-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0];
pub const INPUT_LABELS: [&str; 5] = ["NB", "NS", "Z", "PS", "PB"];
pub const OUTPUT_LABELS: [&str; 9] = ["NVB", "NB", "NM", "NS", "Z", "PS", "PM", "PB", "PVB"];

/// Output label index of rule (i, j): Table 1 is exactly `i + j`.
#[inline]
pub fn rule(i: usize, j: usize) -> usize {
    i + j
}

#[inline]
fn sat(x: f64) -> f64 {
    x.clamp(-1.0, 1.0)
}

/// Membership of (saturated) `x` in input set `i`.
#[inline]
pub fn membership(x: f64, i: usize) -> f64 {
    (1.0 - (x - INPUT_PEAKS[i]).abs() / 0.5).max(0.0)
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fuzzy {
    pub cfg: FuzzyConfig,
}

impl Fuzzy {
    pub fn new(cfg: FuzzyConfig) -> Self {
        Fuzzy { cfg }
    }

    #[inline]
    fn and(&self, a: f64, b: f64) -> f64 {
        match self.cfg.t_norm {
            TNorm::Min => a.min(b),
            TNorm::Product => a * b,
        }
    }

    #[inline]
    fn agg(&self, acc: f64, w: f64) -> f64 {
        match self.cfg.aggregation {
            Aggregation::Max => acc.max(w),
            Aggregation::Sum => acc + w,
        }
    }

    /// Reference path: all 25 rules, all 9 labels.
    pub fn eval_plain(&self, e: f64, de: f64) -> f64 {
        let e = sat(e);
        let de = sat(de);
        let mut mu = [0.0f64; 9];
        for i in 0..5 {
            let a = membership(e, i);
            for j in 0..5 {
                let b = membership(de, j);
                let k = rule(i, j);
                mu[k] = self.agg(mu[k], self.and(a, b));
            }
        }
        let mut num = 0.0;
        let mut den = 0.0;
        for k in 0..9 {
            num += OUTPUT_SINGLETONS[k] * mu[k];
            den += mu[k];
        }
        num / den
    }

    /// Fast path: the two active sets per input, four rules, three labels.
    /// Bit-identical to [`Fuzzy::eval_plain`]: the skipped rules have zero
    /// strength, which neither max nor sum aggregation (in the same order)
    /// nor the centre-average changes.
    #[inline(always)]
    pub fn eval(&self, e: f64, de: f64) -> f64 {
        match (self.cfg.t_norm, self.cfg.aggregation) {
            (TNorm::Min, Aggregation::Max) => eval_k::<false, false>(e, de),
            (TNorm::Min, Aggregation::Sum) => eval_k::<false, true>(e, de),
            (TNorm::Product, Aggregation::Max) => eval_k::<true, false>(e, de),
            (TNorm::Product, Aggregation::Sum) => eval_k::<true, true>(e, de),
        }
    }
}

/// The fast path for one (t-norm, aggregation) pair.
#[inline(always)]
fn eval_k<const PRODUCT: bool, const SUM: bool>(e: f64, de: f64) -> f64 {
    let and = |a: f64, b: f64| if PRODUCT { a * b } else { a.min(b) };
    let agg = |acc: f64, w: f64| if SUM { acc + w } else { acc.max(w) };
    let e = sat(e);
    let de = sat(de);
    let i0 = lower_set(e);
    let j0 = lower_set(de);
    let a = [membership(e, i0), membership(e, i0 + 1)];
    let b = [membership(de, j0), membership(de, j0 + 1)];
    // Labels i0+j0 .. i0+j0+2; the middle one gets rules (0,1) and (1,0),
    // aggregated in the plain path's order: (i0, j0+1) before (i0+1, j0).
    let m0 = agg(0.0, and(a[0], b[0]));
    let m1 = agg(agg(0.0, and(a[0], b[1])), and(a[1], b[0]));
    let m2 = agg(0.0, and(a[1], b[1]));
    let k = i0 + j0;
    // The plain path sums nine labels in order; the six zero labels add
    // exact zeros, so summing these three in order is identical.
    let num =
        OUTPUT_SINGLETONS[k] * m0 + OUTPUT_SINGLETONS[k + 1] * m1 + OUTPUT_SINGLETONS[k + 2] * m2;
    let den = m0 + m1 + m2;
    num / den
}

impl Fuzzy {
    /// [`Fuzzy::eval`] on `L` independent input pairs, branch-free so the
    /// compiler can vectorise across lanes; bit-identical to `eval` per lane.
    #[inline(always)]
    pub fn eval_lanes<const L: usize>(&self, e: &[f64; L], de: &[f64; L]) -> [f64; L] {
        match (self.cfg.t_norm, self.cfg.aggregation) {
            (TNorm::Min, Aggregation::Max) => eval_lanes_k::<L, false, false>(e, de),
            (TNorm::Min, Aggregation::Sum) => eval_lanes_k::<L, false, true>(e, de),
            (TNorm::Product, Aggregation::Max) => eval_lanes_k::<L, true, false>(e, de),
            (TNorm::Product, Aggregation::Sum) => eval_lanes_k::<L, true, true>(e, de),
        }
    }
}

/// The two active sets of each lane's input: the lower set's index (as a
/// float) and the memberships in it and the next one. Branch-free
/// [`lower_set`]: the truncation `min(trunc((x + 1) 2), 3)` of a value in
/// [0, 4] is the number of the thresholds 1, 2, 3 it reaches (a NaN reaches
/// none, as its integer conversion gave 0), and the peak of set `i` is
/// `-1 + 0.5 i` exactly.
#[inline(always)]
fn active_lanes<const L: usize>(x: &[f64; L]) -> ([f64; L], [f64; L], [f64; L]) {
    let mut idx = [0.0; L];
    let mut m0 = [0.0; L];
    let mut m1 = [0.0; L];
    let mu = |x: f64, i: f64| (1.0 - (x - (-1.0 + 0.5 * i)).abs() / 0.5).max(0.0);
    for l in 0..L {
        let x = sat(x[l]);
        let t = (x + 1.0) * 2.0;
        let up = |c: f64| if t >= c { 1.0 } else { 0.0 };
        let i = up(1.0) + up(2.0) + up(3.0);
        // `mu(x, i - 1) > 0`, as `|x - p| < 0.5` for the set's peak p: `1 -
        // 2 y` is positive exactly when `y < 0.5` (`2 y` is exact, and `1 -
        // 2 y` for `2 y` below 1 is positive after rounding), false for a NaN
        // either way. At i = 0 the peak is -1.5 and `x + 1.5 >= 0.5` on
        // [-1, 1], so the test is false there without a test of i.
        let i = if (x - (-1.0 + 0.5 * (i - 1.0))).abs() < 0.5 {
            i - 1.0
        } else {
            i
        };
        idx[l] = i;
        m0[l] = mu(x, i);
        m1[l] = mu(x, i + 1.0);
    }
    (idx, m0, m1)
}

/// [`eval_k`] across lanes, operation for operation (the singleton of label
/// `k` is `-1 + 0.25 k` exactly).
#[inline(always)]
fn eval_lanes_k<const L: usize, const PRODUCT: bool, const SUM: bool>(
    e: &[f64; L],
    de: &[f64; L],
) -> [f64; L] {
    let and = |a: f64, b: f64| if PRODUCT { a * b } else { a.min(b) };
    let agg = |acc: f64, w: f64| if SUM { acc + w } else { acc.max(w) };
    let (i0, a0, a1) = active_lanes(e);
    let (j0, b0, b1) = active_lanes(de);
    let mut out = [0.0; L];
    for l in 0..L {
        // `agg(0, w)` is `w`: rule strengths are +0 or positive (memberships
        // are clamped at +0, and a NaN input's are 0), and both `max(0, w)`
        // and `0 + w` return such a `w` unchanged.
        let m0 = and(a0[l], b0[l]);
        let m1 = agg(and(a0[l], b1[l]), and(a1[l], b0[l]));
        let m2 = and(a1[l], b1[l]);
        let s0 = -1.0 + 0.25 * (i0[l] + j0[l]);
        let num = s0 * m0 + (s0 + 0.25) * m1 + (s0 + 0.5) * m2;
        let den = m0 + m1 + m2;
        out[l] = num / den;
    }
    out
}

/// Index of the lower of the two sets whose support contains `x` in [-1, 1].
#[inline]
fn lower_set(x: f64) -> usize {
    // (x + 1) * 2 is in [0, 4] for saturated x, so truncation is floor (a
    // NaN converts to 0).
    let i = (((x + 1.0) * 2.0) as usize).min(3);
    // Rounding in `(x + 1) * 2` can land one set too high just below a peak;
    // the membership formula decides, as in the plain path.
    if i > 0 && membership(x, i - 1) > 0.0 {
        i - 1
    } else {
        i
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid() -> Vec<f64> {
        let mut v: Vec<f64> = (0..=400).map(|i| -1.2 + 2.4 * i as f64 / 400.0).collect();
        v.extend([
            -1.0, -0.5, 0.0, 0.5, 1.0, -0.25, 0.25, 0.75, -0.75, 1e-300, -1e-300,
        ]);
        // One and two ulps either side of every peak and mid-point.
        for p in [-1.0f64, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75, 1.0] {
            let mut lo = p;
            let mut hi = p;
            for _ in 0..2 {
                lo = f64::from_bits(if lo > 0.0 {
                    lo.to_bits() - 1
                } else if lo == 0.0 {
                    (-1e-320f64).to_bits()
                } else {
                    lo.to_bits() + 1
                });
                hi = f64::from_bits(if hi >= 0.0 {
                    hi.to_bits() + 1
                } else {
                    hi.to_bits() - 1
                });
                v.push(lo);
                v.push(hi);
            }
        }
        v
    }

    #[test]
    fn fast_path_bit_identical() {
        for t in [TNorm::Min, TNorm::Product] {
            for a in [Aggregation::Max, Aggregation::Sum] {
                let f = Fuzzy::new(FuzzyConfig {
                    t_norm: t,
                    aggregation: a,
                });
                for &e in &grid() {
                    for &d in &grid() {
                        let p = f.eval_plain(e, d);
                        let q = f.eval(e, d);
                        assert_eq!(
                            p.to_bits(),
                            q.to_bits(),
                            "{t:?} {a:?} e={e} de={d}: {p} vs {q}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn lanes_bit_identical() {
        let g = grid();
        for t in [TNorm::Min, TNorm::Product] {
            for a in [Aggregation::Max, Aggregation::Sum] {
                let f = Fuzzy::new(FuzzyConfig {
                    t_norm: t,
                    aggregation: a,
                });
                let mut extra = g.clone();
                extra.extend([f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 3.0, -7.5]);
                for &e in &extra {
                    for d in extra.chunks(4) {
                        let mut de = [0.0; 4];
                        de[..d.len()].copy_from_slice(d);
                        let out = f.eval_lanes(&[e, -e, e, 0.5 * e], &de);
                        for (l, &x) in [e, -e, e, 0.5 * e].iter().enumerate() {
                            let p = f.eval_plain(x, de[l]);
                            assert_eq!(
                                p.to_bits(),
                                out[l].to_bits(),
                                "{t:?} {a:?} lane {l} e={x} de={}: {p} vs {}",
                                de[l],
                                out[l]
                            );
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn product_sum_is_linear() {
        let f = Fuzzy::new(FuzzyConfig {
            t_norm: TNorm::Product,
            aggregation: Aggregation::Sum,
        });
        for &e in &grid() {
            for &d in &grid() {
                let expect = (e.clamp(-1.0, 1.0) + d.clamp(-1.0, 1.0)) / 2.0;
                assert!((f.eval(e, d) - expect).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn table1() {
        // At the set peaks the output is the rule's singleton.
        let f = Fuzzy::new(FuzzyConfig::default());
        for i in 0..5 {
            for j in 0..5 {
                let c = f.eval(INPUT_PEAKS[i], INPUT_PEAKS[j]);
                assert_eq!(c, OUTPUT_SINGLETONS[rule(i, j)]);
            }
        }
    }
}
