//! Exact early abandoning: a gantry fitness run stops once a lower bound on
//! its fitness reaches the limit its optimiser gives it, and the search is
//! the same bits as without it.

use gantry_rs::config::Sync;
use gantry_rs::contours::CONTOUR_NAMES;
use gantry_rs::metrics::{divergence_penalty, Sums, PENALTY_FLOOR};
use gantry_rs::objective::{Objective, ObjectiveKind};
use gantry_rs::optim::functions::{Function, Shifted};
use gantry_rs::optim::{build, Algorithm, Bounds, Budget, Optimizer, Problem, Run, Settings};
use gantry_rs::plantset::{Aggregate, PlantSetConfig};
use gantry_rs::sim::lanes::CUT_EVERY;
use gantry_rs::sim::Fitness;
use gantry_rs::tuning::GantryProblem;
use gantry_rs::{Config, Simulator};

mod common;
use common::Lcg;

/// Short runs (2 s) so the tests are quick; `abort` low enough that some
/// random gain sets diverge and take the penalty.
fn short(sync: Sync, abort: f64) -> Config {
    Config {
        duration: 2.0,
        sync,
        abort_error: abort,
        ..Config::default()
    }
}

fn population(r: &mut Lcg, rows: usize) -> Vec<f64> {
    (0..rows * 18).map(|_| 0.1 + 1.8 * r.next()).collect()
}

/// Every objective, the constrained one with every limit set.
fn objectives() -> [Objective; 3] {
    [
        Objective::itae(),
        Objective {
            kind: ObjectiveKind::Effort,
            u_weight: 3.0,
            ..Objective::default()
        },
        Objective {
            kind: ObjectiveKind::Constrained,
            max_sync: 5.0,
            ..Objective::default()
        },
    ]
}

#[test]
fn the_bound_never_exceeds_the_final_value() {
    // Prefix sums of non-negative terms, as a run accumulates them.
    let mut r = Lcg(3);
    let ts = 1e-3;
    let n = 500;
    for o in objectives() {
        for _ in 0..100 {
            let mut sums = Sums::default();
            let mut bounds = Vec::new();
            let term = |r: &mut Lcg| r.next() * 10f64.powf(6.0 * r.next() - 3.0);
            for k in 0..n {
                for s in sums.itae.iter_mut() {
                    *s += (k as f64 * ts) * term(&mut r);
                }
                for a in 0..3 {
                    sums.u2[a] += term(&mut r);
                    sums.du2[a] += term(&mut r) * 1e-4;
                    sums.sat[a] += f64::from(u8::from(r.next() < 0.02));
                }
                sums.max_sync = sums.max_sync.max(term(&mut r));
                bounds.push(o.bound(&sums, n, ts));
            }
            let last = o.contour(&sums, n, ts, None);
            assert!(bounds.windows(2).all(|w| w[0] <= w[1]), "{o:?}");
            assert!(bounds.iter().all(|&b| b <= last), "{o:?}");
        }
    }
    // A run that diverges later pays at least the floor.
    for n in [1usize, 2, 3, 10, 10_001, 1 << 20] {
        for k in [0, n / 3, n / 2, n.saturating_sub(1)] {
            assert!(divergence_penalty(k, n) >= PENALTY_FLOOR, "{k} of {n}");
        }
    }
}

/// Limits spread over the plain fitness values: about a third of the rows
/// are below theirs.
fn spread_limits(plain: &[f64], r: &mut Lcg) -> Vec<f64> {
    let mut sorted: Vec<f64> = plain.to_vec();
    sorted.sort_by(f64::total_cmp);
    plain
        .iter()
        .map(|_| sorted[((r.next() * sorted.len() as f64) as usize).min(sorted.len() - 1)])
        .collect()
}

/// Each row of `within` against its plain value: a row run to its end has
/// the plain value's bits, a stopped row's plain value reached its limit.
/// Counts rows run below their limit, at or above it, and stopped.
fn check_rows(
    within: &[gantry_rs::Result<Fitness>],
    plain: &[f64],
    limits: &[f64],
    seen: &mut [usize; 3],
    case: &str,
) {
    for (row, w) in within.iter().enumerate() {
        match *w.as_ref().unwrap() {
            Fitness::Value(v) => {
                assert_eq!(v.to_bits(), plain[row].to_bits(), "{case} row {row}");
                seen[if v < limits[row] { 0 } else { 1 }] += 1;
            }
            Fitness::Abandoned(work) => {
                assert!(
                    plain[row] >= limits[row],
                    "{case} row {row}: {} < {}",
                    plain[row],
                    limits[row]
                );
                assert!(work > 0.0 && work < 1.0, "{case} row {row}: work {work}");
                seen[2] += 1;
            }
        }
    }
}

