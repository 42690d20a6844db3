//! Performance indices (specification §9, paper eq. 19, 20, 29-31).

/// Metrics of one closed-loop run on one contour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Metrics {
    /// Contour ITAE (eq. 20): mean of the four below, or the divergence
    /// penalty `1e9 (2 - k/n)` when the run diverged at sample k.
    pub itae: f64,
    pub itae_x: f64,
    pub itae_ym: f64,
    pub itae_ys: f64,
    pub itae_sync: f64,
    /// Mean of `sqrt(e_x^2 + e_y^2)`, `e_y = (e_YM + e_YS)/2` (eq. 30).
    pub ate: f64,
    /// Population standard deviation of the same (eq. 31).
    pub tesd: f64,
    /// max |e_sync| (um).
    pub max_sync: f64,
    /// max of `sqrt(e_x^2 + e_y^2)` (um), the quantity ATE averages.
    pub max_error: f64,
    /// Distance from `(x, (y_M + y_S)/2)` to the curve: mean and max (um);
    /// NaN when not computed.
    pub contour_error_mean: f64,
    pub contour_error_max: f64,
    /// Population standard deviation of the contour error (um); NaN when
    /// not computed.
    pub contour_error_std: f64,
    pub diverged: bool,
    /// Time of the sample at which the run was stopped.
    pub diverged_at: Option<f64>,
    /// Samples recorded (n unless diverged).
    pub samples: usize,
    /// The contour's term of the fitness under the config's objective
    /// ([`crate::objective::Objective::contour`]): the same bits as `itae`
    /// under the paper's objective.
    pub objective: f64,
    /// The control effort of the run.
    pub effort: Effort,
}

/// Control effort of one run, per axis (x, ym, ys) and overall, over the
/// samples recorded (docs/objectives.md). `du_k = u_k - u_{k-1}` with
/// `u_{-1} = 0` (the drive's command before the run). NaN when no sample
/// was recorded; `u_peak`, `saturation_any` are NaN on the fitness-only
/// loop, which does not track them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Effort {
    /// `sqrt(mean u_k^2)` per axis (V).
    pub u_rms: [f64; 3],
    /// `sqrt(mean du_k^2)` per axis (V per sample).
    pub du_rms: [f64; 3],
    /// `max |u_k|` per axis (V).
    pub u_peak: [f64; 3],
    /// Fraction of samples with `|u_k| >= u_max`, per axis.
    pub saturation: [f64; 3],
    /// RMS of u over the three axes' samples together (V).
    pub u_rms_all: f64,
    /// RMS of du over the three axes' samples together (V per sample).
    pub du_rms_all: f64,
    /// Largest `|u_k|` of any axis (V).
    pub u_peak_all: f64,
    /// Fraction of samples at which some axis saturates.
    pub saturation_any: f64,
    /// The master's share of the Y effort, `sum u_M^2 / (sum u_M^2 + sum
    /// u_S^2)` (0.5: balanced; NaN when both are zero).
    pub effort_share: f64,
}

/// RMS du above this on any axis (V per sample) flags a run as chattering.
pub const CHATTER_DU_RMS: f64 = 0.05;
/// Some axis saturated at more than this fraction of the samples flags a
/// run as chattering (a loop that lives on its limits).
pub const CHATTER_SATURATION: f64 = 0.01;

/// Axis names in the order of [`Effort`]'s arrays.
pub const AXES: [&str; 3] = ["x", "ym", "ys"];

impl Effort {
    /// Whether the run chatters: RMS du above [`CHATTER_DU_RMS`] on some
    /// axis, or saturation at more than [`CHATTER_SATURATION`] of samples.
    pub fn chatter(&self) -> bool {
        self.reason().is_some()
    }

    /// Why the run chatters (every threshold crossed), or `None`.
    pub fn reason(&self) -> Option<String> {
        // On the fitness-only loop (no per-sample saturation count) the
        // largest per-axis fraction stands in.
        let sat = if self.saturation_any.is_nan() {
            self.saturation.into_iter().fold(f64::NAN, f64::max)
        } else {
            self.saturation_any
        };
        chatter_reason(self.du_rms, sat)
    }
}

/// Why a run with per-axis RMS du `du_rms` (V per sample) and some axis
/// saturated at a fraction `saturation` of its samples chatters (every
/// threshold crossed, joined by "; "), or `None` when it does not.
pub fn chatter_reason(du_rms: [f64; 3], saturation: f64) -> Option<String> {
    let mut why = Vec::new();
    for a in 0..3 {
        if du_rms[a] > CHATTER_DU_RMS {
            why.push(format!(
                "RMS du_{} {:.3} V/sample > {CHATTER_DU_RMS}",
                AXES[a], du_rms[a]
            ));
        }
    }
    if saturation > CHATTER_SATURATION {
        why.push(format!(
            "saturated at {:.1} % of samples > {} %",
            100.0 * saturation,
            100.0 * CHATTER_SATURATION
        ));
    }
    (!why.is_empty()).then(|| why.join("; "))
}

