//! The paper's tuned gains (Table 4), entered by name.
//!
//! Table 4 prints each axis as (Ke, mu, Kde, lambda, beta, alpha), not in the
//! parameter vector's order; [`row`] takes the table's order and binds each
//! value to its named field, so nothing depends on positions.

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

/// `paper:GWO`, `GWO` or `gwo`.
pub fn paper(name: &str) -> Result<Params> {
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
    Ok(Params::fofpid(axes, None))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gwo_vector_order() {
        let v = paper("paper:GWO").unwrap().to_vector();
        assert_eq!(&v[..6], &[1.3132, 1.8970, 1.0344, 1.8326, 0.1285, 1.6103]);
        assert!(paper("ACO").is_err());
        assert_eq!(paper("gwo").unwrap(), paper("GWO").unwrap());
    }
}