#[test]
fn rows_within_their_limits_keep_their_bits_and_stopped_rows_reach_them() {
    let mut r = Lcg(11);
    let mut seen = [0usize; 3]; // full below the limit, full at or above, stopped
    for ((sync, abort), objective) in [
        (Sync::Parallel, 225_000.0),
        (Sync::CrossCoupled, 300.0),
        (Sync::MasterSlave, 2_000.0),
    ]
    .into_iter()
    .zip(objectives())
    {
        let cfg = Config {
            objective,
            ..short(sync, abort)
        };
        let sim = Simulator::new(&cfg).unwrap();
        let scs = sim.scenarios(&CONTOUR_NAMES).unwrap();
        let rows = 23; // not a multiple of the lane count
        let pop = population(&mut r, rows);
        let plain: Vec<f64> = sim
            .fitness_batch(&pop, 18, &scs)
            .into_iter()
            .map(|v| v.unwrap())
            .collect();
        let mut limits = spread_limits(&plain, &mut r);
        limits[0] = f64::INFINITY;
        limits[1] = 0.0;
        let within = sim.fitness_batch_within(&pop, 18, &scs, &limits);
        let total: usize = scs.iter().map(|s| s.n()).sum();
        check_rows(&within, &plain, &limits, &mut seen, "");
        assert!(matches!(within[0], Ok(Fitness::Value(_))));
        // A limit of 0 stops the row at its first check.
        assert_eq!(
            within[1].as_ref().unwrap(),
            &Fitness::Abandoned(CUT_EVERY as f64 / total as f64)
        );
        // The same with one thread (another grouping of the rows).
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let one = pool.install(|| sim.fitness_batch_within(&pop, 18, &scs, &limits));
        assert_eq!(
            format!("{one:?}"),
            format!("{within:?}"),
            "thread count changed a result"
        );
    }
    assert!(seen.iter().all(|&n| n > 0), "vacuous: {seen:?}");
}

/// The limit contract itself: telling any value at or above a row's limit
/// moves the search as +inf does (same asks, same best), checked by running
/// two copies side by side, one told the true values, one +inf for every
/// row at or above its limit.
#[test]
fn values_at_their_limits_move_the_search_as_infinity_does() {
    let f = Shifted::new(Function::Rastrigin, 6, -5.0, 5.0);
    for a in [
        Algorithm::Pso,
        Algorithm::Gwo,
        Algorithm::De,
        Algorithm::Iwo,
    ] {
        let b = Bounds::new(f.lower().to_vec(), f.upper().to_vec()).unwrap();
        let s = Settings::default_for(a);
        let mut x = build(&s, b.clone(), Budget::iterations(40).horizon(), 5, None).unwrap();
        let mut y = build(&s, b, Budget::iterations(40).horizon(), 5, None).unwrap();
        let mut replaced = 0;
        for it in 0..40 {
            let cx = x.ask();
            let cy = y.ask();
            assert_eq!(cx, cy, "{a:?} iteration {it}");
            let v = f.evaluate(&cx);
            let limits = x.limits();
            let w: Vec<f64> = match &limits {
                Some(l) => v
                    .iter()
                    .zip(l)
                    .map(|(&v, &l)| if v >= l { f64::INFINITY } else { v })
                    .collect(),
                None => v.clone(),
            };
            replaced += w.iter().zip(&v).filter(|(a, b)| a != b).count();
            x.tell(&v);
            y.tell(&w);
            assert_eq!(x.best(), y.best(), "{a:?} iteration {it}");
        }
        assert!(replaced > 0, "{a:?}: no value reached its limit");
    }
}

fn history_without_means(run: &Run) -> Vec<(usize, usize, u64, Vec<u64>)> {
    run.history
        .iter()
        .map(|r| {
            (
                r.iteration,
                r.evaluations,
                r.best.to_bits(),
                r.best_x.iter().map(|v| v.to_bits()).collect(),
            )
        })
        .collect()
}

fn tune_run(p: &GantryProblem, a: Algorithm, on: bool, budget: Budget) -> Run {
    let b = Bounds::new(p.lower().to_vec(), p.upper().to_vec()).unwrap();
    let s =
        Settings::from_json(a.name(), &format!("{{\"{}\": 12}}", a.population_setting())).unwrap();
    let opt = build(&s, b, budget.horizon(), 21, None).unwrap();
    let mut run = Run::new(opt, p.dim(), budget);
    run.set_early_abandoning(on);
    while run.step(p).is_some() {}
    run
}

