//! What the ideal loop leaves out of a real machine (docs/realism.md):
//! encoder quantisation and measurement noise on the positions the
//! controllers see, a one-sample computation delay and DAC quantisation on
//! the voltages the drives get, and force disturbances (a step, a profile
//! in time, Coulomb friction and the PMLSM's cogging force) at the plant
//! input. Each is off by default, and
//! with all of them off the loops run exactly as without this module.

use crate::error::{Error, Result};
use crate::nurbs::Nurbs;
use serde::{Deserialize, Serialize};

/// The realism options (the config's `[realism]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Realism {
    /// Encoder resolution (um): each measured position is rounded to a
    /// multiple of it; 0: exact positions. The paper's encoders: 1 um.
    pub encoder_resolution: f64,
    /// Standard deviation (um) of Gaussian noise added to each measured
    /// position before quantisation; 0: none.
    pub noise_std: f64,
    /// Seed of the noise (with the contour's geometry: the same sequence
    /// for a seed and a contour, whatever the thread count).
    pub noise_seed: u32,
    /// Samples between a measurement and its voltage reaching the drives:
    /// 0 or 1 (one sample of computation delay).
    pub delay: u32,
    /// DAC resolution in bits over `[-u_max, u_max]`; 0: exact voltages.
    pub dac_bits: u32,
    /// A step of force at the plant input of x, ym, ys, in volts of
    /// equivalent drive command, from `disturbance_time` on.
    pub disturbance: [f64; 3],
    /// When the step starts (s).
    pub disturbance_time: f64,
    /// Cogging force amplitude per motor (x, ym, ys), in volts of
    /// equivalent command: `A sin(2 pi p / cogging_pitch)` at position p.
    pub cogging: [f64; 3],
    /// The magnetic pole pitch (um), the cogging force's period in
    /// position (the paper's motors: 15 mm).
    pub cogging_pitch: f64,
    /// Coulomb friction per motor (x, ym, ys), in volts of equivalent
    /// command, opposing the carriage's motion over the last sample.
    pub friction: [f64; 3],
    /// A disturbance profile in time: points `[t, x, ym, ys]` (s, then V
    /// per motor) with increasing `t`, linear between them, 0 before the
    /// first, the last point's values after it; empty: none.
    pub profile: Vec<[f64; 4]>,
}

/// Most points of a disturbance profile.
pub const MAX_PROFILE_POINTS: usize = 100_000;

/// What the realism remembers between samples of one run: the last
/// command (the delay) and the last true positions (the friction's motion).
#[derive(Debug, Clone, Copy, Default)]
pub struct RealismState {
    prev_u: [f64; 3],
    prev_p: [f64; 3],
    started: bool,
}

impl Default for Realism {
    fn default() -> Self {
        Realism {
            encoder_resolution: 0.0,
            noise_std: 0.0,
            noise_seed: 0,
            delay: 0,
            dac_bits: 0,
            disturbance: [0.0; 3],
            disturbance_time: 0.0,
            cogging: [0.0; 3],
            cogging_pitch: 15_000.0,
            friction: [0.0; 3],
            profile: Vec::new(),
        }
    }
}

/// The encoder resolutions accepted (um; or 0): a finer one is no
/// quantisation in double precision, a coarser one no position.
pub const MIN_RESOLUTION: f64 = 1e-6;
pub const MAX_RESOLUTION: f64 = 1e4;
/// The largest noise std accepted (um): 1 cm.
pub const MAX_NOISE: f64 = 1e4;
/// The pole pitches accepted (um): 1 um to 10 m.
pub const MIN_PITCH: f64 = 1.0;
pub const MAX_PITCH: f64 = 1e7;

/// Largest DAC resolution accepted (bits).
pub const MAX_DAC_BITS: u32 = 32;

impl Realism {
    /// Whether any option is on (the loops skip this module otherwise).
    pub fn is_on(&self) -> bool {
        self.measures() || self.acts()
    }

    /// Whether the measured positions differ from the true ones.
    pub fn measures(&self) -> bool {
        self.encoder_resolution > 0.0 || self.noise_std > 0.0
    }

