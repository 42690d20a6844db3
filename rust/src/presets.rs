//! The paper's tuned gains (Table 4), entered by name, and the named
//! simulation conventions (`preset = "paper"` in a config file).
//!
//! Table 4 prints each axis as (Ke, mu, Kde, lambda, beta, alpha), not in the
//! parameter vector's order; [`row`] takes the table's order and binds each
//! value to its named field, so nothing depends on positions.

use crate::config::{AxisScale, Config};
use crate::controller::{AxisGains, Params};
use crate::error::{Error, Result};

pub const PRESET_NAMES: [&str; 4] = ["PSO", "IWO", "BBO", "GWO"];

/// One Table 4 row in the table's column order (Ke, mu, Kde, lambda, beta, alpha).
const fn row(ke: f64, mu: f64, kde: f64, lambda: f64, beta: f64, alpha: f64) -> AxisGains {
    AxisGains {
        ke,
        kde,
        alpha,
        beta,
        mu,
        lambda,
    }
}

/// `paper:GWO`, `GWO` or `gwo`: Table 4 as printed.
pub fn paper(name: &str) -> Result<Params> {
    Ok(Params::fofpid(table4(name)?, None))
}

/// Table 4's rows for `name` (X, YM, YS), as printed.
fn table4(name: &str) -> Result<[AxisGains; 3]> {
    let key = name.trim();
    let key = key
        .strip_prefix("paper:")
        .or_else(|| key.strip_prefix("PAPER:"))
        .unwrap_or(key)
        .to_ascii_uppercase();
    let axes = match key.as_str() {
        "PSO" => [
            row(1.8931, 0.1097, 0.4520, 1.5940, 1.9000, 0.9726),
            row(0.4488, 0.1000, 1.9000, 1.4877, 1.9000, 0.8245),
            row(1.2828, 0.142, 1.9000, 1.4889, 1.4156, 0.6118),
        ],
        "IWO" => [
            row(1.8237, 0.2757, 1.8330, 1.6256, 1.4351, 1.1889),
            row(1.8866, 0.1012, 1.6841, 1.5311, 1.8837, 0.7184),
            row(1.8302, 0.1000, 1.7325, 1.5320, 1.9000, 0.7267),
        ],
        "BBO" => [
            row(1.8980, 0.1006, 1.8914, 1.6927, 1.9000, 0.6967),
            row(1.7297, 0.4819, 0.7888, 1.4647, 1.6594, 0.8007),
            row(1.8914, 0.4146, 1.1917, 1.4872, 1.3578, 0.6606),
        ],
        "GWO" => [
            row(1.3132, 0.1285, 1.8970, 1.6103, 1.8326, 1.0344),
            row(1.8825, 0.1085, 1.4989, 1.3023, 1.8645, 1.4217),
            row(1.8992, 0.2610, 1.7539, 1.3435, 1.8493, 1.3241),
        ],
        _ => {
            return Err(Error::params(
                "preset",
                format!(
                    "unknown preset {name:?}; valid: {} (optionally as paper:NAME)",
                    PRESET_NAMES.join(", ")
                ),
            ))
        }
    };
    Ok(axes)
}

/// Names of the simulation conventions ([`conventions`]).
pub const CONVENTION_NAMES: [&str; 2] = ["spec", "paper"];

/// The normalisation recovered from the paper's Tables 4 and 5 by inverse
/// calibration (`calibrate-paper`; docs/reproduction.md), log10 of X's
/// `e_scale`, `de_scale`, `u_scale`, then the same for both Y axes.
pub const PAPER_SCALES_LOG10: [f64; 6] = [
    2.6136816724302574,
    4.438769863847084,
    0.8622830361868192,
    1.7231325019281944,
    1.8186199497741338,
    0.4848205852362792,
];

/// Named simulation conventions: `"spec"`, the specification's defaults
/// (`Config::default()`); `"paper"`, the conventions recovered from the
/// paper: [`PAPER_SCALES_LOG10`] as the scales (converted as tuned scales
/// are, [`crate::controller::scale_of_log`]) and the Y coupling models
/// omitted (their numerators zero), everything else the defaults. (How the
/// paper's Table 4 is read and what its ATE measures are not simulation
/// settings; the Python `paper_case` applies them.)
pub fn conventions(name: &str) -> Result<Config> {
    let mut c = Config::default();
    match name {
        "spec" => {}
        "paper" => {
            let s = PAPER_SCALES_LOG10.map(crate::controller::scale_of_log);
            c.axes.x = AxisScale::from_array([s[0], s[1], s[2]]);
            c.axes.ym = AxisScale::from_array([s[3], s[4], s[5]]);
            c.axes.ys = c.axes.ym;
            c.plant.ms.num = vec![0.0];
            c.plant.sm.num = vec![0.0];
        }
        other => {
            return Err(Error::config(
                "preset",
                format!(
                    "unknown conventions {other:?}; valid: {}",
                    CONVENTION_NAMES.join(", ")
                ),
            ))
        }
    }
    Ok(c)
}

