//! Runs the fast closed loop on the star many times, for profilers:
//! `cargo build --release --example fast_profile && target/release/examples/fast_profile 200 [lanes|population [threads]]`
//! (with `lanes`, four candidates per run through the lane-batched loop;
//! with `population`, each rep is one 30 x 4-contour population evaluation
//! on `threads` threads (default 1), as `benches/kernels.rs` times it).
//! `CONVENTIONS=paper` in the environment runs under the recovered paper
//! conventions (`presets::conventions`) instead of the specification's;
//! `OBJECTIVE=effort` (or `constrained`) runs the fitness under that
//! objective instead of the paper's ITAE.
use gantry_rs::sim::lanes::{LaneGroup, SingleLoop, LANES};
use gantry_rs::Simulator;

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let mode = std::env::args().nth(2).unwrap_or_default();
    let conventions = std::env::var("CONVENTIONS").unwrap_or_else(|_| "spec".into());
    let mut cfg = gantry_rs::presets::conventions(&conventions).unwrap_or_else(|e| panic!("{e}"));
    if let Ok(kind) = std::env::var("OBJECTIVE") {
        cfg.objective.kind =
            gantry_rs::objective::ObjectiveKind::parse(&kind).unwrap_or_else(|e| panic!("{e}"));
    }
    let sim = Simulator::new(&cfg).unwrap();
    let sc = sim.scenarios(&["star"]).unwrap();
    let p = gantry_rs::presets::paper("GWO").unwrap();
    let cand = sim.candidate(&p).unwrap();
    let fl = SingleLoop::<3>::new(&sim.cfg, &sim.plant, [&cand]).unwrap();
    let lanes = LaneGroup::<3>::new(&sim.cfg, &sim.plant, [&cand; LANES]).unwrap();
    let all = sim.scenarios(&["circle", "heart", "bow", "star"]).unwrap();
    let gwo = p.to_vector();
    let pop: Vec<f64> = (0..30 * 18)
        .map(|i| (gwo[i % 18] + 0.01 * ((i * 7919 % 13) as f64 - 6.0)).clamp(0.1, 1.9))
        .collect();
    let threads: usize = std::env::args()
        .nth(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    let mut acc = 0.0;
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        match mode.as_str() {
            "lanes" => acc += lanes.run_fitness(&sc[0])[0],
            "population" => {
                acc += pool.install(|| sim.fitness_batch(&pop, 18, &all))[0]
                    .as_ref()
                    .unwrap()
            }
            _ => acc += fl.run(&sc[0])[0].itae,
        }
    }
    let dt = t0.elapsed().as_secs_f64() / reps as f64;
    if mode == "population" {
        println!(
            "{reps} populations, {:.2} ms each (checksum {acc:.6e})",
            dt * 1e3
        );
    } else {
        println!(
            "{reps} runs, {:.3} ms per contour, {:.1} ns per axis-step (checksum {acc:.6e})",
            dt * 1e3,
            dt * 1e9 / 30_003.0
        );
    }
}
