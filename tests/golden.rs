//! Regression guard for restructurings: every fitness, trace and tuning
//! result below must keep its exact bits.
//!
//! `tests/golden/values.json` was recorded once, by this file, from the
//! code before the core's restructuring (commit 5b48707, whose numerics are
//! checked against independent references: scipy, geomdl, numpy), with
//! `GANTRY_RS_RECORD_GOLDEN=1 cargo test --test golden`. The test recomputes
//! every value and compares bits. A change that is meant to alter numerics
//! must re-record the file in the same commit and say why.
//!
//! Three changes altered the rounding of every simulation, not its mathematics:
//! the plant's modal realisation and the fractional operators' parallel form
//! (the defaults since), and multiplications by `1 / ts`, `ke / e_scale` and
//! `kde / de_scale` where the loop divided. The file was re-recorded then:
//! its top level holds the companion plant and the cascade operators (the
//! forms the original values were computed in), `defaults` the default
//! forms. Against the values before (`python benches/golden_drift.py OLD
//! NEW`), the top level's 1 851 metric values moved by a median 1.2e-14
//! relative and at most 3.0e-4 (the reciprocals alone), the defaults' by a
//! median 4.3e-14 and at most 1.6e-3 against the modal plant with the
//! cascade; the largest in the cross-coupled, exact-integrator runs whose
//! chattering controllers amplify any rounding change. `realisations_agree`
//! bounds the two forms' difference by the loops' own sensitivity.
//!
//! Coverage: the four contours, the three sync modes, both integral modes,
//! the three time laws, 18 and 19 parameters, a diverging run, the reference
//! path, the one-vector fast path and the population path, and a short tune
//! per algorithm (best value, best vector and the whole history).

use gantry_rs::config::Sync;
use gantry_rs::contours::CONTOUR_NAMES;
use gantry_rs::fractional::{Form, IntegralMode};
use gantry_rs::optim::{minimize, Budget, Settings};
use gantry_rs::plant::RealisationChoice;
use gantry_rs::trajectory::TimeLaw;
use gantry_rs::tuning::GantryProblem;
use gantry_rs::{Config, Metrics, Params, Simulator, Trace};
use serde_json::{json, Map, Value};

/// FNV-1a over the bits of a sequence of floats: one number standing for
/// every bit of a trace column or a vector.
fn hash(xs: impl IntoIterator<Item = f64>) -> String {
    let mut h: u64 = 0xcbf29ce484222325;
    for x in xs {
        for b in x.to_bits().to_le_bytes() {
            h ^= b as u64;
            h = h.wrapping_mul(0x100000001b3);
        }
    }
    format!("{h:016x}")
}

fn b(x: f64) -> String {
    format!("{:016x}", x.to_bits())
}

fn metrics(m: &Metrics) -> Value {
    json!({
        "itae": b(m.itae), "itae_x": b(m.itae_x), "itae_ym": b(m.itae_ym),
        "itae_ys": b(m.itae_ys), "itae_sync": b(m.itae_sync), "ate": b(m.ate),
        "tesd": b(m.tesd), "max_sync": b(m.max_sync), "max_error": b(m.max_error),
        "contour_error_mean": b(m.contour_error_mean),
        "contour_error_max": b(m.contour_error_max),
        "diverged": m.diverged, "diverged_at": m.diverged_at.map(b),
        "samples": m.samples,
    })
}

fn trace(t: &Trace) -> Value {
    let mut o = Map::new();
    for (name, col) in t.columns() {
        o.insert(name.to_string(), json!(hash(col.iter().copied())));
    }
    Value::Object(o)
}

/// A fixed vector near the middle of the box, varied per entry.
fn vector(dim: usize, shift: f64) -> Vec<f64> {
    (0..dim)
        .map(|i| {
            if i == 18 {
                -4.0 + shift
            } else {
                0.35 + ((i as f64 * 0.37 + shift).sin().abs()) * 1.2
            }
        })
        .collect()
}

struct Case {
    name: String,
    cfg: Config,
    dim: usize,
}

