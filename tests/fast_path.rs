//! The fast closed loop against the reference loop: bit-identical metrics on
//! random parameter vectors, contours and configs.

use gantry_rs::config::Sync;
use gantry_rs::contours::CONTOUR_NAMES;
use gantry_rs::fractional::{IntegralMode, Method};
use gantry_rs::fuzzy::{Aggregation, TNorm};
use gantry_rs::objective::ObjectiveKind;
use gantry_rs::plant::{DiscreteSiso, Realisation, TransferFunction};
use gantry_rs::sim::lanes::{Isa, LaneGroup, SingleLoop, LANES};
use gantry_rs::sim::Candidate;
use gantry_rs::trajectory::TimeLaw;
use gantry_rs::{Config, Metrics, Params, Simulator};

mod common;
use common::Lcg;

fn bits(m: &Metrics) -> Vec<u64> {
    let mut v: Vec<u64> = [
        m.itae,
        m.itae_x,
        m.itae_ym,
        m.itae_ys,
        m.itae_sync,
        m.ate,
        m.tesd,
        m.max_sync,
        m.max_error,
    ]
    .iter()
    .map(|x| x.to_bits())
    .collect();
    v.push(m.diverged as u64);
    v.push(m.diverged_at.map(|t| t.to_bits()).unwrap_or(u64::MAX));
    v.push(m.samples as u64);
    let e = &m.effort;
    let effort = [e.u_rms, e.du_rms, e.u_peak, e.saturation].concat();
    v.extend(
        effort
            .into_iter()
            .chain([
                m.objective,
                e.u_rms_all,
                e.du_rms_all,
                e.u_peak_all,
                e.saturation_any,
                e.effort_share,
            ])
            .map(f64::to_bits),
    );
    v
}

fn random_config(r: &mut Lcg) -> Config {
    let mut c = Config {
        duration: r.pick(&[0.5, 1.0, 2.0]),
        ts: r.pick(&[1e-3, 5e-4, 2e-3]),
        sync: r.pick(&[Sync::Parallel, Sync::MasterSlave, Sync::CrossCoupled]),
        kc: r.pick(&[-5.0, -1.0, 2.0]),
        integral_mode: r.pick(&[IntegralMode::Paper, IntegralMode::ExactIntegrator]),
        // Constant feed gives each contour its own length (samples).
        time_law: r.pick(&[
            TimeLaw::MinJerkArc,
            TimeLaw::UniformU,
            TimeLaw::ConstantFeed,
        ]),
        feed: r.pick(&[120_000.0, 200_000.0]),
        ramp: 0.1,
        abort_error: r.pick(&[225_000.0, 2_000.0, 300.0]),
        ..Config::default()
    };
    c.oustaloup.method = r.pick(&[Method::Tustin, Method::Matched, Method::Zoh]);
    c.oustaloup.n = r.pick(&[0, 2, 3, 5]);
    c.fuzzy.t_norm = r.pick(&[TNorm::Min, TNorm::Product]);
    c.fuzzy.aggregation = r.pick(&[Aggregation::Max, Aggregation::Sum]);
    c.axes.x.e_scale *= r.pick(&[0.5, 1.0, 2.0]);
    c.axes.ym.de_scale *= r.pick(&[0.5, 1.0, 2.0]);
    c.objective.kind = r.pick(&[
        ObjectiveKind::Itae,
        ObjectiveKind::Effort,
        ObjectiveKind::Constrained,
    ]);
    c.objective.u_weight = r.pick(&[0.0, 2.0]);
    c.objective.max_sync = r.pick(&[0.0, 20.0]);
    c.u_max = r.pick(&[10.0, 2.0]);
    if r.next() < 0.4 {
        let re = &mut c.realism;
        re.encoder_resolution = r.pick(&[0.0, 1.0, 0.5]);
        re.noise_std = r.pick(&[0.0, 0.3]);
        re.noise_seed = r.pick(&[0, 7]);
        re.delay = r.pick(&[0, 1]);
        re.dac_bits = r.pick(&[0, 12, 6]);
        re.disturbance = [r.pick(&[0.0, 0.2]), r.pick(&[0.0, -0.1]), 0.0];
        re.disturbance_time = 0.3;
        re.cogging = [0.0, r.pick(&[0.0, 0.05]), r.pick(&[0.0, 0.05])];
        re.friction = [r.pick(&[0.0, 0.05]), 0.0, r.pick(&[0.0, 0.03])];
        if r.next() < 0.5 {
            re.profile = vec![[0.1, 0.0, 0.2, 0.0], [0.4, 0.1, -0.1, 0.05]];
        }
    }
    if r.next() < 0.3 {
        c.anti_windup.method = gantry_rs::controller::AntiWindupMethod::BackCalculation;
        c.anti_windup.tracking_time = r.pick(&[0.002, 0.05]);
    }
    if r.next() < 0.3 {
        // The paper conventions' Y coupling: zero models.
        c.plant.ms.num = vec![0.0];
        c.plant.sm.num = vec![0.0];
    }
    c
}

