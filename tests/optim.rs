//! Optimiser tests on shifted benchmark functions. Thresholds come from
//! `cargo run --release --example optim_calibration` (10 seeds; see
//! docs/optimisers.md): each is about three times the worst of those seeds.

use gantry_rs::optim::bbo::Bbo;
use gantry_rs::optim::functions::{Function, Shifted};
use gantry_rs::optim::gwo::Gwo;
use gantry_rs::optim::iwo::Iwo;
use gantry_rs::optim::settings::{BboSettings, IwoSettings, PsoSettings, SeedRule};
use gantry_rs::optim::{
    build, minimize, Algorithm, Bounds, Budget, Horizon, Optimizer, Problem, Rng, Run, Settings,
};

const ALL: [Algorithm; 6] = Algorithm::ALL;

fn budget(iterations: usize) -> Budget {
    Budget::iterations(iterations)
}

/// `a` with its default settings on `p` for 6 000 evaluations (the
/// calibration's budget).
fn default_run(p: &Shifted, a: Algorithm, seed: u64) -> Run {
    minimize(
        p,
        &Settings::default_for(a),
        Budget::evaluations(6000),
        seed,
        None,
    )
    .unwrap()
}

#[test]
fn shifted_sphere_accuracy() {
    let p = Shifted::new(Function::Sphere, 18, -5.0, 5.0);
    // Worst of 10 seeds at 6 000 evaluations in the calibration: PSO 9.9e-7,
    // IWO 4.4e-4, GWO 3.0, BBO 9.1, DE 3.5e-3, CMA-ES 1.2e-19; initial best
    // about 110.
    let limits = [
        (Algorithm::Pso, 1e-5),
        (Algorithm::Iwo, 2e-3),
        (Algorithm::Gwo, 10.0),
        (Algorithm::Bbo, 25.0),
        (Algorithm::De, 1e-2),
        (Algorithm::Cmaes, 1e-15),
    ];
    for (a, lim) in limits {
        for seed in [1, 2, 3] {
            let run = default_run(&p, a, seed);
            assert_eq!(run.evaluations, 6000);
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
    // Calibration at 6 000 evaluations: final/initial best at most 0.45
    // over 10 seeds.
    for a in ALL {
        for seed in [4, 5] {
            let run = default_run(&p, a, seed);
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
                iterations: Some(10_000),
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
    let s = IwoSettings {
        seed_rule: SeedRule::Rank,
        ..IwoSettings::default()
    };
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
    let mut opt = Iwo::new(s.clone(), b, Horizon::Iterations(50), Rng::new(1), None);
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
    elites_survive(&f, s, 2, 28);
}

/// BBO over 30 generations on `f`: each asks `per_generation` habitats, and
/// the two elites survive (the new best two are no worse).
fn elites_survive(f: &Shifted, s: BboSettings, seed: u64, per_generation: usize) {
    let dim = f.dim();
    let b = Bounds::new(f.lower.clone(), f.upper.clone()).unwrap();
    let mut opt = Bbo::new(s, b, Rng::new(seed), None);
    let cand = opt.ask();
    assert_eq!(cand.len() / dim, 30);
    opt.tell(&f.evaluate(&cand));
    let mut prev = opt.population_fitness();
    for _ in 0..30 {
        let cand = opt.ask();
        assert_eq!(cand.len() / dim, per_generation);
        opt.tell(&f.evaluate(&cand));
        let now = opt.population_fitness();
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
        let mut opt = build(
            &Settings::default_for(a),
            b,
            Horizon::Iterations(10),
            1,
            Some(&init),
        )
        .unwrap();
        let first = opt.ask();
        let n = first.len();
        assert_eq!(&first[..], &init[..n], "{a:?}");
    }
    let b = Bounds::new(f.lower.clone(), f.upper.clone()).unwrap();
    assert!(build(
        &Settings::default_for(Algorithm::Pso),
        b,
        Horizon::Iterations(10),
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
        let opt = build(
            &Settings::default_for(a),
            b,
            Horizon::Iterations(25),
            9,
            None,
        )
        .unwrap();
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

#[test]
fn schedules_end_where_the_budget_ends() {
    // With only max_evaluations, GWO's a reaches 2/T (one step from 0) on
    // the last move and IWO's sigma reaches sigma_final, whatever the
    // budget and population.
    let f = Shifted::new(Function::Sphere, 6, -5.0, 5.0);
    for budget_evals in [200, 1001, 3000, 6030] {
        for pop in [5, 8, 30] {
            let gwo = Settings::from_json("gwo", &format!(r#"{{"population": {pop}}}"#)).unwrap();
            let run = minimize(&f, &gwo, Budget::evaluations(budget_evals), 1, None).unwrap();
            assert_eq!(run.evaluations, budget_evals);
            let moves = budget_evals.div_ceil(pop) - 1;
            assert_eq!(run.iteration - 1, moves, "gwo {budget_evals}/{pop}");
            let a = run.optimizer().schedule().unwrap();
            let step = 2.0 / moves as f64;
            assert!(
                (a - step).abs() < 1e-12,
                "gwo {budget_evals}/{pop}: a = {a}"
            );
            let iwo = Settings::from_json(
                "iwo",
                &format!(
                    r#"{{"initial_population": {}, "max_population": {pop}}}"#,
                    pop.min(10)
                ),
            )
            .unwrap();
            let run = minimize(&f, &iwo, Budget::evaluations(budget_evals), 1, None).unwrap();
            assert_eq!(run.evaluations, budget_evals);
            let sigma = run.optimizer().schedule().unwrap();
            assert_eq!(sigma, 0.001, "iwo {budget_evals}/{pop}");
            // The run did not end at an iteration cap.
            assert_eq!(run.stop, Some(gantry_rs::optim::StopReason::MaxEvaluations));
        }
    }
    // Both given: the schedule runs over the iterations, and the run stops
    // at whichever comes first, saying which.
    let gwo = Settings::default_for(Algorithm::Gwo);
    let both = |it: usize, ev: usize| Budget {
        iterations: Some(it),
        max_evaluations: Some(ev),
        ..Budget::default()
    };
    let run = minimize(&f, &gwo, both(10, 100_000), 1, None).unwrap();
    assert_eq!(run.stop, Some(gantry_rs::optim::StopReason::Iterations));
    assert_eq!(run.evaluations, 330);
    let run = minimize(&f, &gwo, both(100, 300), 1, None).unwrap();
    assert_eq!(run.stop, Some(gantry_rs::optim::StopReason::MaxEvaluations));
    assert_eq!(run.optimizer().schedule(), Some(Gwo::a_of(9, 100)));
    // Neither: the paper's 200 iterations.
    let b = Budget::new(None, None, None, None, "").unwrap();
    assert_eq!(b.iterations, Some(200));
}

#[test]
fn iwo_seeds_linear_in_fitness_or_rank() {
    let s = IwoSettings::default(); // s_min 0, s_max 5, fitness rule
                                    // Hand-computed: worst 10, best 2; k = floor(5 (10 - f) / 8).
    let f = [2.0, 3.0, 6.0, 9.9, 10.0];
    assert_eq!(Iwo::seed_counts(&f, &s), vec![5, 4, 2, 0, 0]);
    // Any order: counts follow the plant.
    assert_eq!(
        Iwo::seed_counts(&[6.0, 10.0, 2.0, 3.0], &s),
        vec![2, 0, 5, 4]
    );
    // All equal: s_max each; an infinite plant gets s_min, the rest are
    // measured between the finite worst and best.
    assert_eq!(Iwo::seed_counts(&[4.0, 4.0, 4.0], &s), vec![5, 5, 5]);
    assert_eq!(
        Iwo::seed_counts(&[1.0, f64::INFINITY, 5.0, 3.0], &s),
        vec![5, 0, 0, 2]
    );
    assert_eq!(
        Iwo::seed_counts(&[f64::INFINITY, f64::INFINITY], &s),
        vec![5, 5]
    );
    // s_min = 1, s_max = 3: k = floor(1 + 2 (10 - f) / 8).
    let s13 = IwoSettings {
        s_min: 1,
        s_max: 3,
        ..IwoSettings::default()
    };
    assert_eq!(Iwo::seed_counts(&f, &s13), vec![3, 2, 2, 1, 1]);
    // The rank rule: floor(5 (m - 1 - r) / (m - 1)) with m = 5.
    let rank = IwoSettings {
        seed_rule: SeedRule::Rank,
        ..IwoSettings::default()
    };
    assert_eq!(Iwo::seed_counts(&f, &rank), vec![5, 3, 2, 1, 0]);
    assert_eq!(
        Iwo::seed_counts(&[6.0, 10.0, 2.0, 3.0], &rank),
        vec![1, 0, 5, 3]
    );
    // The sigma of a budget: the fraction sown after the initial plants.
    assert_eq!(Iwo::sigma_at(0, 110, 10, &s), 0.5);
    assert_eq!(Iwo::sigma_at(100, 110, 10, &s), 0.001);
    assert_eq!(Iwo::sigma_at(150, 110, 10, &s), 0.001);
    let half = Iwo::sigma_at(50, 110, 10, &s);
    assert!((half - (0.25 * (0.5 - 0.001) + 0.001)).abs() < 1e-15);
}

/// A problem whose fitness is the first coordinate (hand-checkable).
struct First(Vec<f64>, Vec<f64>);

impl Problem for First {
    fn dim(&self) -> usize {
        self.0.len()
    }
    fn lower(&self) -> &[f64] {
        &self.0
    }
    fn upper(&self) -> &[f64] {
        &self.1
    }
    fn evaluate(&self, pop: &[f64]) -> Vec<f64> {
        pop.chunks(self.dim()).map(|r| r[0]).collect()
    }
}

#[test]
fn bbo_elitism_modes() {
    use gantry_rs::optim::settings::Elitism;
    // Four habitats of fitness 0, 1, 2, 3 (the first coordinate), no
    // mutation and no migration (I = 0): every changed habitat stays as it
    // was, so the outcome of each mode can be checked by hand.
    let p = First(vec![0.0, 0.0], vec![10.0, 10.0]);
    let init = vec![3.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0];
    let b = || Bounds::new(p.0.clone(), p.1.clone()).unwrap();
    for (elitism, asked) in [(Elitism::PaperText, 2), (Elitism::SimonCode, 4)] {
        let s = BboSettings {
            population: 4,
            elites: 2,
            i_max: 0.0,
            m_max: 0.0,
            elitism,
            ..BboSettings::default()
        };
        let mut o = Bbo::new(s, b(), Rng::new(0), Some(init.clone()));
        let first = o.ask();
        assert_eq!(first, init);
        o.tell(&p.evaluate(&first));
        assert_eq!(o.population_fitness(), vec![0.0, 1.0, 2.0, 3.0]);
        let cand = o.ask();
        assert_eq!(cand.len() / 2, asked, "{elitism:?}");
        // Paper text: the non-elites (2 and 3) come back unchanged.
        // Simon's code: all four come back; sorted, the elites 0 and 1
        // replace the worst two (2 and 3), so the population holds the
        // elites twice.
        o.tell(&p.evaluate(&cand));
        let want = match elitism {
            Elitism::PaperText => vec![0.0, 1.0, 2.0, 3.0],
            Elitism::SimonCode => vec![0.0, 0.0, 1.0, 1.0],
        };
        assert_eq!(o.population_fitness(), want, "{elitism:?}");
    }
    // Simon's code with migration: a worse new generation cannot lose the
    // previous elites.
    let s = BboSettings {
        elitism: Elitism::SimonCode,
        ..BboSettings::default()
    };
    let f = Shifted::new(Function::Rastrigin, 6, -5.0, 5.0);
    elites_survive(&f, s, 5, 30);
}

#[test]
fn de_selection_is_greedy_and_trials_stay_in_the_box() {
    use gantry_rs::optim::de::De;
    use gantry_rs::optim::settings::{DeSettings, DeStrategy};
    let f = Shifted::new(Function::Rastrigin, 5, -5.0, 5.0);
    for (strategy, jde) in [
        (DeStrategy::Rand1Bin, false),
        (DeStrategy::CurrentToBest1Bin, false),
        (DeStrategy::Rand1Bin, true),
    ] {
        let s = DeSettings {
            strategy,
            jde,
            f: 1.5,
            ..DeSettings::default()
        };
        let mut o = De::new(
            s,
            Bounds::new(f.lower.clone(), f.upper.clone()).unwrap(),
            Rng::new(1),
            None,
        );
        let c = o.ask();
        o.tell(&f.evaluate(&c));
        for _ in 0..30 {
            let prev = o.population_fitness();
            let trials = o.ask();
            assert!(trials.iter().all(|v| (-5.0..=5.0).contains(v)));
            let tf = f.evaluate(&trials);
            o.tell(&tf);
            let now = o.population_fitness();
            for i in 0..prev.len() {
                // Each target is replaced exactly when its trial is no worse.
                assert_eq!(now[i], if tf[i] <= prev[i] { tf[i] } else { prev[i] });
            }
        }
    }
}

#[test]
fn cmaes_linquad_map_matches_pycma() {
    use gantry_rs::optim::cmaes::{linquad, linquad_inverse};
    // pycma's BoxConstraintsLinQuadTransformation on [0, 1] (margins 0.05):
    // the identity on [0.05, 0.95], quadratic to the faces, mirrored and
    // periodic beyond (values from its closed form).
    for y in [0.05, 0.3, 0.5, 0.95] {
        assert_eq!(linquad(y), y);
    }
    assert!((linquad(0.0) - 0.0125).abs() < 1e-15); // 0 + 0.05^2 / 0.2
    assert_eq!(linquad(-0.05), 0.0);
    assert_eq!(linquad(1.05), 1.0);
    assert!((linquad(-0.1) - linquad(0.0)).abs() < 1e-15); // mirrored at -0.05
    let period = 2.0 * (1.0 + 0.1);
    for y in [-3.7, -0.4, 0.2, 0.77, 1.3, 5.1] {
        assert!((linquad(y + period) - linquad(y)).abs() < 1e-12);
        assert!((0.0..=1.0).contains(&linquad(y)));
    }
    // The inverse (which places a given initial population) round-trips.
    for k in 0..=200 {
        let z = k as f64 / 200.0;
        assert!((linquad(linquad_inverse(z)) - z).abs() < 1e-12, "z = {z}");
    }
}

#[test]
fn every_checkpoint_a_run_writes_passes_the_restore_checks() {
    // Every iteration's state, under either horizon and with the last
    // batch cut short by the evaluation cap, is one a run can be in: the
    // checks refuse only edited states (GWO's moves, IWO's generations and
    // seeds sown against the run's counters among them).
    let p = Shifted::new(Function::Rastrigin, 5, -5.0, 5.0);
    for a in ALL {
        for (horizon, budget) in [
            (Horizon::Iterations(12), budget(12)),
            (Horizon::Evaluations(487), Budget::evaluations(487)),
        ] {
            let b = Bounds::new(p.lower.clone(), p.upper.clone()).unwrap();
            let opt = build(&Settings::default_for(a), b.clone(), horizon, 3, None).unwrap();
            let mut run = Run::new(opt, 5, budget.clone());
            loop {
                let restored = Run::from_json(&run.to_json()).unwrap();
                let checked = restored.check(&b, &budget);
                assert!(
                    checked.is_ok(),
                    "{a:?} {horizon:?} at {}: {checked:?}",
                    run.iteration
                );
                if run.step(&p).is_none() {
                    break;
                }
            }
        }
    }
}