    /// Whether the voltage the plant gets differs from the command.
    pub fn acts(&self) -> bool {
        self.delay > 0
            || self.dac_bits > 0
            || self.disturbance.iter().any(|&d| d != 0.0)
            || self.cogging.iter().any(|&a| a != 0.0)
            || self.friction.iter().any(|&f| f != 0.0)
            || !self.profile.is_empty()
    }

    pub fn validate(&self) -> Result<()> {
        let field = |n: &str| format!("realism.{n}");
        for (name, v) in [
            ("encoder_resolution", self.encoder_resolution),
            ("noise_std", self.noise_std),
            ("disturbance_time", self.disturbance_time),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(Error::config(
                    field(name),
                    format!("must be finite and >= 0 (0: off), got {v:?}"),
                ));
            }
        }
        let q = self.encoder_resolution;
        if q != 0.0 && !(MIN_RESOLUTION..=MAX_RESOLUTION).contains(&q) {
            return Err(Error::config(
                field("encoder_resolution"),
                format!(
                    "must be 0 (off) or in [{MIN_RESOLUTION:e}, {MAX_RESOLUTION:e}] um, got {q:?}"
                ),
            ));
        }
        if self.noise_std > MAX_NOISE {
            return Err(Error::config(
                field("noise_std"),
                format!("must be at most {MAX_NOISE:e} um, got {:?}", self.noise_std),
            ));
        }
        if self.delay > 1 {
            return Err(Error::config(
                field("delay"),
                format!("must be 0 or 1 (samples), got {}", self.delay),
            ));
        }
        if self.dac_bits > MAX_DAC_BITS {
            return Err(Error::config(
                field("dac_bits"),
                format!("must be 0 (off) to {MAX_DAC_BITS}, got {}", self.dac_bits),
            ));
        }
        for (name, v) in [("disturbance", self.disturbance), ("cogging", self.cogging)] {
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                return Err(Error::config(
                    field(name),
                    format!("must be three finite voltages (x, ym, ys), got {x:?}"),
                ));
            }
        }
        if let Some(f) = self.friction.iter().find(|f| !f.is_finite() || **f < 0.0) {
            return Err(Error::config(
                field("friction"),
                format!("must be three finite voltages >= 0 (x, ym, ys), got {f:?}"),
            ));
        }
        if self.profile.len() > MAX_PROFILE_POINTS {
            return Err(Error::config(
                field("profile"),
                format!(
                    "has {} points, more than {MAX_PROFILE_POINTS}",
                    self.profile.len()
                ),
            ));
        }
        for (i, pt) in self.profile.iter().enumerate() {
            if let Some(x) = pt.iter().find(|x| !x.is_finite()) {
                return Err(Error::config(
                    format!("realism.profile[{i}]"),
                    format!("must be [t, x, ym, ys], all finite, got {x:?}"),
                ));
            }
            if i > 0 && pt[0] <= self.profile[i - 1][0] {
                return Err(Error::config(
                    format!("realism.profile[{i}]"),
                    format!(
                        "times must increase, got {} after {}",
                        pt[0],
                        self.profile[i - 1][0]
                    ),
                ));
            }
        }
        let pitch = self.cogging_pitch;
        if !(MIN_PITCH..=MAX_PITCH).contains(&pitch) {
            return Err(Error::config(
                field("cogging_pitch"),
                format!("must be in [{MIN_PITCH:e}, {MAX_PITCH:e}] um, got {pitch:?}"),
            ));
        }
        Ok(())
    }

    /// The position the encoder reports for true position `p` with noise
    /// `noise` (um): `q round((p + noise) / q)`, `q` the resolution.
    #[inline]
    pub fn measure(&self, p: f64, noise: f64) -> f64 {
        let v = p + noise;
        let q = self.encoder_resolution;
        if q > 0.0 {
            (v / q).round() * q
        } else {
            v
        }
    }

    /// The voltage the DAC puts out for command `u`: the nearest multiple of
    /// `2 u_max / 2^bits` (within `[-u_max, u_max]`, whose ends are
    /// multiples), or `u` without a DAC.
    #[inline]
    pub fn dac(&self, u: f64, u_max: f64) -> f64 {
        if self.dac_bits == 0 {
            return u;
        }
        let lsb = 2.0 * u_max / (self.dac_bits as f64).exp2();
        ((u / lsb).round() * lsb).clamp(-u_max, u_max)
    }

    /// The disturbance (V at the plant input) on motor `a` (0 x, 1 master,
    /// 2 slave) at time `t` with the motor at true position `p`.
    #[inline]
    pub fn disturbance(&self, a: usize, t: f64, p: f64) -> f64 {
        let step = if t >= self.disturbance_time {
            self.disturbance[a]
        } else {
            0.0
        };
        let cog = if self.cogging[a] != 0.0 {
            self.cogging[a] * (std::f64::consts::TAU * p / self.cogging_pitch).sin()
        } else {
            0.0
        };
        step + cog + self.profile_at(a, t)
    }

    /// The profile's value on motor `a` at time `t` (V).
    #[inline]
    pub fn profile_at(&self, a: usize, t: f64) -> f64 {
        let pr = &self.profile;
        if pr.is_empty() || t < pr[0][0] {
            return 0.0;
        }
        // The last point at or before t.
        let i = pr.partition_point(|pt| pt[0] <= t) - 1;
        match pr.get(i + 1) {
            None => pr[i][a + 1],
            Some(next) => {
                let w = (t - pr[i][0]) / (next[0] - pr[i][0]);
                pr[i][a + 1] + w * (next[a + 1] - pr[i][a + 1])
            }
        }
    }

    /// The friction on motor `a` moving by `dp` over the last sample (V):
    /// `-friction[a] sign(dp)`, 0 at rest.
    #[inline]
    pub fn friction_at(&self, a: usize, dp: f64) -> f64 {
        let f = self.friction[a];
        if dp > 0.0 {
            -f
        } else if dp < 0.0 {
            f
        } else {
            0.0
        }
    }

    /// The voltages the plant gets at time `t` for commands `u`, the motors
    /// at true positions `p`: `dac(u_{k - delay}) + disturbance +
    /// friction`; `st` (updated) holds the last command and positions.
    #[inline]
    pub fn applied(
        &self,
        u: [f64; 3],
        st: &mut RealismState,
        t: f64,
        p: [f64; 3],
        u_max: f64,
    ) -> [f64; 3] {
        let cmd = if self.delay == 1 {
            std::mem::replace(&mut st.prev_u, u)
        } else {
            u
        };
        let last = if st.started { st.prev_p } else { p };
        st.prev_p = p;
        st.started = true;
        std::array::from_fn(|a| {
            self.dac(cmd[a], u_max)
                + self.disturbance(a, t, p[a])
                + self.friction_at(a, p[a] - last[a])
        })
    }

    /// The measurement noise of a run on `curve` with `n` samples: per
    /// axis (x, ym, ys), `n` draws of `N(0, noise_std^2)`, seeded by
    /// `noise_seed` and the curve's geometry. `None` without noise.
    pub fn noise(&self, curve: &Nurbs, n: usize) -> Option<[Vec<f64>; 3]> {
        if self.noise_std <= 0.0 {
            return None;
        }
        let seed = (u64::from(self.noise_seed) << 32) ^ geometry_hash(curve);
        let mut rng = crate::optim::Rng::new(seed);
        Some(std::array::from_fn(|_| {
            (0..n).map(|_| self.noise_std * rng.normal()).collect()
        }))
    }
}