#[test]
fn fast_equals_reference_bitwise() {
    let mut r = Lcg(42);
    for case in 0..60 {
        let cfg = random_config(&mut r);
        let sim = Simulator::new(&cfg).unwrap();
        let name = r.pick(&CONTOUR_NAMES);
        let sc = sim.scenarios(&[name]).unwrap();
        let dim = if r.next() < 0.3 { 19 } else { 18 };
        let v: Vec<f64> = (0..dim)
            .map(|i| {
                if i == 18 {
                    -8.0 + 16.0 * r.next()
                } else {
                    0.1 + 1.8 * r.next()
                }
            })
            .collect();
        let p = Params::from_vector(&v).unwrap();
        let fast = single(&sim, &p).expect("paper plant fits the fast path");
        let [a] = fast.run(&sc[0]);
        let b = sim.run(&p, &sc[0], None).unwrap();
        assert_eq!(bits(&a), bits(&b), "case {case}: {cfg:?} {name} {v:?}");
        assert_eq!(
            sim.fitness(&v, &sc).unwrap().to_bits(),
            sim.fitness_reference(&v, &sc).unwrap().to_bits()
        );
    }
}

/// The paper conventions leave the Y coupling models out (zero numerators),
/// which the plant realises as `zero` models whose updates the loops skip.
/// Their companion form, which every loop ran before, gives the same bits:
/// the reference run, one vector's fitness, a population's.
#[test]
fn zero_models_give_the_bits_of_their_companion_form() {
    let cfg = Config {
        duration: 2.0,
        ..gantry_rs::presets::conventions("paper").unwrap()
    };
    let sim = Simulator::new(&cfg).unwrap();
    assert_eq!(
        (sim.plant.ms.realisation, sim.plant.sm.realisation),
        (Realisation::Zero, Realisation::Zero)
    );
    let mut old = sim.clone();
    old.plant.ms = DiscreteSiso::zoh(&cfg.plant.ms, cfg.ts);
    old.plant.sm = DiscreteSiso::zoh(&cfg.plant.sm, cfg.ts);
    assert_eq!(old.plant.ms.realisation, Realisation::Companion);
    let sc = sim.scenarios(&CONTOUR_NAMES).unwrap();
    let mut r = Lcg(5);
    let pop: Vec<f64> = (0..7 * 18).map(|_| 0.1 + 1.8 * r.next()).collect();
    for v in pop.chunks(18) {
        let p = Params::from_vector(v).unwrap();
        for s in &sc {
            let a = sim.run(&p, s, None).unwrap();
            let b = old.run(&p, s, None).unwrap();
            assert_eq!(bits(&a), bits(&b), "{v:?}");
        }
        assert_eq!(
            sim.fitness(v, &sc).unwrap().to_bits(),
            old.fitness(v, &sc).unwrap().to_bits()
        );
    }
    let a = sim.fitness_batch(&pop, 18, &sc);
    let b = old.fitness_batch(&pop, 18, &sc);
    let key = |f: &[gantry_rs::Result<f64>]| -> Vec<u64> {
        f.iter().map(|x| x.as_ref().unwrap().to_bits()).collect()
    };
    assert_eq!(key(&a), key(&b));
}

#[test]
fn other_plant_orders() {
    let mut r = Lcg(7);
    for (num, den) in [
        (vec![2.0e4], vec![1.0, 0.0]),                              // order 1
        (vec![1.0e6], vec![1.0, 50.0, 0.0]),                        // order 2
        (vec![1.0e11], vec![1.0, 300.0, 3.0e4, 1.0e6, 0.0]),        // order 4
        (vec![1.0e13], vec![1.0, 400.0, 6.0e4, 4.0e6, 1.0e8, 0.0]), // order 5: reference path
    ] {
        let mut cfg = Config {
            duration: 1.0,
            ..Config::default()
        };
        cfg.plant.x = TransferFunction::new(num, den);
        let sim = Simulator::new(&cfg).unwrap();
        let sc = sim.scenarios(&["circle", "bow"]).unwrap();
        for _ in 0..3 {
            let v: Vec<f64> = (0..18).map(|_| 0.1 + 1.8 * r.next()).collect();
            assert_eq!(
                sim.fitness(&v, &sc).unwrap().to_bits(),
                sim.fitness_reference(&v, &sc).unwrap().to_bits()
            );
        }
    }
}

