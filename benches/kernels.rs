//! Criterion benches of the simulation kernels: `cargo bench --bench kernels`.

use criterion::{criterion_group, criterion_main, Criterion};
use gantry_rs::fractional::{FracOp, OustaloupConfig};
use gantry_rs::fuzzy::{Fuzzy, FuzzyConfig};
use gantry_rs::sim::lanes::{LaneGroup, SingleLoop, LANES};
use gantry_rs::{Config, Simulator};
use std::hint::black_box;

fn closed_loop(c: &mut Criterion) {
    let cfg = Config::default();
    let sim = Simulator::new(&cfg).unwrap();
    let sc = sim.scenarios(&["star"]).unwrap();
    let p = gantry_rs::presets::paper("GWO").unwrap();
    let gwo = p.to_vector();
    c.bench_function("closed_loop_reference_star_10s_1kHz", |b| {
        b.iter(|| black_box(sim.run(black_box(&p), &sc[0], None).unwrap()))
    });
    let cand = sim.candidate(&p).unwrap();
    let fast = SingleLoop::<3>::new(&sim.cfg, &sim.plant, [&cand]).unwrap();
    c.bench_function("closed_loop_fast_star_10s_1kHz", |b| {
        b.iter(|| black_box(fast.run(black_box(&sc[0]))[0]))
    });
    let lanes = LaneGroup::<3>::new(&sim.cfg, &sim.plant, [&cand; LANES]).unwrap();
    c.bench_function("closed_loop_lanes4_star_10s_1kHz", |b| {
        b.iter(|| black_box(lanes.run(black_box(&sc[0]))))
    });
    c.bench_function("closed_loop_lanes4_itae_star_10s_1kHz", |b| {
        b.iter(|| black_box(lanes.run_fitness(black_box(&sc[0]))))
    });
    let all = sim.scenarios(&["circle", "heart", "bow", "star"]).unwrap();
    c.bench_function("fitness_four_contours", |b| {
        b.iter(|| black_box(sim.fitness(black_box(&gwo), &all).unwrap()))
    });
}

fn kernels(c: &mut Criterion) {
    let f = Fuzzy::new(FuzzyConfig::default());
    c.bench_function("flc_fast_1000", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for i in 0..1000 {
                let x = -1.1 + 0.0022 * i as f64;
                acc += f.eval(black_box(x), black_box(-x * 0.7));
            }
            acc
        })
    });
    c.bench_function("flc_plain_1000", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for i in 0..1000 {
                let x = -1.1 + 0.0022 * i as f64;
                acc += f.eval_plain(black_box(x), black_box(-x * 0.7));
            }
            acc
        })
    });
    let op = FracOp::new(-1.6, &OustaloupConfig::default(), 1e-3, "q").unwrap();
    c.bench_function("frac_op_1000", |b| {
        b.iter(|| {
            let mut st = op.state();
            let mut acc = 0.0;
            for i in 0..1000 {
                acc += op.step(&mut st, black_box((i as f64 * 0.01).sin()));
            }
            acc
        })
    });
}

fn population(c: &mut Criterion) {
    let cfg = Config::default();
    let sim = Simulator::new(&cfg).unwrap();
    let all = sim.scenarios(&["circle", "heart", "bow", "star"]).unwrap();
    // 30 candidates: the GWO preset with small deterministic perturbations.
    let gwo = gantry_rs::presets::paper("GWO").unwrap().to_vector();
    let pop: Vec<f64> = (0..30 * 18)
        .map(|i| (gwo[i % 18] + 0.01 * ((i * 7919 % 13) as f64 - 6.0)).clamp(0.1, 1.9))
        .collect();
    let mut group = c.benchmark_group("population_30x4");
    group.sample_size(10);
    for threads in [1usize, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        group.bench_function(format!("threads_{threads}"), |b| {
            b.iter(|| pool.install(|| black_box(sim.fitness_batch(&pop, 18, &all))))
        });
    }
    // Early abandoning's contour-by-contour schedule with limits no row
    // reaches: its overhead over the plain batch.
    let inf = vec![f64::INFINITY; pop.len() / 18];
    group.bench_function("within_no_cut_threads_2", |b| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        b.iter(|| pool.install(|| black_box(sim.fitness_batch_within(&pop, 18, &all, &inf))))
    });
    group.finish();
}

/// The paper's X axis model, discretised: one ZOH step (output and state
/// update) 1 000 times, in the realisation the simulator uses (modal) and in
/// the companion form.
fn plant(c: &mut Criterion) {
    use gantry_rs::plant::{DiscreteSiso, RealisationChoice};
    let cfg = Config::default();
    for (name, choice) in [
        ("plant_step_1000", RealisationChoice::Modal),
        ("plant_step_1000_companion", RealisationChoice::Companion),
    ] {
        let d = DiscreteSiso::realise(&cfg.plant.x, cfg.ts, choice);
        c.bench_function(name, |b| {
            b.iter(|| {
                let mut x = vec![0.0; d.n];
                let mut tmp = vec![0.0; d.n];
                let mut acc = 0.0;
                for i in 0..1000 {
                    acc += d.output(&x);
                    d.advance(&mut x, &mut tmp, black_box((i as f64 * 0.01).sin()));
                }
                acc
            })
        });
    }
}

/// A whole GWO tune with a small budget (population 8, 4 iterations: 40
/// evaluations on the star), on the default thread pool.
fn tune(c: &mut Criterion) {
    use gantry_rs::optim::{Algorithm, Budget, Settings};
    let cfg = Config::default();
    let settings = Settings::from_json(Algorithm::Gwo.name(), r#"{"population": 8}"#).unwrap();
    let mut group = c.benchmark_group("tune");
    group.sample_size(10);
    group.bench_function("gwo_pop8_iter4_star", |b| {
        b.iter(|| {
            let budget = Budget {
                iterations: Some(4),
                ..Budget::default()
            };
            black_box(gantry_rs::tuning::tune(&cfg, &["star"], &settings, budget, 0).unwrap())
        })
    });
    group.finish();
}

criterion_group!(benches, closed_loop, kernels, plant, population, tune);
criterion_main!(benches);
