//! The paper's four reference contours (Table 2), in two variants.
//!
//! `published` is Table 2 verbatim wherever the printed data form a valid
//! NURBS; where they do not (the heart's and the star's weight lists are one
//! short), the weights are all ones, the only reading that fits the printed
//! list. `corrected` (the default) also fixes the misprinted control points
//! (specification §3; docs/conventions.md lists each fix).

use crate::error::{Error, Result};
use crate::nurbs::Nurbs;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    #[default]
    Corrected,
    Published,
}

pub const CONTOUR_NAMES: [&str; 4] = ["circle", "heart", "bow", "star"];

const K7: [f64; 10] = [0.0, 0.0, 0.0, 0.25, 0.5, 0.5, 0.75, 1.0, 1.0, 1.0];

/// A paper contour by name (any case: `Star` is the star).
pub fn contour(name: &str, variant: Variant) -> Result<Nurbs> {
    let published = variant == Variant::Published;
    let lower = name.trim().to_ascii_lowercase();
    let (points, knots, weights): (Vec<[f64; 2]>, Vec<f64>, Vec<f64>) = match lower.as_str() {
        "circle" => (
            vec![
                [0.0, 0.0],
                [0.0, 25_000.0],
                [-50_000.0, 25_000.0],
                [-50_000.0, 0.0],
                [-50_000.0, -25_000.0],
                [0.0, -25_000.0],
                [0.0, 0.0],
            ],
            K7.to_vec(),
            vec![1.0, 0.5, 0.5, 1.0, 0.5, 0.5, 1.0],
        ),
        "heart" => (
            vec![
                [0.0, 0.0],
                [-30_000.0, 20_000.0],
                [-20_000.0, 50_000.0],
                [0.0, 36_000.0],
                [20_000.0, 50_000.0],
                [30_000.0, 10_000.0],
                [0.0, 0.0],
            ],
            K7.to_vec(),
            // Printed: six 1s for seven points.
            vec![1.0; 7],
        ),
        "bow" => {
            let (p2, p5) = if published {
                ([-15_000.0, 1.5], [15_000.0, 150_000.0])
            } else {
                ([-15_000.0, 15_000.0], [15_000.0, 15_000.0])
            };
            (
                vec![
                    [0.0, 0.0],
                    [-15_000.0, -15_000.0],
                    p2,
                    [0.0, 0.0],
                    [15_000.0, -15_000.0],
                    p5,
                    [0.0, 0.0],
                ],
                K7.to_vec(),
                vec![1.0, 2.5, 2.5, 1.0, 2.5, 2.5, 1.0],
            )
        }
        "star" => {
            let (p1, p4) = if published {
                ([-2_500.0, -30_000.0], [-1_000.0, 10_000.0])
            } else {
                ([-2_500.0, 30_000.0], [-10_000.0, 10_000.0])
            };
            (
                vec![
                    [0.0, 30_000.0],
                    p1,
                    [-7_500.0, 20_000.0],
                    [-20_000.0, 20_000.0],
                    p4,
                    [-12_500.0, 0.0],
                    [0.0, 7_500.0],
                    [12_500.0, 0.0],
                    [10_000.0, 10_000.0],
                    [20_000.0, 20_000.0],
                    [7_500.0, 20_000.0],
                    [2_500.0, 30_000.0],
                    [0.0, 30_000.0],
                ],
                vec![
                    0.0, 0.0, 0.0, 0.1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.8, 1.0, 1.0, 1.0,
                ],
                // Printed: twelve 1s for thirteen points.
                vec![1.0; 13],
            )
        }
        _ => {
            return Err(Error::contour(
                "contour",
                format!(
                    "unknown contour {name:?}; valid names are {}",
                    CONTOUR_NAMES.join(", ")
                ),
            ))
        }
    };
    Nurbs::new(2, points, knots, weights)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn all_valid_both_variants() {
        for n in CONTOUR_NAMES {
            for v in [Variant::Corrected, Variant::Published] {
                contour(n, v).unwrap();
            }
        }
        assert!(contour("square", Variant::Corrected).is_err());
    }

    #[test]
    fn corrected_bow_and_star_are_mirror_symmetric() {
        for n in ["bow", "star"] {
            let c = contour(n, Variant::Corrected).unwrap();
            let pr = crate::nurbs::Projector::new(&c, 64);
            for i in 0..=200 {
                let u = i as f64 / 200.0;
                let p = c.point(u);
                let (d, _) = pr.project([-p[0], p[1]]);
                assert!(d < 1e-6, "{n} u={u} d={d}");
            }
            let pubc = contour(n, Variant::Published).unwrap();
            let worst = (0..=200)
                .map(|i| {
                    let p = pubc.point(i as f64 / 200.0);
                    crate::nurbs::Projector::new(&pubc, 64)
                        .project([-p[0], p[1]])
                        .0
                })
                .fold(0.0, f64::max);
            assert!(worst > 100.0, "published {n} should not be symmetric");
        }
    }
}