/// The metric names users rely on, in the order [`Metrics::named`] gives them.
pub const METRIC_NAMES: [&str; N_METRICS] = [
    "itae",
    "itae_x",
    "itae_ym",
    "itae_ys",
    "itae_sync",
    "ate",
    "tesd",
    "max_sync",
    "max_error",
    "contour_error_mean",
    "contour_error_max",
    "contour_error_std",
    "diverged",
    "diverged_at",
    "objective",
    "u_rms_x",
    "u_rms_ym",
    "u_rms_ys",
    "u_rms",
    "du_rms_x",
    "du_rms_ym",
    "du_rms_ys",
    "du_rms",
    "u_peak_x",
    "u_peak_ym",
    "u_peak_ys",
    "u_peak",
    "saturation_fraction_x",
    "saturation_fraction_ym",
    "saturation_fraction_ys",
    "saturation_fraction",
    "effort_share",
    "chatter",
];

/// How many metrics [`Metrics::named`] gives.
pub const N_METRICS: usize = 33;

/// One metric's value: a number, a flag, or a time that may be absent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MetricValue {
    Num(f64),
    Flag(bool),
    Time(Option<f64>),
}

impl Metrics {
    /// Every metric with its name, in [`METRIC_NAMES`] order.
    pub fn named(&self) -> [(&'static str, MetricValue); N_METRICS] {
        use MetricValue::{Flag, Num, Time};
        let e = &self.effort;
        let v = [
            Num(self.itae),
            Num(self.itae_x),
            Num(self.itae_ym),
            Num(self.itae_ys),
            Num(self.itae_sync),
            Num(self.ate),
            Num(self.tesd),
            Num(self.max_sync),
            Num(self.max_error),
            Num(self.contour_error_mean),
            Num(self.contour_error_max),
            Num(self.contour_error_std),
            Flag(self.diverged),
            Time(self.diverged_at),
            Num(self.objective),
            Num(e.u_rms[0]),
            Num(e.u_rms[1]),
            Num(e.u_rms[2]),
            Num(e.u_rms_all),
            Num(e.du_rms[0]),
            Num(e.du_rms[1]),
            Num(e.du_rms[2]),
            Num(e.du_rms_all),
            Num(e.u_peak[0]),
            Num(e.u_peak[1]),
            Num(e.u_peak[2]),
            Num(e.u_peak_all),
            Num(e.saturation[0]),
            Num(e.saturation[1]),
            Num(e.saturation[2]),
            Num(e.saturation_any),
            Num(e.effort_share),
            Flag(e.chatter()),
        ];
        std::array::from_fn(|i| (METRIC_NAMES[i], v[i]))
    }
}

/// The finite divergence penalty for a run stopped at sample `k` of `n`.
pub fn divergence_penalty(k: usize, n: usize) -> f64 {
    PENALTY_FLOOR * (2.0 - k as f64 / n as f64)
}

/// A contour's ITAE (eq. 20) from its four `t_k |e_k|` sums: each times
/// `ts`, then their mean, in the one order every loop uses.
#[inline]
pub fn contour_itae(sums: [f64; 4], ts: f64) -> f64 {
    mean_of_four(sums.map(|v| v * ts))
}

#[inline]
fn mean_of_four(it: [f64; 4]) -> f64 {
    (it[0] + it[1] + it[2] + it[3]) / 4.0
}

/// The least divergence penalty: [`divergence_penalty`] of a run stopped
/// before its last sample is at least this.
pub const PENALTY_FLOOR: f64 = 1e9;

/// The running sums of one run that every objective reads: each only grows,
/// sample by sample, in the order every loop adds to it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Sums {
    /// `sum t_k |e_k|` per error: x, ym, ys, sync.
    pub itae: [f64; 4],
    /// `sum u_k^2` per axis: x, ym, ys.
    pub u2: [f64; 3],
    /// `sum (u_k - u_{k-1})^2` per axis, `u_{-1} = 0`.
    pub du2: [f64; 3],
    /// Samples with `|u_k| >= u_max`, per axis.
    pub sat: [f64; 3],
    /// `max |e_sync|`.
    pub max_sync: f64,
}