#[test]
fn lane_batched_equals_reference_bitwise() {
    let mut r = Lcg(99);
    for case in 0..25 {
        let cfg = random_config(&mut r);
        let sim = Simulator::new(&cfg).unwrap();
        // One to four contours: the (row, contour) lane groups then straddle
        // rows and contours in every way.
        let count = 1 + (r.next() * 4.0) as usize;
        let names: Vec<&str> = (0..count.min(4)).map(|_| r.pick(&CONTOUR_NAMES)).collect();
        let sc = sim.scenarios(&names).unwrap();
        let dim = if r.next() < 0.3 { 19 } else { 18 };
        let rows = LANES + (r.next() * (2 * LANES - 1) as f64) as usize; // full groups and a remainder
        let mut pop = Vec::new();
        for _ in 0..rows {
            for i in 0..dim {
                // Orders of 1.0 exactly (no filter) in some rows, to mix
                // filtered and unfiltered lanes.
                let v = if i == 18 {
                    -8.0 + 16.0 * r.next()
                } else if (i % 6 == 4 || i % 6 == 5) && r.next() < 0.15 {
                    1.0
                } else {
                    0.1 + 1.8 * r.next()
                };
                pop.push(v);
            }
        }
        let fast: Vec<u64> = sim
            .fitness_batch(&pop, dim, &sc)
            .into_iter()
            .map(|v| v.unwrap().to_bits())
            .collect();
        let refr: Vec<u64> = sim
            .fitness_batch_reference(&pop, dim, &sc)
            .into_iter()
            .map(|v| v.unwrap().to_bits())
            .collect();
        assert_eq!(fast, refr, "case {case}: {cfg:?}");
    }
}

/// `LANES` random in-box candidates, alone and lane-batched.
fn random_lanes(sim: &Simulator, r: &mut Lcg) -> (Vec<SingleLoop<3>>, LaneGroup<3>) {
    let cands: Vec<Candidate> = (0..LANES)
        .map(|_| {
            let v: Vec<f64> = (0..18).map(|_| 0.1 + 1.8 * r.next()).collect();
            sim.candidate(&Params::from_vector(&v).unwrap()).unwrap()
        })
        .collect();
    let loops = cands
        .iter()
        .map(|c| SingleLoop::<3>::new(&sim.cfg, &sim.plant, [c]).unwrap())
        .collect();
    let lanes =
        LaneGroup::<3>::new(&sim.cfg, &sim.plant, std::array::from_fn(|l| &cands[l])).unwrap();
    (loops, lanes)
}

/// The single-candidate fast loop of `p`, if the config fits it.
fn single(sim: &Simulator, p: &Params) -> Option<SingleLoop<3>> {
    SingleLoop::<3>::new(&sim.cfg, &sim.plant, [&sim.candidate(p).unwrap()])
}

#[test]
fn lane_loop_metrics_equal_scalar() {
    let mut r = Lcg(5);
    let cfg = Config {
        duration: 2.0,
        abort_error: 3000.0,
        ..Config::default()
    };
    let sim = Simulator::new(&cfg).unwrap();
    let sc = sim.scenarios(&["heart"]).unwrap();
    let (loops, lanes) = random_lanes(&sim, &mut r);
    let m = lanes.run(&sc[0]);
    for l in 0..LANES {
        assert_eq!(bits(&m[l]), bits(&loops[l].run(&sc[0])[0]), "lane {l}");
    }
}

