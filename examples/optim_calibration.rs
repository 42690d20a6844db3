//! Prints the accuracy each optimiser reaches on shifted benchmark functions
//! (18-D, box [-5, 5]) at an equal budget of 6 000 evaluations (every
//! schedule ending at the budget) over 10 seeds; the thresholds in
//! tests/optim.rs come from this output.
//! `cargo run --release --example optim_calibration`

use gantry_rs::optim::functions::{Function, Shifted};
use gantry_rs::optim::{minimize, Algorithm, Budget, Settings};

fn main() {
    for f in [Function::Sphere, Function::Rastrigin] {
        let p = Shifted::new(f, 18, -5.0, 5.0);
        for a in Algorithm::ALL {
            let s = Settings::default_for(a);
            let mut finals = Vec::new();
            let mut firsts = Vec::new();
            let mut evals = 0;
            let mut worst_ratio: f64 = 0.0;
            for seed in 0..10 {
                let b = Budget::evaluations(6000);
                let run = minimize(&p, &s, b, seed, None).unwrap();
                finals.push(run.best().1);
                evals = run.evaluations;
                worst_ratio = worst_ratio.max(run.best().1 / run.history[0].best);
                firsts.push(run.history[0].best);
            }
            finals.sort_by(f64::total_cmp);
            firsts.sort_by(f64::total_cmp);
            println!(
                "{f:?} {:?} ({evals} evaluations): worst final {:.3e} median {:.3e} best {:.3e}; median initial {:.3e}; worst final/initial {worst_ratio:.3}",
                a,
                finals[9],
                finals[5],
                finals[0],
                firsts[5]
            );
        }
    }
}
