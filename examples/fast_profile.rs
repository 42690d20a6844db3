//! Runs the fast closed loop on the star many times, for profilers:
//! `cargo build --release --example fast_profile && target/release/examples/fast_profile 200 [lanes]`
//! (with `lanes`, four candidates per run through the lane-batched loop).
use gantry_rs::fast::FastLoop;
use gantry_rs::{Config, Simulator};

fn main() {
    let reps: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let sim = Simulator::new(&Config::default()).unwrap();
    let sc = sim.scenarios(&["star"]).unwrap();
    let p = gantry_rs::presets::paper("GWO").unwrap();
    let fl = FastLoop::<3>::new(&sim, &p).unwrap().unwrap();
    let lanes_mode = std::env::args().nth(2).as_deref() == Some("lanes");
    let lanes = gantry_rs::fast::LaneLoop::<3>::new([&fl; gantry_rs::fast::LANES]);
    let mut acc = 0.0;
    let t0 = std::time::Instant::now();
    for _ in 0..reps {
        if lanes_mode {
            acc += lanes.run_itae(&sc[0])[0];
        } else {
            acc += fl.run(&sc[0]).itae;
        }
    }
    let dt = t0.elapsed().as_secs_f64() / reps as f64;
    println!(
        "{reps} runs, {:.3} ms per contour, {:.1} ns per axis-step (checksum {acc:.6e})",
        dt * 1e3,
        dt * 1e9 / 30_003.0
    );
}
