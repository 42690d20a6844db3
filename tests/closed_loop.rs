//! Rust-side integration tests of the closed loop (no Python needed).

use gantry_rs::presets::paper;
use gantry_rs::{Config, Params, Simulator};

fn short() -> Config {
    Config {
        duration: 2.0,
        ..Config::default()
    }
}

#[test]
fn batch_is_thread_count_independent_and_ordered() {
    let sim = Simulator::new(&short()).unwrap();
    let sc = sim.scenarios(&["circle", "star"]).unwrap();
    let mut pop = Vec::new();
    let mut s = 1u64;
    for _ in 0..12 * 18 {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        pop.push(0.1 + 1.8 * ((s >> 11) as f64 / (1u64 << 53) as f64));
    }
    let run = |threads: usize| -> Vec<f64> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| sim.fitness_batch(&pop, 18, &sc))
            .into_iter()
            .map(|r| r.unwrap())
            .collect()
    };
    let one = run(1);
    let two = run(2);
    assert_eq!(
        one.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
        two.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
    );
    for (i, row) in pop.chunks(18).enumerate() {
        assert_eq!(sim.fitness(row, &sc).unwrap().to_bits(), one[i].to_bits());
    }
}

#[test]
fn divergence_penalty_is_finite_and_ranked() {
    let cfg = Config {
        abort_error: 300.0,
        ..short()
    };
    let sim = Simulator::new(&cfg).unwrap();
    let sc = sim.scenarios(&["circle"]).unwrap();
    let m = sim.run(&paper("GWO").unwrap(), &sc[0], None).unwrap();
    assert!(m.diverged);
    let k = (m.diverged_at.unwrap() / cfg.ts).round() as usize;
    let n = sc[0].n();
    assert_eq!(m.itae, 1e9 * (2.0 - k as f64 / n as f64));
    assert_eq!(m.samples, k);
}

#[test]
fn errors_name_fields() {
    let mut v = paper("GWO").unwrap().to_vector();
    v[10] = 2.0;
    let e = Params::from_vector(&v).unwrap_err();
    assert_eq!(e.field, "ym.mu");
    let cfg = Config {
        ts: -1.0,
        ..Config::default()
    };
    assert_eq!(Simulator::new(&cfg).unwrap_err().field, "ts");
}