/// FNV-1a over the curve's degree, points, knots and weights (their bits).
fn geometry_hash(c: &Nurbs) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(c.degree as u64);
    for p in &c.points {
        eat(p[0].to_bits());
        eat(p[1].to_bits());
    }
    for v in c.knots.iter().chain(&c.weights) {
        eat(v.to_bits());
    }
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn off_by_default() {
        assert!(!Realism::default().is_on());
        Realism::default().validate().unwrap();
    }

    #[test]
    fn quantisers() {
        let r = Realism {
            encoder_resolution: 1.0,
            dac_bits: 4,
            ..Realism::default()
        };
        assert_eq!(r.measure(2.4, 0.0), 2.0);
        assert_eq!(r.measure(-2.6, 0.0), -3.0);
        assert_eq!(r.measure(2.4, 0.2), 3.0);
        // 16 levels over +-10 V: lsb 1.25 V.
        assert_eq!(r.dac(3.0, 10.0), 2.5);
        assert_eq!(r.dac(3.2, 10.0), 3.75);
        assert_eq!(r.dac(10.0, 10.0), 10.0);
        assert_eq!(r.dac(-10.0, 10.0), -10.0);
    }

    #[test]
    fn cogging_has_the_pole_pitch_as_its_period() {
        let r = Realism {
            cogging: [0.0, 0.3, 0.0],
            cogging_pitch: 15_000.0,
            ..Realism::default()
        };
        for i in 0..200 {
            let p = -40_000.0 + 613.7 * i as f64;
            let a = r.disturbance(1, 0.0, p);
            assert!((a - r.disturbance(1, 0.0, p + 15_000.0)).abs() < 1e-12);
            assert!((r.disturbance(1, 0.0, p + 7_500.0) + a).abs() < 1e-12);
            assert_eq!(r.disturbance(0, 0.0, p), 0.0);
        }
        let peak = r.disturbance(1, 0.0, 15_000.0 / 4.0);
        assert!((peak - 0.3).abs() < 1e-15);
    }

    #[test]
    fn the_delay_holds_one_sample() {
        let r = Realism {
            delay: 1,
            ..Realism::default()
        };
        let mut st = RealismState::default();
        let a = r.applied([1.0, 2.0, 3.0], &mut st, 0.0, [0.0; 3], 10.0);
        let b = r.applied([4.0, 5.0, 6.0], &mut st, 0.001, [0.0; 3], 10.0);
        assert_eq!(a, [0.0; 3]);
        assert_eq!(b, [1.0, 2.0, 3.0]);
    }

    #[test]
    fn profile_is_linear_between_its_points_and_friction_opposes_motion() {
        let r = Realism {
            profile: vec![[1.0, 0.0, 2.0, -1.0], [3.0, 1.0, 0.0, -1.0]],
            friction: [0.5, 0.0, 0.0],
            ..Realism::default()
        };
        r.validate().unwrap();
        assert_eq!(r.profile_at(1, 0.5), 0.0);
        assert_eq!(r.profile_at(1, 1.0), 2.0);
        assert_eq!(r.profile_at(1, 2.0), 1.0);
        assert_eq!(r.profile_at(0, 2.5), 0.75);
        assert_eq!(r.profile_at(1, 9.0), 0.0);
        assert_eq!(r.profile_at(2, 9.0), -1.0);
        let mut st = RealismState::default();
        let at =
            |st: &mut RealismState, x: f64| r.applied([0.0; 3], st, 0.5, [x, 0.0, 0.0], 10.0)[0];
        assert_eq!(at(&mut st, 5.0), 0.0, "at rest at the first sample");
        assert_eq!(at(&mut st, 6.0), -0.5);
        assert_eq!(at(&mut st, 6.0), 0.0);
        assert_eq!(at(&mut st, 4.0), 0.5);
        let bad = Realism {
            profile: vec![[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]],
            ..Realism::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "realism.profile[1]");
    }

    #[test]
    fn invalid_fields_named() {
        for (r, field) in [
            (
                Realism {
                    delay: 2,
                    ..Realism::default()
                },
                "realism.delay",
            ),
            (
                Realism {
                    noise_std: -1.0,
                    ..Realism::default()
                },
                "realism.noise_std",
            ),
            (
                Realism {
                    cogging_pitch: 0.0,
                    ..Realism::default()
                },
                "realism.cogging_pitch",
            ),
            (
                Realism {
                    dac_bits: 64,
                    ..Realism::default()
                },
                "realism.dac_bits",
            ),
        ] {
            assert_eq!(r.validate().unwrap_err().field, field);
        }
    }
}