fn cases() -> Vec<Case> {
    let mut out = Vec::new();
    let syncs = [
        ("parallel", Sync::Parallel),
        ("master-slave", Sync::MasterSlave),
        ("cross-coupled", Sync::CrossCoupled),
    ];
    let modes = [
        ("paper", IntegralMode::Paper),
        ("exact-integrator", IntegralMode::ExactIntegrator),
    ];
    let laws = [
        ("min-jerk-arc", TimeLaw::MinJerkArc),
        ("uniform-u", TimeLaw::UniformU),
        ("constant-feed", TimeLaw::ConstantFeed),
    ];
    for (sn, sync) in syncs {
        for (mn, mode) in modes {
            for (ln, law) in laws {
                let cfg = Config {
                    duration: 1.5,
                    sync,
                    integral_mode: mode,
                    time_law: law,
                    feed: 150_000.0,
                    ramp: 0.1,
                    ..Config::default()
                };
                let dim = if sync == Sync::CrossCoupled { 19 } else { 18 };
                out.push(Case {
                    name: format!("{sn}/{mn}/{ln}"),
                    cfg,
                    dim,
                });
            }
        }
    }
    // A run that leaves the bounds part-way.
    out.push(Case {
        name: "diverging".into(),
        cfg: Config {
            duration: 1.5,
            abort_error: 40.0,
            ..Config::default()
        },
        dim: 18,
    });
    out
}

/// `cfg` with the plant realised as `plant` and the operators run in `form`.
fn with_forms(cfg: &Config, (plant, form): (RealisationChoice, Form)) -> Config {
    let mut c = cfg.clone();
    c.plant_realisation = plant;
    c.oustaloup.realisation = form;
    c
}

const OTHER_FORMS: (RealisationChoice, Form) = (RealisationChoice::Companion, Form::Cascade);
const DEFAULT_FORMS: (RealisationChoice, Form) = (RealisationChoice::Modal, Form::Parallel);

/// Every value, with the plant and the operators in `forms`.
fn compute_with(forms: (RealisationChoice, Form)) -> Value {
    let mut sims = Map::new();
    for (ci, case) in cases().iter().enumerate() {
        let cfg = with_forms(&case.cfg, forms);
        let sim = Simulator::new(&cfg).unwrap();
        let scs = sim.scenarios(&CONTOUR_NAMES).unwrap();
        let v = vector(case.dim, ci as f64 * 0.1);
        let p = Params::from_vector(&v).unwrap();
        let mut runs = Map::new();
        for sc in &scs {
            let mut tr = Trace::default();
            let m = sim.run(&p, sc, Some(&mut tr)).unwrap();
            let m_plain = sim.run(&p, sc, None).unwrap();
            runs.insert(
                sc.name.clone(),
                json!({"metrics": metrics(&m), "metrics_no_trace": metrics(&m_plain),
                       "trace": trace(&tr)}),
            );
        }
        // A population of 7 rows (not a multiple of the lane count).
        let pop: Vec<f64> = (0..7)
            .flat_map(|r| vector(case.dim, ci as f64 * 0.1 + 0.3 * r as f64))
            .collect();
        let batch: Vec<String> = sim
            .fitness_batch(&pop, case.dim, &scs)
            .into_iter()
            .map(|r| b(r.unwrap()))
            .collect();
        sims.insert(
            case.name.clone(),
            json!({
                "runs": runs,
                "fitness": b(sim.fitness(&v, &scs).unwrap()),
                "fitness_reference": b(sim.fitness_reference(&v, &scs).unwrap()),
                "fitness_batch": batch,
            }),
        );
    }
    let mut tunes = Map::new();
    let cfg = with_forms(
        &Config {
            duration: 0.5,
            sync: Sync::CrossCoupled,
            tune_kc: true,
            ..Config::default()
        },
        forms,
    );
    let problem = GantryProblem::named(&cfg, &["star", "circle"]).unwrap();
    // The paper's four as recorded before DE and CMA-ES were added (IWO
    // with the rank rule it had then); the new algorithms and rules have
    // their own keys.
    let cases = [
        ("pso", "pso", r#"{"population": 8}"#),
        (
            "iwo",
            "iwo",
            r#"{"initial_population": 4, "max_population": 8, "seed_rule": "rank"}"#,
        ),
        ("gwo", "gwo", r#"{"population": 8}"#),
        ("bbo", "bbo", r#"{"population": 8}"#),
    ];
    for (key, alg, small) in cases {
        let settings = Settings::from_json(alg, small).unwrap();
        let budget = Budget::iterations(6);
        let run = minimize(&problem, &settings, budget, 11, None).unwrap();
        let (bx, bf) = run.best();
        let hist: Vec<f64> = run
            .history
            .iter()
            .flat_map(|r| {
                [
                    r.iteration as f64,
                    r.evaluations as f64,
                    r.best,
                    r.mean,
                    r.std,
                ]
                .into_iter()
                .chain(r.best_x.iter().copied())
            })
            .collect();
        tunes.insert(
            key.to_string(),
            json!({"best": b(bf), "best_x": hash(bx), "history": hash(hist),
                   "evaluations": run.evaluations}),
        );
    }
    json!({"simulations": sims, "tunes": tunes})
}

fn compute() -> Value {
    let mut all = compute_with(OTHER_FORMS);
    all["defaults"] = compute_with(DEFAULT_FORMS);
    all
}

const FILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/golden/values.json");

#[test]
fn results_keep_their_bits() {
    let now = compute();
    if std::env::var("GANTRY_RS_RECORD_GOLDEN").as_deref() == Ok("1") {
        std::fs::create_dir_all(std::path::Path::new(FILE).parent().unwrap()).unwrap();
        std::fs::write(FILE, serde_json::to_string_pretty(&now).unwrap() + "\n").unwrap();
        return;
    }
    let text = std::fs::read_to_string(FILE).expect("tests/golden/values.json");
    let then: Value = serde_json::from_str(&text).unwrap();
    // Report every differing leaf, not only the first.
    let mut diffs = Vec::new();
    compare("", &then, &now, &mut diffs);
    assert!(
        diffs.is_empty(),
        "{} golden values changed:\n{}",
        diffs.len(),
        diffs[..diffs.len().min(40)].join("\n")
    );
}

fn compare(path: &str, a: &Value, b: &Value, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for k in x.keys().chain(y.keys().filter(|k| !x.contains_key(*k))) {
                let p = format!("{path}/{k}");
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => compare(&p, u, v, out),
                    _ => out.push(format!("{p}: present on one side only")),
                }
            }
        }
        _ if a != b => out.push(format!("{path}: {a} -> {b}")),
        _ => {}
    }
}

