//! Shifted benchmark functions for tests and benches. The optimum `o` is
//! moved away from the box centre and from zero:
//! `o_d = lo + (hi - lo) (0.2 + 0.55 frac(0.618034 (d + 1)))`, so each
//! coordinate lies in [0.2, 0.75] of its range, never at the centre pattern.

use super::Problem;
use rayon::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Function {
    Sphere,
    Rastrigin,
    Rosenbrock,
    Ackley,
    Griewank,
}

impl Function {
    pub fn parse(name: &str) -> Option<Function> {
        Some(match name {
            "sphere" => Function::Sphere,
            "rastrigin" => Function::Rastrigin,
            "rosenbrock" => Function::Rosenbrock,
            "ackley" => Function::Ackley,
            "griewank" => Function::Griewank,
            _ => return None,
        })
    }

    /// The unshifted function at `z` (optimum 0 at z = 0; Rosenbrock's at
    /// z = 0 too, by evaluating it at z + 1).
    pub fn base(self, z: &[f64]) -> f64 {
        let n = z.len() as f64;
        match self {
            Function::Sphere => z.iter().map(|v| v * v).sum(),
            Function::Rastrigin => {
                10.0 * n
                    + z.iter()
                        .map(|v| v * v - 10.0 * (std::f64::consts::TAU * v).cos())
                        .sum::<f64>()
            }
            Function::Rosenbrock => z
                .windows(2)
                .map(|w| {
                    let (a, b) = (w[0] + 1.0, w[1] + 1.0);
                    100.0 * (b - a * a).powi(2) + (1.0 - a).powi(2)
                })
                .sum(),
            Function::Ackley => {
                let s1 = z.iter().map(|v| v * v).sum::<f64>() / n;
                let s2 = z
                    .iter()
                    .map(|v| (std::f64::consts::TAU * v).cos())
                    .sum::<f64>()
                    / n;
                -20.0 * (-0.2 * s1.sqrt()).exp() - s2.exp() + 20.0 + std::f64::consts::E
            }
            Function::Griewank => {
                let s = z.iter().map(|v| v * v).sum::<f64>() / 4000.0;
                let p: f64 = z
                    .iter()
                    .enumerate()
                    .map(|(i, v)| (v / ((i + 1) as f64).sqrt()).cos())
                    .product();
                s - p + 1.0
            }
        }
    }
}

/// A shifted function on a box.
#[derive(Debug, Clone)]
pub struct Shifted {
    pub function: Function,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub optimum: Vec<f64>,
}

impl Shifted {
    pub fn new(function: Function, dim: usize, lo: f64, hi: f64) -> Shifted {
        let optimum = (0..dim)
            .map(|d| {
                let fr = (0.618_034 * (d + 1) as f64).fract();
                lo + (hi - lo) * (0.2 + 0.55 * fr)
            })
            .collect();
        Shifted {
            function,
            lower: vec![lo; dim],
            upper: vec![hi; dim],
            optimum,
        }
    }

    pub fn value(&self, x: &[f64]) -> f64 {
        let z: Vec<f64> = x.iter().zip(&self.optimum).map(|(a, o)| a - o).collect();
        self.function.base(&z)
    }
}

impl Problem for Shifted {
    fn dim(&self) -> usize {
        self.lower.len()
    }
    fn lower(&self) -> &[f64] {
        &self.lower
    }
    fn upper(&self) -> &[f64] {
        &self.upper
    }
    fn evaluate(&self, pop: &[f64]) -> Vec<f64> {
        pop.par_chunks(self.dim()).map(|x| self.value(x)).collect()
    }
}
