//! Optimiser tests on shifted benchmark functions. Thresholds come from
//! `cargo run --release --example optim_calibration` (10 seeds; see
//! docs/optimisers.md): each is about three times the worst of those seeds.

use gantry_rs::optim::bbo::Bbo;
use gantry_rs::optim::functions::{Function, Shifted};
use gantry_rs::optim::gwo::Gwo;
use gantry_rs::optim::iwo::Iwo;
use gantry_rs::optim::settings::{BboSettings, IwoSettings, PsoSettings};
use gantry_rs::optim::{
    build, minimize, Algorithm, Bounds, Budget, Optimizer, Problem, Rng, Run, Settings,
};

const ALL: [Algorithm; 4] = [
    Algorithm::Pso,
    Algorithm::Iwo,
    Algorithm::Gwo,
    Algorithm::Bbo,
];

fn budget(iterations: usize) -> Budget {
    Budget {
        iterations,
        ..Budget::default()
    }
}

#[test]
fn shifted_sphere_accuracy() {
    let p = Shifted::new(Function::Sphere, 18, -5.0, 5.0);
    // Worst of 10 seeds in the calibration: PSO 9.9e-7, IWO 1.3e-4, GWO 3.0,
    // BBO 9.1; initial best about 110.
    let limits = [
        (Algorithm::Pso, 1e-5),
        (Algorithm::Iwo, 1e-3),
        (Algorithm::Gwo, 10.0),
        (Algorithm::Bbo, 25.0),
    ];
    for (a, lim) in limits {
        for seed in [1, 2, 3] {
            let run = minimize(&p, &Settings::default_for(a), budget(199), seed, None).unwrap();
            let best = run.best().1;
            assert!(best < lim, "{a:?} seed {seed}: {best}");
            // The reported best is the value at the reported point.
            assert_eq!(p.value(&run.best().0), best);
        }
    }
}

#[test]
fn shifted_rastrigin_progress() {
    let p = Shifted::new(Function::Rastrigin, 18, -5.0, 5.0);
    // Calibration: final/initial best at most 0.43 over 10 seeds.
    for a in ALL {
        for seed in [4, 5] {
            let run = minimize(&p, &Settings::default_for(a), budget(199), seed, None).unwrap();
            let ratio = run.best().1 / run.history[0].best;
            assert!(ratio < 0.6, "{a:?} seed {seed}: ratio {ratio}");
        }
    }
}

fn history_bits(run: &Run) -> Vec<(usize, usize, u64, u64, u64, Vec<u64>)> {
    run.history
        .iter()
        .map(|r| {
            (
                r.iteration,
                r.evaluations,
                r.best.to_bits(),
                r.mean.to_bits(),
                r.std.to_bits(),
                r.best_x.iter().map(|v| v.to_bits()).collect(),
            )
        })
        .collect()
}

#[test]
fn same_seed_same_history_any_thread_count() {
    let p = Shifted::new(Function::Ackley, 18, -5.0, 5.0);
    for a in ALL {
        let go = |threads: usize, seed: u64| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                minimize(&p, &Settings::default_for(a), budget(30), seed, None).unwrap()
            })
        };
        let h1 = history_bits(&go(1, 7));
        let h2 = history_bits(&go(2, 7));
        assert_eq!(h1, h2, "{a:?}");
        let h3 = history_bits(&go(2, 8));
        assert_ne!(h1, h3, "{a:?}: different seeds must differ");
    }
}

/// Counts every evaluated row.
struct Counting<'a> {
    inner: &'a Shifted,
    count: std::sync::atomic::AtomicUsize,
}

impl Problem for Counting<'_> {
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn lower(&self) -> &[f64] {
        self.inner.lower()
    }
    fn upper(&self) -> &[f64] {
        self.inner.upper()
    }
    fn evaluate(&self, pop: &[f64]) -> Vec<f64> {
        self.count
            .fetch_add(pop.len() / self.dim(), std::sync::atomic::Ordering::SeqCst);
        self.inner.evaluate(pop)
    }
}