impl Sums {
    /// Add one sample's effort: controls `u`, the previous sample's `prev`.
    #[inline(always)]
    pub fn add_effort(&mut self, u: [f64; 3], prev: [f64; 3], u_max: f64, esync: f64) {
        for a in 0..3 {
            let du = u[a] - prev[a];
            self.u2[a] += u[a] * u[a];
            self.du2[a] += du * du;
            self.sat[a] += saturated(u[a], u_max);
        }
        self.max_sync = self.max_sync.max(esync.abs());
    }
}

/// 1 when `u` is at (or beyond) the saturation limit, else 0.
#[inline(always)]
pub fn saturated(u: f64, u_max: f64) -> f64 {
    if u.abs() >= u_max {
        1.0
    } else {
        0.0
    }
}

/// Streaming accumulator, fed one sample at a time in the closed loop.
#[derive(Debug, Clone)]
pub struct Accumulator {
    sums: Sums,
    u_max: f64,
    u_prev: [f64; 3],
    u_peak: [f64; 3],
    sat_any: usize,
    /// Whether `u_peak` and `sat_any` were tracked (not on the fitness-only
    /// loop, [`Accumulator::from_sums`]).
    peaks: bool,
    n: usize,
    mean: f64,
    m2: f64,
    max_error: f64,
    ce_sum: f64,
    ce_max: f64,
    ce_n: usize,
    /// Welford's running mean and sum of squares of the contour error (for
    /// its standard deviation; the mean reported is `ce_sum / ce_n`).
    ce_wmean: f64,
    ce_m2: f64,
}

impl Accumulator {
    /// An empty accumulator for a loop saturating at `u_max`.
    pub fn new(u_max: f64) -> Self {
        Accumulator {
            sums: Sums::default(),
            u_max,
            u_prev: [0.0; 3],
            u_peak: [0.0; 3],
            sat_any: 0,
            peaks: true,
            n: 0,
            mean: 0.0,
            m2: 0.0,
            max_error: 0.0,
            ce_sum: 0.0,
            ce_max: 0.0,
            ce_n: 0,
            ce_wmean: 0.0,
            ce_m2: 0.0,
        }
    }

    /// One recorded sample: the errors at time `t` and the controls `u`.
    #[inline]
    pub fn add(&mut self, t: f64, ex: f64, eym: f64, eys: f64, esync: f64, u: [f64; 3]) {
        let s = &mut self.sums;
        s.itae[0] += t * ex.abs();
        s.itae[1] += t * eym.abs();
        s.itae[2] += t * eys.abs();
        s.itae[3] += t * esync.abs();
        s.add_effort(u, self.u_prev, self.u_max, esync);
        self.u_prev = u;
        let mut any = false;
        for a in 0..3 {
            self.u_peak[a] = self.u_peak[a].max(u[a].abs());
            any |= u[a].abs() >= self.u_max;
        }
        self.sat_any += usize::from(any);
        let ey = 0.5 * (eym + eys);
        let e = (ex * ex + ey * ey).sqrt();
        // Welford's update for the mean and population variance.
        self.n += 1;
        let d = e - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (e - self.mean);
        self.max_error = self.max_error.max(e);
    }

    /// An accumulator holding only the sums every objective reads and a
    /// sample count: what the fitness needs. Summed in the order
    /// [`Accumulator::add`] sums them, the ITAE, the objective and the RMS
    /// values of `finish` are the same bits; the other metrics are not
    /// computed (NaN).
    pub fn from_sums(sums: Sums, samples: usize, u_max: f64) -> Self {
        Accumulator {
            sums,
            n: samples,
            peaks: false,
            ..Self::new(u_max)
        }
    }

    /// The sums so far.
    pub fn sums(&self) -> &Sums {
        &self.sums
    }

    pub fn add_contour_error(&mut self, d: f64) {
        self.ce_sum += d;
        self.ce_max = self.ce_max.max(d);
        self.ce_n += 1;
        let delta = d - self.ce_wmean;
        self.ce_wmean += delta / self.ce_n as f64;
        self.ce_m2 += delta * (d - self.ce_wmean);
    }

    /// Final metrics of a run of `n_total` samples under `objective`;
    /// `stopped_at` is `Some(k)` when the run diverged at k.
    pub fn finish(
        &self,
        ts: f64,
        n_total: usize,
        stopped_at: Option<usize>,
        objective: &crate::objective::Objective,
    ) -> Metrics {
        let s = &self.sums;
        let it = s.itae.map(|v| v * ts);
        let (itae, diverged, at) = match stopped_at {
            Some(k) => (divergence_penalty(k, n_total), true, Some(k as f64 * ts)),
            None => (contour_itae(s.itae, ts), false, None),
        };
        let (ate, tesd) = if self.peaks && self.n > 0 {
            (self.mean, (self.m2 / self.n as f64).sqrt())
        } else {
            (f64::NAN, f64::NAN)
        };
        let max_error = if self.peaks { self.max_error } else { f64::NAN };
        let (cem, cex, ces) = if self.ce_n > 0 {
            (
                self.ce_sum / self.ce_n as f64,
                self.ce_max,
                (self.ce_m2 / self.ce_n as f64).sqrt(),
            )
        } else {
            (f64::NAN, f64::NAN, f64::NAN)
        };
        Metrics {
            itae,
            itae_x: it[0],
            itae_ym: it[1],
            itae_ys: it[2],
            itae_sync: it[3],
            ate,
            tesd,
            max_sync: if self.peaks { s.max_sync } else { f64::NAN },
            max_error,
            contour_error_mean: cem,
            contour_error_max: cex,
            contour_error_std: ces,
            diverged,
            diverged_at: at,
            samples: self.n,
            objective: objective.contour(s, n_total, ts, stopped_at),
            effort: self.effort(),
        }
    }

