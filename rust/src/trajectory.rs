//! Time laws (specification §3): the reference `r(t_k) = C(u(t_k))`.
//!
//! Arc length is computed by Gauss-Legendre quadrature of |C'(u)| on
//! sub-intervals of every knot span (the speed is smooth inside a span), and
//! inverted by safeguarded Newton (bisection fallback) inside the bracketing
//! sub-interval.

use crate::error::{Error, Result};
use crate::nurbs::Nurbs;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TimeLaw {
    /// Arc length follows the minimum-jerk polynomial over `duration`.
    #[default]
    MinJerkArc,
    /// `u = t / duration`.
    UniformU,
    /// Constant feed along arc length with linear velocity ramps.
    ConstantFeed,
}

// 10-point Gauss-Legendre nodes and weights on [-1, 1].
const GL_X: [f64; 5] = [
    0.148_874_338_981_631_22,
    0.433_395_394_129_247_2,
    0.679_409_568_299_024_4,
    0.865_063_366_688_984_5,
    0.973_906_528_517_171_7,
];
const GL_W: [f64; 5] = [
    0.295_524_224_714_752_87,
    0.269_266_719_309_996_35,
    0.219_086_362_515_982_04,
    0.149_451_349_150_580_6,
    0.066_671_344_308_688_14,
];

/// Sub-intervals per knot span for the arc-length table.
const SUB_PER_SPAN: usize = 16;

#[derive(Debug, Clone)]
pub struct ArcLength {
    curve: Nurbs,
    /// Sub-interval boundaries in u and cumulative arc length at each.
    u: Vec<f64>,
    s: Vec<f64>,
}

impl ArcLength {
    pub fn new(curve: &Nurbs) -> ArcLength {
        let br = curve.breakpoints();
        let mut u = vec![br[0]];
        for w in br.windows(2) {
            for i in 1..=SUB_PER_SPAN {
                u.push(w[0] + (w[1] - w[0]) * i as f64 / SUB_PER_SPAN as f64);
            }
        }
        // Make the last boundary exactly the end knot.
        if let Some(l) = u.last_mut() {
            *l = br[br.len() - 1];
        }
        let mut s = vec![0.0];
        for w in u.windows(2) {
            let prev = *s.last().unwrap_or(&0.0);
            s.push(prev + gl(curve, w[0], w[1]));
        }
        ArcLength {
            curve: curve.clone(),
            u,
            s,
        }
    }

    pub fn total(&self) -> f64 {
        *self.s.last().unwrap_or(&0.0)
    }

    fn sub_of_u(&self, u: f64) -> usize {
        let i = self.u.partition_point(|&x| x <= u);
        i.saturating_sub(1).min(self.u.len() - 2)
    }

    /// Arc length from the start to `u`.
    pub fn s_of_u(&self, u: f64) -> f64 {
        let i = self.sub_of_u(u);
        self.s[i] + gl(&self.curve, self.u[i], u)
    }

    /// Parameter at arc length `s` (clamped to [0, L]).
    pub fn u_of_s(&self, s: f64) -> f64 {
        let total = self.total();
        if s <= 0.0 {
            return self.u[0];
        }
        if s >= total {
            return self.u[self.u.len() - 1];
        }
        let i = self
            .s
            .partition_point(|&x| x <= s)
            .saturating_sub(1)
            .min(self.s.len() - 2);
        let (mut lo, mut hi) = (self.u[i], self.u[i + 1]);
        let (s0, s1) = (self.s[i], self.s[i + 1]);
        let mut u = if s1 > s0 {
            lo + (hi - lo) * (s - s0) / (s1 - s0)
        } else {
            lo
        };
        let tol = 1e-13 * total.max(1e-300);
        for _ in 0..60 {
            let f = self.s[i] + gl(&self.curve, self.u[i], u) - s;
            if f.abs() <= tol {
                break;
            }
            if f > 0.0 {
                hi = u;
            } else {
                lo = u;
            }
            let d = self.curve.derivs(u, 1)[1];
            let speed = (d[0] * d[0] + d[1] * d[1]).sqrt();
            let mut un = if speed > 0.0 { u - f / speed } else { f64::NAN };
            if !(un > lo && un < hi) {
                un = 0.5 * (lo + hi);
            }
            if un == u {
                break;
            }
            u = un;
        }
        u
    }
}

fn gl(c: &Nurbs, a: f64, b: f64) -> f64 {
    if b <= a {
        return 0.0;
    }
    let m = 0.5 * (a + b);
    let h = 0.5 * (b - a);
    let mut acc = 0.0;
    for k in 0..5 {
        for sgn in [-1.0, 1.0] {
            let d = c.derivs(m + sgn * h * GL_X[k], 1)[1];
            acc += GL_W[k] * (d[0] * d[0] + d[1] * d[1]).sqrt();
        }
    }
    acc * h
}