#[test]
fn max_evaluations_met_exactly_and_counted() {
    let f = Shifted::new(Function::Sphere, 18, -5.0, 5.0);
    for a in ALL {
        for cap in [1, 29, 31, 1000, 1234] {
            let p = Counting {
                inner: &f,
                count: 0.into(),
            };
            let b = Budget {
                iterations: 10_000,
                max_evaluations: Some(cap),
                ..Budget::default()
            };
            let run = minimize(&p, &Settings::default_for(a), b, 3, None).unwrap();
            let counted = p.count.load(std::sync::atomic::Ordering::SeqCst);
            assert_eq!(run.evaluations, cap, "{a:?} cap {cap}");
            assert_eq!(counted, cap, "{a:?} cap {cap}");
            assert_eq!(run.history.last().unwrap().evaluations, cap);
        }
    }
}

#[test]
fn iwo_population_and_seed_counts() {
    let s = IwoSettings::default();
    // Best plant s_max seeds, worst s_min, linear in rank.
    assert_eq!(Iwo::seed_count(0, 30, &s), 5);
    assert_eq!(Iwo::seed_count(29, 30, &s), 0);
    assert_eq!(
        Iwo::seed_count(15, 30, &s),
        (5.0 * 14.0 / 29.0f64).floor() as usize
    );
    // Sigma schedule: sigma_initial at t = 0, sigma_final at t = T, and
    // ((T - t)/T)^2 in between.
    assert_eq!(Iwo::sigma(0, 200, &s), 0.5);
    assert_eq!(Iwo::sigma(200, 200, &s), 0.001);
    let mid = Iwo::sigma(100, 200, &s);
    assert!((mid - (0.25 * (0.5 - 0.001) + 0.001)).abs() < 1e-15);
    // Evaluations per iteration follow the population size exactly.
    let f = Shifted::new(Function::Sphere, 5, -5.0, 5.0);
    let b = Bounds::new(f.lower.clone(), f.upper.clone()).unwrap();
    let mut opt = Iwo::new(s.clone(), b, 50, Rng::new(1), None);
    let mut m = 0usize;
    for it in 0..20 {
        let cand = opt.ask();
        let rows = cand.len() / 5;
        let expect = if it == 0 {
            10
        } else {
            (0..m).map(|r| Iwo::seed_count(r, m, &s)).sum()
        };
        assert_eq!(rows, expect, "iteration {it}");
        opt.tell(&f.evaluate(&cand));
        m = opt.population_size();
        assert!(m <= 30);
    }
    assert_eq!(m, 30);
}

#[test]
fn gwo_a_schedule() {
    assert_eq!(Gwo::a_of(1, 200), 2.0);
    assert!((Gwo::a_of(200, 200) - 0.01).abs() < 1e-15);
    let d = Gwo::a_of(2, 200) - Gwo::a_of(1, 200);
    for t in 1..200 {
        assert!(((Gwo::a_of(t + 1, 200) - Gwo::a_of(t, 200)) - d).abs() < 1e-12);
    }
}

#[test]
fn bbo_rates_and_elitism() {
    let s = BboSettings::default();
    // Best: highest emigration E, no immigration; worst: the reverse.
    assert_eq!(Bbo::rates(0, 30, &s), (0.0, 1.0));
    let (l, m) = Bbo::rates(29, 30, &s);
    assert!((l - (1.0 - 1.0 / 30.0)).abs() < 1e-15 && (m - 1.0 / 30.0).abs() < 1e-15);
    let f = Shifted::new(Function::Rastrigin, 6, -5.0, 5.0);
    let b = Bounds::new(f.lower.clone(), f.upper.clone()).unwrap();
    let mut opt = Bbo::new(s.clone(), b, Rng::new(2), None);
    let cand = opt.ask();
    assert_eq!(cand.len() / 6, 30);
    opt.tell(&f.evaluate(&cand));
    let mut prev = opt.population_fitness();
    for _ in 0..30 {
        let cand = opt.ask();
        assert_eq!(cand.len() / 6, 28, "elites are not re-evaluated");
        opt.tell(&f.evaluate(&cand));
        let now = opt.population_fitness();
        // The two elites survive: the new best two are no worse.
        assert!(now[0] <= prev[0] && now[1] <= prev[1]);
        prev = now;
    }
}