#[test]
fn tuning_with_and_without_abandoning_is_the_same_search() {
    let algorithms = [
        Algorithm::Pso,
        Algorithm::Gwo,
        Algorithm::De,
        Algorithm::Iwo,
    ];
    // The paper's objective for every algorithm; the others for two each.
    let [itae, effort, constrained] = objectives();
    let cases = algorithms
        .iter()
        .map(|&a| (a, itae))
        .chain([Algorithm::Pso, Algorithm::Iwo].map(|a| (a, effort)))
        .chain([Algorithm::Gwo, Algorithm::De].map(|a| (a, constrained)));
    for (a, objective) in cases {
        let cfg = Config {
            objective,
            ..short(Sync::CrossCoupled, 225_000.0)
        };
        let p = GantryProblem::named(&cfg, &CONTOUR_NAMES).unwrap();
        // An evaluation cap that cuts a batch short, as a user's budget may.
        let budget = Budget::evaluations(190);
        let off = tune_run(&p, a, false, budget.clone());
        let on = tune_run(&p, a, true, budget);
        let a = (a, objective.kind);
        assert_eq!(off.best(), on.best(), "{a:?}");
        assert_eq!(off.evaluations, on.evaluations, "{a:?}");
        assert_eq!(
            history_without_means(&off),
            history_without_means(&on),
            "{a:?}"
        );
        assert_eq!(off.history.iter().map(|r| r.abandoned).sum::<usize>(), 0);
        let abandoned: usize = on.history.iter().map(|r| r.abandoned).sum();
        let work: f64 = on.history.iter().map(|r| r.abandoned_work).sum();
        assert!(abandoned > 0, "{a:?}: nothing abandoned");
        assert!(work < abandoned as f64, "{a:?}: nothing stopped early");
        // Its checkpoint carries the setting and resumes to the same end.
        let text = on.to_json();
        assert!(Run::from_json(&text).unwrap().early_abandoning());
    }
}

#[test]
fn algorithms_without_exact_limits_are_evaluated_whole() {
    let cfg = short(Sync::Parallel, 225_000.0);
    let p = GantryProblem::named(&cfg, &["circle", "bow"]).unwrap();
    for a in [Algorithm::Bbo, Algorithm::Cmaes] {
        let on = tune_run(&p, a, true, Budget::evaluations(60));
        let off = tune_run(&p, a, false, Budget::evaluations(60));
        assert!(on.history.iter().all(|r| r.abandoned == 0), "{a:?}");
        assert_eq!(format!("{:?}", on.history), format!("{:?}", off.history));
    }
}

/// A user objective is evaluated whole (its problem has no
/// `evaluate_within`), but the run still applies the limits to its values:
/// the search is the same with abandoning on or off, and the rows at their
/// limits are counted as abandoned having done all their work.
#[test]
fn a_user_objective_gives_the_same_search_evaluated_whole() {
    let f = Shifted::new(Function::Rastrigin, 8, -5.0, 5.0);
    for a in [
        Algorithm::Pso,
        Algorithm::Gwo,
        Algorithm::De,
        Algorithm::Iwo,
    ] {
        let go = |on: bool| {
            let b = Bounds::new(f.lower().to_vec(), f.upper().to_vec()).unwrap();
            let opt = build(
                &Settings::default_for(a),
                b,
                Budget::evaluations(900).horizon(),
                3,
                None,
            )
            .unwrap();
            let mut run = Run::new(opt, f.dim(), Budget::evaluations(900));
            run.set_early_abandoning(on);
            while run.step(&f).is_some() {}
            run
        };
        let (off, on) = (go(false), go(true));
        assert_eq!(off.best(), on.best(), "{a:?}");
        assert_eq!(
            history_without_means(&off),
            history_without_means(&on),
            "{a:?}"
        );
        let abandoned: usize = on.history.iter().map(|r| r.abandoned).sum();
        let work: f64 = on.history.iter().map(|r| r.abandoned_work).sum();
        assert!(abandoned > 0, "{a:?}");
        assert_eq!(
            work, abandoned as f64,
            "{a:?}: a whole evaluation is all its work"
        );
    }
}

/// Plant sets of every aggregate: the nominal plant and draws around it
/// (one set without the nominal plant).
fn plant_sets() -> Vec<PlantSetConfig> {
    let set = |aggregate, cvar_level, perturbed, nominal| PlantSetConfig {
        aggregate,
        cvar_level,
        perturbed,
        nominal,
        gain_spread: 0.3,
        pole_spread: 0.3,
        seed: 5,
        ..PlantSetConfig::default()
    };
    vec![
        set(Aggregate::Mean, 0.0, 3, true),
        set(Aggregate::Worst, 0.0, 3, true),
        set(Aggregate::Cvar, 0.5, 4, false),
        set(Aggregate::Cvar, 0.0, 2, true),
    ]
}