#[test]
fn lanes_on_different_contours_equal_scalar() {
    let mut r = Lcg(23);
    let mut uneven = 0;
    for case in 0..8 {
        let mut cfg = random_config(&mut r);
        cfg.abort_error = 3000.0;
        if case == 0 {
            // Constant feed gives the contours different lengths.
            cfg.time_law = TimeLaw::ConstantFeed;
        }
        let sim = Simulator::new(&cfg).unwrap();
        let names: [&str; LANES] = std::array::from_fn(|_| r.pick(&CONTOUR_NAMES));
        let sc = sim.scenarios(&names).unwrap();
        let len: Vec<usize> = sc.iter().map(|s| s.reference.rx.len()).collect();
        uneven += (len.iter().min() != len.iter().max()) as usize;
        let (loops, lanes) = random_lanes(&sim, &mut r);
        let m = lanes.run_each(std::array::from_fn(|l| &sc[l]));
        let itae = lanes.run_fitness_each(std::array::from_fn(|l| &sc[l]));
        for l in 0..LANES {
            let [scalar] = loops[l].run(&sc[l]);
            assert_eq!(
                bits(&m[l]),
                bits(&scalar),
                "case {case} lane {l}: {names:?} {cfg:?}"
            );
            assert_eq!(
                itae[l].to_bits(),
                scalar.objective.to_bits(),
                "case {case} lane {l}"
            );
        }
    }
    assert!(uneven > 0, "no case had lanes of different lengths");
}

#[test]
fn fitness_only_lanes_equal_full_metrics() {
    let mut r = Lcg(11);
    for _ in 0..6 {
        let cfg = random_config(&mut r);
        let sim = Simulator::new(&cfg).unwrap();
        let sc = sim.scenarios(&[r.pick(&CONTOUR_NAMES)]).unwrap();
        let (_, lanes) = random_lanes(&sim, &mut r);
        let full = lanes.run(&sc[0]);
        let fitness = lanes.run_fitness(&sc[0]);
        for l in 0..LANES {
            assert_eq!(full[l].objective.to_bits(), fitness[l].to_bits());
        }
    }
}

#[test]
fn instruction_sets_give_the_same_bits() {
    let mut r = Lcg(2024);
    let isas: Vec<Isa> = [Isa::Baseline, Isa::Avx2]
        .into_iter()
        .filter(|i| i.available())
        .collect();
    for case in 0..12 {
        let cfg = random_config(&mut r);
        let sim = Simulator::new(&cfg).unwrap();
        let sc = sim.scenarios(&[r.pick(&CONTOUR_NAMES)]).unwrap();
        let (loops, lanes) = random_lanes(&sim, &mut r);
        let scalar: Vec<Vec<Vec<u64>>> = isas
            .iter()
            .map(|&i| {
                loops
                    .iter()
                    .map(|l| bits(&l.clone().with_isa(i).run(&sc[0])[0]))
                    .collect()
            })
            .collect();
        let batched: Vec<Vec<Vec<u64>>> = isas
            .iter()
            .map(|&i| {
                lanes
                    .clone()
                    .with_isa(i)
                    .run(&sc[0])
                    .iter()
                    .map(bits)
                    .collect()
            })
            .collect();
        for k in 1..isas.len() {
            assert_eq!(scalar[0], scalar[k], "case {case}: {:?}", isas[k]);
            assert_eq!(batched[0], batched[k], "case {case}: {:?}", isas[k]);
        }
        assert_eq!(scalar[0], batched[0], "case {case}: lanes against scalar");
    }
}

/// Rows the fast loop cannot take (more sections than it holds) run on the
/// reference path, and a row with invalid parameters gives its own error,
/// without disturbing the other rows of its lane group.
#[test]
fn batch_rows_off_the_fast_path() {
    let mut r = Lcg(31);
    for n in [3, 12] {
        let mut cfg = Config {
            duration: 0.5,
            ..Config::default()
        };
        cfg.oustaloup.n = n; // 12: 25 sections, above the fast path's 21
        let sim = Simulator::new(&cfg).unwrap();
        let sc = sim.scenarios(&["star", "heart", "circle"]).unwrap();
        let rows = 7;
        let mut pop: Vec<f64> = (0..rows * 18).map(|_| 0.1 + 1.8 * r.next()).collect();
        pop[2 * 18 + 3] = f64::NAN; // row 2
        let sections = single(&sim, &Params::from_vector(&pop[..18]).unwrap());
        assert_eq!(sections.is_some(), n == 3, "n {n}: fast path taken or not");
        let fast = sim.fitness_batch(&pop, 18, &sc);
        let refr = sim.fitness_batch_reference(&pop, 18, &sc);
        assert_eq!(fast.len(), rows);
        for (i, (a, b)) in fast.iter().zip(&refr).enumerate() {
            match (a, b) {
                (Ok(a), Ok(b)) => assert_eq!(a.to_bits(), b.to_bits(), "n {n} row {i}"),
                (Err(a), Err(b)) => {
                    assert_eq!(i, 2);
                    assert_eq!(a, b);
                    assert!(a.message.contains("must be finite"), "{a:?}");
                }
                _ => panic!("n {n} row {i}: {a:?} against {b:?}"),
            }
        }
        assert!(fast[2].is_err());
    }
}

