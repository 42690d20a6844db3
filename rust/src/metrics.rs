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
}

/// The metric names users rely on, in the order [`Metrics::named`] gives them.
pub const METRIC_NAMES: [&str; 14] = [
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
];

/// One metric's value: a number, a flag, or a time that may be absent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MetricValue {
    Num(f64),
    Flag(bool),
    Time(Option<f64>),
}

impl Metrics {
    /// Every metric with its name, in [`METRIC_NAMES`] order.
    pub fn named(&self) -> [(&'static str, MetricValue); 14] {
        use MetricValue::{Flag, Num, Time};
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

/// A lower bound on a contour's final ITAE from the sums of its first
/// samples (a run that has not stopped): the run either ends, and its sums
/// only grow (adding non-negative terms never lowers a sum in IEEE
/// arithmetic, and [`contour_itae`] is monotone in each sum), or diverges
/// later, and its penalty is at least 1e9.
#[inline]
pub fn contour_itae_bound(partial: [f64; 4], ts: f64) -> f64 {
    contour_itae(partial, ts).min(PENALTY_FLOOR)
}

/// The least divergence penalty: [`divergence_penalty`] of a run stopped
/// before its last sample is at least this.
pub const PENALTY_FLOOR: f64 = 1e9;

/// Streaming accumulator, fed one sample at a time in the closed loop.
#[derive(Debug, Clone, Default)]
pub struct Accumulator {
    itae: [f64; 4],
    n: usize,
    mean: f64,
    m2: f64,
    max_sync: f64,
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
    pub fn new() -> Self {
        Self::default()
    }

    #[inline]
    pub fn add(&mut self, t: f64, ex: f64, eym: f64, eys: f64, esync: f64) {
        self.itae[0] += t * ex.abs();
        self.itae[1] += t * eym.abs();
        self.itae[2] += t * eys.abs();
        self.itae[3] += t * esync.abs();
        let ey = 0.5 * (eym + eys);
        let e = (ex * ex + ey * ey).sqrt();
        // Welford's update for the mean and population variance.
        self.n += 1;
        let d = e - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (e - self.mean);
        self.max_sync = self.max_sync.max(esync.abs());
        self.max_error = self.max_error.max(e);
    }

    /// An accumulator holding only ITAE sums (of `t_k |e_k|`, per error in
    /// the order x, ym, ys, sync) and a sample count: what the fitness needs.
    /// Summed in the order [`Accumulator::add`] sums them, the ITAE values
    /// of `finish` are the same bits; the other metrics are not computed.
    pub fn from_itae(itae: [f64; 4], samples: usize) -> Self {
        Accumulator {
            itae,
            n: samples,
            ..Self::default()
        }
    }

    pub fn add_contour_error(&mut self, d: f64) {
        self.ce_sum += d;
        self.ce_max = self.ce_max.max(d);
        self.ce_n += 1;
        let delta = d - self.ce_wmean;
        self.ce_wmean += delta / self.ce_n as f64;
        self.ce_m2 += delta * (d - self.ce_wmean);
    }

    /// Final metrics; `stopped_at` is `Some(k)` when the run diverged at k.
    pub fn finish(&self, ts: f64, n_total: usize, stopped_at: Option<usize>) -> Metrics {
        let it = self.itae.map(|v| v * ts);
        let mean4 = mean_of_four(it);
        let (itae, diverged, at) = match stopped_at {
            Some(k) => (divergence_penalty(k, n_total), true, Some(k as f64 * ts)),
            None => (mean4, false, None),
        };
        let (ate, tesd) = if self.n > 0 {
            (self.mean, (self.m2 / self.n as f64).sqrt())
        } else {
            (f64::NAN, f64::NAN)
        };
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
            max_sync: self.max_sync,
            max_error: self.max_error,
            contour_error_mean: cem,
            contour_error_max: cex,
            contour_error_std: ces,
            diverged,
            diverged_at: at,
            samples: self.n,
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
        let mut a = Accumulator::new();
        for k in 0..n {
            a.add(k as f64 * ts, 3.0, 4.0, 4.0, 0.0);
        }
        let m = a.finish(ts, n, None);
        assert!((m.ate - 5.0).abs() < 1e-12);
        assert!(m.tesd.abs() < 1e-9);
        let sum_t: f64 = (0..n).map(|k| k as f64 * ts).sum();
        assert!((m.itae_x - ts * 3.0 * sum_t).abs() < 1e-12);
        assert!((m.itae - ts * sum_t * (3.0 + 4.0 + 4.0) / 4.0).abs() < 1e-12);
    }

    #[test]
    fn penalty_ranks_by_survival() {
        assert!(divergence_penalty(10, 100) > divergence_penalty(50, 100));
        assert!(divergence_penalty(99, 100) > 1e9);
    }
}