/// The default forms (modal plant, parallel operators) and the others
/// (companion, cascade) give the same simulations within rounding, as an
/// independent check of the default forms on the closed loop (the plant and
/// the operators alone are checked against scipy in tests/test_plant.py and
/// tests/test_fractional.py). Some of these loops
/// amplify rounding (a chattering fuzzy controller with an exact integrator):
/// there the companion form itself moves as far when its gains change by 4
/// ulps. So each run's difference must be within 1e-9 relative plus 100 times
/// that sensitivity, on every metric and for every run of the golden cases,
/// and most runs must agree to 1e-11.
#[test]
fn realisations_agree() {
    let mut diffs = Vec::new();
    for (ci, case) in cases().iter().enumerate() {
        let v = vector(case.dim, ci as f64 * 0.1);
        let p = Params::from_vector(&v).unwrap();
        let nudged = 1.0 + 4.0 * f64::EPSILON;
        let runs: Vec<Vec<Metrics>> = [
            (OTHER_FORMS, 1.0),
            (DEFAULT_FORMS, 1.0),
            (OTHER_FORMS, nudged),
        ]
        .into_iter()
        .map(|(forms, gain)| {
            let mut cfg = with_forms(&case.cfg, forms);
            let pl = &mut cfg.plant;
            for tf in [&mut pl.x, &mut pl.mm, &mut pl.ms, &mut pl.ss, &mut pl.sm] {
                tf.num[0] *= gain;
            }
            let sim = Simulator::new(&cfg).unwrap();
            let scs = sim.scenarios(&CONTOUR_NAMES).unwrap();
            scs.iter()
                .map(|sc| sim.run(&p, sc, None).unwrap())
                .collect()
        })
        .collect();
        for ((a, b), c) in runs[0].iter().zip(&runs[1]).zip(&runs[2]) {
            assert_eq!(
                (a.diverged, a.samples),
                (b.diverged, b.samples),
                "{}",
                case.name
            );
            let rel = |x: f64, y: f64| (x - y).abs() / x.abs().max(1e-300);
            let pick = |m: &Metrics| [m.itae, m.ate, m.tesd, m.max_sync, m.max_error];
            for ((x, y), z) in pick(a).into_iter().zip(pick(b)).zip(pick(c)) {
                let (d, sensitivity) = (rel(x, y), rel(x, z));
                assert!(
                    d <= 1e-9 + 100.0 * sensitivity,
                    "{}: {x} vs {y} (4 ulps of gain move it {sensitivity:.1e})",
                    case.name
                );
                diffs.push(d);
            }
        }
    }
    diffs.sort_by(f64::total_cmp);
    let median = diffs[diffs.len() / 2];
    eprintln!(
        "relative differences: median {median:.1e}, largest {:.1e}",
        diffs[diffs.len() - 1]
    );
    assert!(median <= 1e-11, "{median}");
}