    fn effort(&self) -> Effort {
        let s = &self.sums;
        let n = self.n as f64;
        let nan3 = [f64::NAN; 3];
        if self.n == 0 {
            return Effort {
                u_rms: nan3,
                du_rms: nan3,
                u_peak: nan3,
                saturation: nan3,
                u_rms_all: f64::NAN,
                du_rms_all: f64::NAN,
                u_peak_all: f64::NAN,
                saturation_any: f64::NAN,
                effort_share: f64::NAN,
            };
        }
        let total = |v: [f64; 3]| v[0] + v[1] + v[2];
        let (u_peak, peak_all, sat_any) = if self.peaks {
            (
                self.u_peak,
                self.u_peak.into_iter().fold(0.0, f64::max),
                self.sat_any as f64 / n,
            )
        } else {
            (nan3, f64::NAN, f64::NAN)
        };
        Effort {
            u_rms: s.u2.map(|v| (v / n).sqrt()),
            du_rms: s.du2.map(|v| (v / n).sqrt()),
            u_peak,
            saturation: s.sat.map(|v| v / n),
            u_rms_all: (total(s.u2) / (3.0 * n)).sqrt(),
            du_rms_all: (total(s.du2) / (3.0 * n)).sqrt(),
            u_peak_all: peak_all,
            saturation_any: sat_any,
            effort_share: s.u2[1] / (s.u2[1] + s.u2[2]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms() {
        // e_x = 3, e_y = 4 constant: ATE 5, TESD 0; ITAE_x = ts * sum t_k * 3.
        let ts = 0.01;
        let n = 101;
        let mut a = Accumulator::new(10.0);
        for k in 0..n {
            // u_x alternates 1, -1 (du = 2 after the first sample, 1 from
            // rest); u_M is 10 (saturated) throughout, u_S 0.
            let ux = if k % 2 == 0 { 1.0 } else { -1.0 };
            a.add(k as f64 * ts, 3.0, 4.0, 4.0, 0.0, [ux, 10.0, 0.0]);
        }
        let m = a.finish(ts, n, None, &crate::objective::Objective::itae());
        assert!((m.ate - 5.0).abs() < 1e-12);
        assert!(m.tesd.abs() < 1e-9);
        let sum_t: f64 = (0..n).map(|k| k as f64 * ts).sum();
        assert!((m.itae_x - ts * 3.0 * sum_t).abs() < 1e-12);
        assert!((m.itae - ts * sum_t * (3.0 + 4.0 + 4.0) / 4.0).abs() < 1e-12);
        assert_eq!(m.objective, m.itae);
        let e = m.effort;
        assert_eq!(e.u_rms, [1.0, 10.0, 0.0]);
        let du_x = ((1.0 + 4.0 * (n - 1) as f64) / n as f64).sqrt();
        assert!((e.du_rms[0] - du_x).abs() < 1e-12);
        assert!((e.du_rms[1] - (100.0 / n as f64).sqrt()).abs() < 1e-12);
        assert_eq!(e.du_rms[2], 0.0);
        assert_eq!(e.u_peak, [1.0, 10.0, 0.0]);
        assert_eq!(e.saturation, [0.0, 1.0, 0.0]);
        assert_eq!(e.saturation_any, 1.0);
        assert_eq!(e.effort_share, 1.0);
        assert!((e.u_rms_all - (101.0f64 / 3.0).sqrt()).abs() < 1e-12);
        let why = e.reason().unwrap();
        assert!(
            why.contains("du_x") && why.contains("du_ym") && !why.contains("du_ys"),
            "{why}"
        );
        assert!(why.contains("100.0 %"), "{why}");
    }

    #[test]
    fn penalty_ranks_by_survival() {
        assert!(divergence_penalty(10, 100) > divergence_penalty(50, 100));
        assert!(divergence_penalty(99, 100) > 1e9);
    }
}