/// Every controller law (the baselines beside the FOFPID) on the fast
/// loops, alone and lane-batched, gives the reference loop's bits, on
/// random vectors in the law's box and random configs.
#[test]
fn every_law_on_the_fast_loops_equals_reference_bitwise() {
    use gantry_rs::controller::{Law, Layout};
    let mut r = Lcg(2024);
    for law in Law::ALL {
        for case in 0..8 {
            let mut cfg = random_config(&mut r);
            cfg.controller = law;
            cfg.tune_kc = r.next() < 0.3;
            let sim = Simulator::new(&cfg).unwrap();
            let layout = Layout::of(&cfg);
            let (lo, hi) = layout.bounds();
            let draw = |r: &mut Lcg| -> Vec<f64> {
                lo.iter()
                    .zip(&hi)
                    .map(|(a, b)| a + (b - a) * r.next())
                    .collect()
            };
            let name = r.pick(&CONTOUR_NAMES);
            let sc = sim.scenarios(&[name, r.pick(&CONTOUR_NAMES)]).unwrap();
            let v = draw(&mut r);
            let p = sim.params(&v).unwrap();
            let fast = single(&sim, &p).expect("every law fits the fast path");
            let [a] = fast.run(&sc[0]);
            let b = sim.run(&p, &sc[0], None).unwrap();
            assert_eq!(bits(&a), bits(&b), "{law:?} case {case}: {cfg:?} {v:?}");
            let rows = LANES + 3;
            let pop: Vec<f64> = (0..rows).flat_map(|_| draw(&mut r)).collect();
            // The batch runs on the lane loop (not the reference loop it
            // falls back to).
            let cands: Vec<Candidate> = pop
                .chunks(v.len())
                .take(LANES)
                .map(|row| sim.candidate(&sim.params(row).unwrap()).unwrap())
                .collect();
            assert!(
                LaneGroup::<3>::new(&sim.cfg, &sim.plant, std::array::from_fn(|l| &cands[l]))
                    .is_some(),
                "{law:?}: the lane loop takes the batch"
            );
            let fast: Vec<u64> = sim
                .fitness_batch(&pop, v.len(), &sc)
                .into_iter()
                .map(|v| v.unwrap().to_bits())
                .collect();
            let refr: Vec<u64> = sim
                .fitness_batch_reference(&pop, v.len(), &sc)
                .into_iter()
                .map(|v| v.unwrap().to_bits())
                .collect();
            assert_eq!(fast, refr, "{law:?} case {case}: {cfg:?}");
        }
    }
}

/// A plant set's batch (each plant's lane groups, the members combined)
/// gives the reference loop's bits, under each aggregate and random configs.
#[test]
fn plant_set_batches_equal_reference_bitwise() {
    use gantry_rs::plantset::Aggregate;
    let mut r = Lcg(77);
    for case in 0..9 {
        let mut cfg = random_config(&mut r);
        cfg.plant_set.perturbed = 1 + (r.next() * 4.0) as usize;
        cfg.plant_set.seed = case;
        cfg.plant_set.nominal = r.next() < 0.5;
        cfg.plant_set.aggregate = r.pick(&[Aggregate::Mean, Aggregate::Worst, Aggregate::Cvar]);
        cfg.plant_set.cvar_level = r.pick(&[0.0, 0.5, 0.9]);
        let sim = Simulator::new(&cfg).unwrap();
        assert!(!sim.plants.is_empty());
        let sc = sim.scenarios(&[r.pick(&CONTOUR_NAMES), "star"]).unwrap();
        let rows = LANES + 5;
        let pop: Vec<f64> = (0..rows * 18).map(|_| 0.1 + 1.8 * r.next()).collect();
        let bits = |v: Vec<gantry_rs::Result<f64>>| -> Vec<u64> {
            v.into_iter().map(|x| x.unwrap().to_bits()).collect()
        };
        let fast = bits(sim.fitness_batch(&pop, 18, &sc));
        assert_eq!(
            fast,
            bits(sim.fitness_batch_reference(&pop, 18, &sc)),
            "case {case}"
        );
        assert_eq!(
            sim.fitness(&pop[..18], &sc).unwrap().to_bits(),
            fast[0],
            "case {case}: one row"
        );
    }
}