#[test]
fn pso_velocity_clamp() {
    let f = Shifted::new(Function::Rastrigin, 8, -5.0, 5.0);
    let b = Bounds::new(f.lower.clone(), f.upper.clone()).unwrap();
    let s = PsoSettings {
        vmax: 0.3,
        w: 1.5,
        c1: 3.0,
        c2: 3.0,
        ..PsoSettings::default()
    };
    let mut opt = gantry_rs::optim::pso::Pso::new(s, b, Rng::new(3), None);
    for _ in 0..40 {
        let prev_x = opt.ask();
        opt.tell(&f.evaluate(&prev_x));
        assert!(opt.velocities().iter().all(|v| v.abs() <= 0.3));
        assert!(prev_x.iter().all(|x| (-5.0..=5.0).contains(x)));
    }
}

#[test]
fn common_initial_population() {
    let f = Shifted::new(Function::Sphere, 4, -5.0, 5.0);
    let init: Vec<f64> = (0..30 * 4).map(|i| -4.0 + (i % 9) as f64).collect();
    for a in ALL {
        let b = Bounds::new(f.lower.clone(), f.upper.clone()).unwrap();
        let mut opt = build(&Settings::default_for(a), b, 10, 1, Some(&init)).unwrap();
        let first = opt.ask();
        let n = first.len();
        assert_eq!(&first[..], &init[..n], "{a:?}");
    }
    let b = Bounds::new(f.lower.clone(), f.upper.clone()).unwrap();
    assert!(build(
        &Settings::default_for(Algorithm::Pso),
        b,
        10,
        1,
        Some(&init[..8])
    )
    .is_err());
}

#[test]
fn settings_validation() {
    let e = Settings::from_json("gwo", r#"{"population": 3}"#).unwrap_err();
    assert_eq!(e.field, "gwo.population");
    let e = Settings::from_json("iwo", r#"{"sigma_final": -1.0}"#).unwrap_err();
    assert_eq!(e.field, "iwo.sigma_final");
    let e = Settings::from_json("pso", r#"{"inertia": 0.5}"#).unwrap_err();
    assert!(
        e.to_string().contains("inertia") && e.to_string().contains("vmax"),
        "{e}"
    );
    assert!(Settings::from_json("aco", "{}").is_err());
    let s = Settings::from_json("pso", r#"{"w": 0.721, "c1": 1.193}"#).unwrap();
    assert_eq!(
        s,
        Settings::Pso(PsoSettings {
            w: 0.721,
            c1: 1.193,
            ..PsoSettings::default()
        })
    );
    assert!(Bounds::new(vec![0.0, 1.0], vec![1.0, 1.0]).is_err());
}

#[test]
fn checkpoint_round_trip_resumes_bit_identically() {
    let p = Shifted::new(Function::Rastrigin, 7, -5.0, 5.0);
    for a in ALL {
        let b = Bounds::new(p.lower.clone(), p.upper.clone()).unwrap();
        let opt = build(&Settings::default_for(a), b, 25, 9, None).unwrap();
        let mut whole = Run::new(opt, 7, budget(25));
        let mut split = whole.clone();
        while whole.step(&p).is_some() {}
        for _ in 0..10 {
            split.step(&p);
        }
        let text = split.to_json();
        let mut resumed = Run::from_json(&text).unwrap();
        while resumed.step(&p).is_some() {}
        assert_eq!(history_bits(&whole), history_bits(&resumed), "{a:?}");
        assert_eq!(whole.evaluations, resumed.evaluations);
    }
    assert!(Run::from_json("{\"not\": 1}").is_err());
}