/// How Table 4 is read under a config: `"mu-lambda"` (each axis's mu and
/// lambda exchanged, the reading recovered with the paper's conventions)
/// when `cfg` is the `"paper"` conventions, with or without `tune_scales`
/// and whatever its objective, realism and anti-windup (they change what is
/// tuned or simulated, not what the published gains mean); `"literal"`
/// otherwise. The Python `table4_reading` is this function.
pub fn table4_reading(cfg: &Config) -> Result<&'static str> {
    let mut c = cfg.clone();
    c.tune_scales = false;
    c.objective = Default::default();
    c.realism = Default::default();
    c.anti_windup = Default::default();
    // Neither the law tuned nor the plants a tuning combines change how the
    // paper's FOFPID gains read on its plant.
    c.controller = Default::default();
    c.plant_set = Default::default();
    let d = Config::default();
    c.tune_kc = d.tune_kc;
    c.kc_bounds = d.kc_bounds;
    Ok(if c == conventions("paper")? {
        "mu-lambda"
    } else {
        "literal"
    })
}

/// Table 4's gains for `name` read as [`table4_reading`] reads them under
/// `cfg`, with the reading's name: the same gains the report and the
/// Python `paper_case` run under the paper's conventions.
pub fn paper_for(name: &str, cfg: &Config) -> Result<(Params, &'static str)> {
    let mut axes = table4(name)?;
    let reading = table4_reading(cfg)?;
    if reading == "mu-lambda" {
        for g in axes.iter_mut() {
            std::mem::swap(&mut g.mu, &mut g.lambda);
        }
    }
    Ok((Params::fofpid(axes, None), reading))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table4_is_read_as_the_conventions_say() {
        let paper_cfg = conventions("paper").unwrap();
        let (p, reading) = paper_for("GWO", &paper_cfg).unwrap();
        assert_eq!(reading, "mu-lambda");
        let printed = paper("GWO").unwrap();
        for a in 0..3 {
            let (q, r) = (printed.axis(a), p.axis(a));
            // (Ke, Kde, alpha, beta, mu, lambda): mu and lambda exchanged.
            assert_eq!((r[0], r[1], r[2], r[3]), (q[0], q[1], q[2], q[3]));
            assert_eq!((r[4], r[5]), (q[5], q[4]));
        }
        let mut tuned = paper_cfg.clone();
        tuned.tune_scales = true;
        tuned.anti_windup.method = crate::controller::AntiWindupMethod::BackCalculation;
        tuned.plant_set.perturbed = 2;
        tuned.controller = crate::controller::Law::Pid;
        assert_eq!(table4_reading(&tuned).unwrap(), "mu-lambda");
        let (q, reading) = paper_for("gwo", &Config::default()).unwrap();
        assert_eq!((reading, q), ("literal", printed));
        let mut other = paper_cfg;
        other.ts = 2e-3;
        assert_eq!(table4_reading(&other).unwrap(), "literal");
    }

    #[test]
    fn conventions_by_name() {
        assert_eq!(conventions("spec").unwrap(), Config::default());
        let p = conventions("paper").unwrap();
        assert_eq!(p.axes.ym, p.axes.ys);
        assert_eq!(p.axes.x.e_scale, 10f64.powf(PAPER_SCALES_LOG10[0]));
        assert_eq!(
            (p.plant.ms.num.clone(), p.plant.sm.num.clone()),
            (vec![0.0], vec![0.0])
        );
        assert_eq!(p.plant.ms.den, Config::default().plant.ms.den);
        assert_eq!(conventions("papr").unwrap_err().field, "preset");
        // A TOML file starts from its preset; its own keys override it.
        let t =
            Config::from_toml("preset = \"paper\"\nts = 5e-4\n[axes.x]\ne_scale = 7.0\n").unwrap();
        assert_eq!(
            (t.ts, t.axes.x.e_scale, t.axes.x.de_scale),
            (5e-4, 7.0, p.axes.x.de_scale)
        );
        assert_eq!((t.plant.clone(), t.axes.ym), (p.plant.clone(), p.axes.ym));
        let e = Config::from_toml("preset = \"none\"\n").unwrap_err();
        assert_eq!(e.field, "preset");
        let e = Config::from_toml("preset = 3\n").unwrap_err();
        assert_eq!(e.field, "preset");
    }

    #[test]
    fn gwo_vector_order() {
        let v = paper("paper:GWO").unwrap().to_vector();
        assert_eq!(&v[..6], &[1.3132, 1.8970, 1.0344, 1.8326, 0.1285, 1.6103]);
        assert!(paper("ACO").is_err());
        assert_eq!(paper("gwo").unwrap(), paper("GWO").unwrap());
    }
}