#[test]
fn on_a_plant_set_rows_within_their_limits_keep_their_bits_and_stopped_rows_reach_them() {
    let mut r = Lcg(17);
    let mut seen = [0usize; 3];
    for (i, set) in plant_sets().into_iter().enumerate() {
        let objective = objectives()[i % 3];
        let cfg = Config {
            objective,
            plant_set: set.clone(),
            ..short(Sync::CrossCoupled, 225_000.0)
        };
        let sim = Simulator::new(&cfg).unwrap();
        assert!(sim.plants.len() > 1);
        let scs = sim.scenarios(&["star", "circle", "bow"]).unwrap();
        let rows = 21;
        let pop = population(&mut r, rows);
        let plain: Vec<f64> = sim
            .fitness_batch(&pop, 18, &scs)
            .into_iter()
            .map(|v| v.unwrap())
            .collect();
        // Half the rows' limits spread over the values, half near their
        // own (where a bound taken member by member would stop too soon).
        let mut limits = spread_limits(&plain, &mut r);
        for (row, l) in limits.iter_mut().enumerate().skip(1) {
            if row % 2 == 0 {
                *l = plain[row] * (0.7 + 0.4 * r.next());
            }
        }
        limits[0] = f64::INFINITY;
        let within = sim.fitness_batch_within(&pop, 18, &scs, &limits);
        check_rows(&within, &plain, &limits, &mut seen, &format!("{set:?}"));
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let one = pool.install(|| sim.fitness_batch_within(&pop, 18, &scs, &limits));
        assert_eq!(format!("{one:?}"), format!("{within:?}"), "{set:?}");
    }
    assert!(seen.iter().all(|&n| n > 0), "vacuous: {seen:?}");
}

#[test]
fn limits_at_zero_at_the_value_and_just_above_it_on_a_plant_set() {
    // The worst case over the nominal plant and two draws: a limit of 0
    // stops each row at the first check of its first member, and a limit
    // just above the row's final value never stops it.
    let cfg = Config {
        plant_set: plant_sets()[1].clone(),
        ..short(Sync::CrossCoupled, 225_000.0)
    };
    let sim = Simulator::new(&cfg).unwrap();
    let scs = sim.scenarios(&["star", "circle"]).unwrap();
    let pop = population(&mut Lcg(2), 6);
    let plain: Vec<f64> = sim
        .fitness_batch(&pop, 18, &scs)
        .into_iter()
        .map(|v| v.unwrap())
        .collect();
    let total: usize = scs.iter().map(|s| s.n()).sum::<usize>() * sim.plants.len();
    let zero = sim.fitness_batch_within(&pop, 18, &scs, &[0.0; 6]);
    for w in &zero {
        assert_eq!(
            w.as_ref().unwrap(),
            &Fitness::Abandoned(CUT_EVERY as f64 / total as f64)
        );
    }
    let above: Vec<f64> = plain.iter().map(|v| v.next_up()).collect();
    for (w, v) in sim
        .fitness_batch_within(&pop, 18, &scs, &above)
        .iter()
        .zip(&plain)
    {
        assert_eq!(w.as_ref().unwrap(), &Fitness::Value(*v));
    }
    // At the value itself the row is stopped, or run to its end at its
    // limit: never given a value below it.
    for (w, v) in sim
        .fitness_batch_within(&pop, 18, &scs, &plain)
        .iter()
        .zip(&plain)
    {
        match w.as_ref().unwrap() {
            Fitness::Value(x) => assert_eq!(x, v),
            Fitness::Abandoned(work) => assert!(*work <= 1.0),
        }
    }
}

#[test]
fn tuning_on_a_plant_set_with_and_without_abandoning_is_the_same_search() {
    for (i, set) in plant_sets().into_iter().enumerate() {
        let a = [
            Algorithm::Pso,
            Algorithm::Gwo,
            Algorithm::De,
            Algorithm::Iwo,
        ][i];
        let cfg = Config {
            objective: objectives()[i % 3],
            plant_set: set.clone(),
            ..short(Sync::CrossCoupled, 225_000.0)
        };
        let p = GantryProblem::named(&cfg, &["star", "circle"]).unwrap();
        let budget = Budget::evaluations(110);
        let off = tune_run(&p, a, false, budget.clone());
        let on = tune_run(&p, a, true, budget);
        assert_eq!(off.best(), on.best(), "{a:?} {set:?}");
        assert_eq!(
            history_without_means(&off),
            history_without_means(&on),
            "{a:?} {set:?}"
        );
        let abandoned: usize = on.history.iter().map(|r| r.abandoned).sum();
        let work: f64 = on.history.iter().map(|r| r.abandoned_work).sum();
        assert!(abandoned > 0, "{a:?} {set:?}: nothing abandoned");
        assert!(work < abandoned as f64, "{a:?}: nothing stopped early");
    }
}