/// Parameters of a time law (from the config).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeLawSpec {
    pub law: TimeLaw,
    pub duration: f64,
    pub feed: f64,
    pub ramp: f64,
}

/// The sampled reference of one contour.
#[derive(Debug, Clone)]
pub struct Reference {
    pub duration: f64,
    pub u: Vec<f64>,
    pub rx: Vec<f64>,
    pub ry: Vec<f64>,
    pub length: f64,
}

/// Number of samples for a horizon: `round(duration / ts) + 1`.
pub fn n_samples(duration: f64, ts: f64) -> usize {
    (duration / ts).round() as usize + 1
}

/// Duration implied by the law: `duration` for time-based laws, `L/feed + ramp`
/// for constant feed.
pub fn law_duration(spec: &TimeLawSpec, length: f64) -> Result<f64> {
    match spec.law {
        TimeLaw::ConstantFeed => {
            let cruise = length / spec.feed - spec.ramp;
            if cruise < 0.0 {
                return Err(Error::config(
                    "feed",
                    format!(
                        "feed {} um/s is too fast for a contour of length {length:.1} um with ramp {} s \
                         (ramps alone would cover {:.1} um); lower feed or ramp",
                        spec.feed,
                        spec.ramp,
                        spec.feed * spec.ramp
                    ),
                ));
            }
            Ok(length / spec.feed + spec.ramp)
        }
        _ => Ok(spec.duration),
    }
}

pub fn build_reference(curve: &Nurbs, spec: &TimeLawSpec, ts: f64) -> Result<Reference> {
    let arc = ArcLength::new(curve);
    let length = arc.total();
    if !length.is_finite() {
        return Err(Error::contour(
            "points",
            format!(
                "the curve's arc length is {length:?} in double precision: its control points \
                 are too far out (largest coordinate {:?} um)",
                curve
                    .points
                    .iter()
                    .flat_map(|p| p.iter().map(|c| c.abs()))
                    .fold(0.0, f64::max)
            ),
        ));
    }
    let duration = law_duration(spec, length)?;
    if duration / ts > crate::config::MAX_SAMPLES {
        let field = if spec.law == TimeLaw::ConstantFeed {
            "feed"
        } else {
            "duration"
        };
        return Err(Error::config(
            field,
            format!(
                "the run would take {:.3e} samples, above the limit {:.0e}",
                duration / ts,
                crate::config::MAX_SAMPLES
            ),
        ));
    }
    let n = n_samples(duration, ts);
    let (u0, u1) = curve.domain();
    let mut u = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * ts;
        let uk = match spec.law {
            TimeLaw::UniformU => u0 + (u1 - u0) * (t / duration).clamp(0.0, 1.0),
            TimeLaw::MinJerkArc => {
                let tau = (t / duration).clamp(0.0, 1.0);
                let s = length * tau * tau * tau * (10.0 - 15.0 * tau + 6.0 * tau * tau);
                arc.u_of_s(s)
            }
            TimeLaw::ConstantFeed => {
                let (f, r) = (spec.feed, spec.ramp);
                let s = if t <= 0.0 {
                    0.0
                } else if r > 0.0 && t < r {
                    f * t * t / (2.0 * r)
                } else if t <= duration - r {
                    f * (t - 0.5 * r)
                } else if t < duration {
                    length - f * (duration - t).powi(2) / (2.0 * r)
                } else {
                    length
                };
                arc.u_of_s(s.clamp(0.0, length))
            }
        };
        u.push(uk);
    }
    let mut rx = Vec::with_capacity(n);
    let mut ry = Vec::with_capacity(n);
    for &uk in &u {
        let p = curve.point(uk);
        rx.push(p[0]);
        ry.push(p[1]);
    }
    if let Some(k) = (0..n).find(|&k| !(rx[k].is_finite() && ry[k].is_finite())) {
        return Err(Error::contour(
            "points",
            format!(
                "the reference is not finite at sample {k} (t = {:?} s): the curve evaluates \
                 to ({:?}, {:?}) um",
                k as f64 * ts,
                rx[k],
                ry[k]
            ),
        ));
    }
    Ok(Reference {
        duration,
        u,
        rx,
        ry,
        length,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contours::{contour, Variant};

    #[test]
    fn circle_length_closed_form() {
        let c = contour("circle", Variant::Corrected).unwrap();
        let a = ArcLength::new(&c);
        let l = 2.0 * std::f64::consts::PI * 25_000.0;
        assert!((a.total() - l).abs() < 1e-9 * l, "{} vs {l}", a.total());
    }

    #[test]
    fn inversion_round_trip() {
        for name in ["circle", "heart", "bow", "star"] {
            let c = contour(name, Variant::Corrected).unwrap();
            let a = ArcLength::new(&c);
            let l = a.total();
            for i in 0..=500 {
                let s = l * i as f64 / 500.0;
                let u = a.u_of_s(s);
                assert!((a.s_of_u(u) - s).abs() <= 1e-9 * l, "{name} s={s}");
            }
        }
    }
}
