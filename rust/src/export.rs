//! The tuned controller for a real servo loop: a self-contained C99 header
//! and source, and a JSON description holding every coefficient.
//!
//! Both describe exactly the controller the simulator runs: the three axis
//! FOFPIDs of one parameter vector under one config (their fractional
//! operators as built, in the form they run: integer stages, then the
//! parallel or the cascade form of the discretised Oustaloup filter), the
//! fuzzy controller with the config's t-norm and aggregation, the sync
//! architecture's input mixing, the saturation and the divergence rule. The
//! C step performs the reference loop's operations in the same order, so
//! compiled without floating-point contraction (`-ffp-contract=off`) it
//! returns the simulator's voltages to the bit; the coefficients are written
//! as C99 hexadecimal constants (and the JSON's as shortest round-trip
//! decimals), so nothing is lost in the text.

use crate::config::Config;
use crate::contours::CONTOUR_NAMES;
use crate::controller::{AxisController, Fofpid, Law, Layout, Params};
use crate::error::{Error, Result};
use crate::fractional::FracOp;
use crate::fuzzy::{Aggregation, TNorm, INPUT_PEAKS, OUTPUT_SINGLETONS};
use crate::sim::{Candidate, Scenario, Simulator};
use crate::sync::Sync;
use serde::Serialize;
use serde_json::{json, Value};
use std::fmt::Write;

/// Version of the JSON description's layout (`"version"`).
pub const FORMAT_VERSION: u32 = 1;

/// The three texts of an exported controller.
#[derive(Debug, Clone)]
pub struct Export {
    /// `<name>.h`
    pub header: String,
    /// `<name>.c`
    pub source: String,
    /// `<name>.json`
    pub json: String,
    /// `<name>_replay.c`: a program that replays recorded samples (CSV on
    /// stdin) through the controller, for checking it on a machine's compiler.
    pub replay: String,
    /// The controller's control effort, simulated on the paper's four
    /// contours under the config (written into the JSON and the header).
    pub effort: EffortCheck,
}

/// The effort of an exported controller on the paper's contours, and
/// whether it is fit for a drive.
#[derive(Debug, Clone)]
pub struct EffortCheck {
    /// Each contour's metrics (reference loop), in [`CONTOUR_NAMES`] order.
    pub contours: Vec<(&'static str, crate::Metrics)>,
    /// Why the controller should not go to a drive (it chatters or
    /// diverges on some contour, the worst case over the contours), or
    /// `None`.
    pub not_deployable: Option<String>,
}

impl EffortCheck {
    /// Simulate `p` under `sim`'s config on the paper's contours (side by
    /// side on the current rayon pool; each run is its own, so the results
    /// do not depend on the threads).
    pub fn of(sim: &Simulator, p: &Params) -> Result<EffortCheck> {
        EffortCheck::on(sim, p, &paper_scenarios(sim)?)
    }

    /// As [`EffortCheck::of`], on the paper's contours already built for
    /// `sim` ([`paper_scenarios`]: building them is most of an export's
    /// time, so a caller that exports several controllers under one config
    /// builds them once).
    pub fn on(sim: &Simulator, p: &Params, scenarios: &[Scenario]) -> Result<EffortCheck> {
        use rayon::prelude::*;
        if scenarios.len() != CONTOUR_NAMES.len()
            || scenarios
                .iter()
                .zip(CONTOUR_NAMES)
                .any(|(s, n)| s.name != n)
        {
            return Err(Error::config(
                "scenarios",
                format!("expected the paper's contours {CONTOUR_NAMES:?} in that order"),
            ));
        }
        let contours = CONTOUR_NAMES
            .par_iter()
            .zip(scenarios)
            .map(|(&name, sc)| Ok((name, sim.run(p, sc, None)?)))
            .collect::<Result<Vec<_>>>()?;
        let diverged: Vec<&str> = contours
            .iter()
            .filter(|(_, m)| m.diverged)
            .map(|(n, _)| *n)
            .collect();
        let worst = |f: &dyn Fn(&crate::Metrics) -> f64| {
            contours.iter().map(|(_, m)| f(m)).fold(0.0, f64::max)
        };
        let du = [0, 1, 2].map(|a| worst(&|m| m.effort.du_rms[a]));
        let sat = worst(&|m| m.effort.saturation_any);
        let mut why: Vec<String> = Vec::new();
        if !diverged.is_empty() {
            why.push(format!("diverges on {}", diverged.join(", ")));
        }
        why.extend(crate::metrics::chatter_reason(du, sat));
        Ok(EffortCheck {
            contours,
            not_deployable: (!why.is_empty()).then(|| {
                format!(
                    "chattering controller (worst over the paper's contours): {}",
                    why.join("; ")
                )
            }),
        })
    }

    fn json(&self) -> Value {
        let per: serde_json::Map<String, Value> = self
            .contours
            .iter()
            .map(|(n, m)| {
                let e = &m.effort;
                let axes = |v: [f64; 3]| json!({"x": v[0], "ym": v[1], "ys": v[2]});
                (
                    n.to_string(),
                    json!({
                        "ate": m.ate,
                        "max_sync": m.max_sync,
                        "diverged": m.diverged,
                        "u_rms": axes(e.u_rms),
                        "du_rms": axes(e.du_rms),
                        "u_peak": axes(e.u_peak),
                        "saturation_fraction": axes(e.saturation),
                        "saturation_fraction_any": e.saturation_any,
                        "effort_share": e.effort_share,
                        "chatter": e.chatter(),
                    }),
                )
            })
            .collect();
        json!({
            "contours": per,
            "chatter": self.not_deployable.is_some(),
            "reason": self.not_deployable,
            "thresholds": {
                "du_rms": crate::metrics::CHATTER_DU_RMS,
                "saturation_fraction": crate::metrics::CHATTER_SATURATION,
            },
            "units": {"u": "V", "du": "V per sample", "sync": "um", "ate": "um"},
        })
    }

    /// The header's comment lines: a table of the effort per contour and
    /// the verdict.
    fn comment(&self) -> String {
        let mut s = String::new();
        s.push_str(
            " * Control effort, simulated on the paper's contours under the export's config\n",
        );
        s.push_str(" * (RMS du in V per sample; u in V; ATE and max sync in um):\n");
        let _ = writeln!(
            s,
            " *   {:<7}  {:<17}  {:<17}  {:>6}  {:>7}  {:>8}",
            "contour", "RMS du x/ym/ys", "RMS u x/ym/ys", "sat %", "ATE", "max sync"
        );
        for (n, m) in &self.contours {
            let e = &m.effort;
            let du = format!("{:.3}/{:.3}/{:.3}", e.du_rms[0], e.du_rms[1], e.du_rms[2]);
            let u = format!("{:.2}/{:.2}/{:.2}", e.u_rms[0], e.u_rms[1], e.u_rms[2]);
            let _ = writeln!(
                s,
                " *   {n:<7}  {du:<17}  {u:<17}  {:>6.2}  {:>7.2}  {:>8.2}{}",
                100.0 * e.saturation_any,
                m.ate,
                m.max_sync,
                if m.diverged { "  diverged" } else { "" },
            );
        }
        match &self.not_deployable {
            Some(why) => {
                s.push_str(" *\n");
                let _ = writeln!(s, " * WARNING: {why}.");
                s.push_str(" * Do not run it on a machine.\n");
            }
            None => {
                s.push_str(" *\n");
                let _ = writeln!(
                    s,
                    " * No chatter: RMS du <= {} V per sample on every axis and saturation at",
                    crate::metrics::CHATTER_DU_RMS
                );
                let _ = writeln!(
                    s,
                    " * <= {} % of samples, on every contour.",
                    100.0 * crate::metrics::CHATTER_SATURATION
                );
            }
        }
        s
    }
}

/// Axis names in the step's order, and what each controller acts on.
const AXES: [&str; 3] = ["x", "ym", "ys"];

/// Check `name` is a C identifier the export can prefix its symbols with.
pub fn check_name(name: &str) -> Result<()> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_');
    if ok {
        Ok(())
    } else {
        Err(Error::config(
            "name",
            format!(
                "must be a C identifier of at most 64 characters (letters, digits, _; \
                 not starting with a digit), got {name:?}"
            ),
        ))
    }
}

/// `v` as a C99 hexadecimal floating constant: exact, whatever the
/// compiler's decimal conversion. `v` must be finite.
pub fn c_double(v: f64) -> String {
    let bits = v.to_bits();
    let sign = if bits >> 63 == 1 { "-" } else { "" };
    let exp = ((bits >> 52) & 0x7ff) as i64;
    let mant = bits & ((1u64 << 52) - 1);
    if exp == 0 {
        // Zero and the subnormals: 0x0.mmm p-1022.
        format!("{sign}0x0.{mant:013x}p-1022")
    } else {
        format!("{sign}0x1.{mant:013x}p{:+}", exp - 1023)
    }
}

/// A config enum's name as the config files spell it (its serde name).
fn label<T: Serialize>(v: &T) -> String {
    match serde_json::to_value(v) {
        Ok(Value::String(s)) => s,
        other => format!("{other:?}"),
    }
}

/// How the exported files name `law`, and its equations per axis.
fn law_text(law: Law) -> (&'static str, &'static str) {
    match law {
        Law::Fofpid => (
            "FOFPID",
            "E = Ke e / e_scale, dE = Kde D^mu e / de_scale,\n * c = FLC(E, dE), \
             u = sat(u_scale (alpha c + beta I^lambda c))",
        ),
        Law::FuzzyPid => (
            "fuzzy PID",
            "E = Ke e / e_scale, dE = Kde D e / de_scale,\n * c = FLC(E, dE), \
             u = sat(u_scale (alpha c + beta I c))",
        ),
        Law::Fopid => (
            "FOPID",
            "c = kp e / e_scale + kd D^mu e / de_scale,\n * \
             u = sat(u_scale (c + I^lambda (ki e / e_scale)))",
        ),
        Law::Pid => (
            "PID",
            "c = kp e / e_scale + kd D e / (1 + Tf D) / de_scale,\n * \
             u = sat(u_scale (c + I (ki e / e_scale)))",
        ),
    }
}

/// The law the candidate's axes run.
fn cand_law(cand: &Candidate) -> Law {
    fofpids(cand)[0].law
}

/// The three axes' controllers (x, master, slave).
fn fofpids(cand: &Candidate) -> [&Fofpid; 3] {
    cand.axes.each_ref().map(|a| match a {
        AxisController::Fofpid(f) => f,
    })
}

/// An operator's JSON: its order, integer stages and the coefficients of the
/// form it runs.
fn op_json(op: &FracOp) -> Value {
    let mut v = json!({
        "q": op.q,
        "int_order": op.int_order,
        "form": op.running_form(),
    });
    if let Some(par) = &op.parallel {
        v["direct"] = json!(par.direct);
        v["pole"] = json!(par.pole);
        v["weight"] = json!(par.weight);
    } else if !op.sections.is_empty() {
        v["gain"] = json!(op.gain);
        v["b0"] = json!(op.sections.iter().map(|s| s.b0).collect::<Vec<_>>());
        v["b1"] = json!(op.sections.iter().map(|s| s.b1).collect::<Vec<_>>());
        v["a1"] = json!(op.sections.iter().map(|s| s.a1).collect::<Vec<_>>());
    }
    v
}

/// The files' stem and symbols' prefix when none is given: `gantry_<law>`
/// (`gantry_fofpid`, `gantry_pid`, `gantry_fopid`, `gantry_fuzzy_pid`).
pub fn default_name(law: Law) -> String {
    format!("gantry_{}", law.name().replace('-', "_"))
}

/// Export the controller of `p` under `sim`'s config with symbols prefixed
/// `name` (a C identifier).
pub fn export(sim: &Simulator, p: &Params, name: &str) -> Result<Export> {
    check_name(name)?;
    export_on(sim, p, name, &paper_scenarios(sim)?)
}

/// The paper's four contours under `sim`'s config, in [`CONTOUR_NAMES`]
/// order: what [`export_on`] checks a controller's effort on.
pub fn paper_scenarios(sim: &Simulator) -> Result<Vec<Scenario>> {
    sim.scenarios(&CONTOUR_NAMES)
}

/// As [`export`], with the paper's contours under `sim`'s config already
/// built ([`paper_scenarios`]).
pub fn export_on(
    sim: &Simulator,
    p: &Params,
    name: &str,
    scenarios: &[Scenario],
) -> Result<Export> {
    check_name(name)?;
    let (cand, cfg) = (sim.candidate(p)?, &sim.cfg);
    let effort = EffortCheck::on(sim, p, scenarios)?;
    let margins = margins_json(sim, p)?;
    let json = description(&cand, cfg, p, &effort, margins)?;
    let max_n = fofpids(&cand)
        .iter()
        .flat_map(|f| [f.d_mu.sections.len(), f.i_lambda.sections.len()])
        .max()
        .unwrap_or(0);
    let header = header(name, cfg, max_n, p, &effort);
    let source = source(name, &cand, cfg);
    Ok(Export {
        header,
        source,
        json,
        replay: replay(name),
        effort,
    })
}

/// The loops' margins, linearised at the origin ([`crate::linear`]) on
/// 1000 frequencies: what `gantry_rs.diagnose` gives, by loop.
fn margins_json(sim: &Simulator, p: &Params) -> Result<Value> {
    let loops = crate::linear::Loops::new(&sim.cfg, &sim.plant, p)?;
    let w = crate::linear::grid(sim.cfg.ts, 1000)?;
    let finite = |x: f64| if x.is_finite() { json!(x) } else { Value::Null };
    let hz = |x: f64| finite(x / (2.0 * std::f64::consts::PI));
    let db = |x: f64| {
        if x.is_finite() && x > 0.0 {
            json!(20.0 * x.log10())
        } else {
            Value::Null
        }
    };
    let per: serde_json::Map<String, Value> = crate::linear::report(&loops, &w)
        .into_iter()
        .map(|r| {
            let m = r.margins;
            (
                r.name.to_string(),
                json!({
                    "crossover_hz": hz(m.crossover),
                    "phase_margin_deg": finite(m.phase_margin),
                    "gain_margin_db": db(m.gain_margin),
                    "gain_reduction_db": db(m.gain_margin_low),
                    // The sensitivity of an unstable loop measures nothing.
                    "ms": if r.radius < 1.0 { finite(m.ms) } else { Value::Null },
                    "closed_loop_radius": finite(r.radius),
                    "stable": r.radius < 1.0,
                }),
            )
        })
        .collect();
    Ok(json!({
        "linearised": "at the origin: fuzzy slopes, the realised fractional filters, no saturation",
        "loops": per,
    }))
}

fn description(
    cand: &Candidate,
    cfg: &Config,
    p: &Params,
    effort: &EffortCheck,
    margins: Value,
) -> Result<String> {
    let layout = p.layout();
    let names = layout.names();
    let vector = p.to_vector();
    let fs = fofpids(cand);
    let axes: Vec<Value> = fs
        .iter()
        .zip(AXES)
        .map(|(f, axis)| {
            json!({
                "axis": axis,
                "fuzzy": f.fuzzy,
                "ki_n": f.ki_n,
                "ke_n": f.ke_n,
                "kde_n": f.kde_n,
                "alpha": f.alpha,
                "beta": f.beta,
                "u_scale": f.scale.u_scale,
                "u_max": f.u_max,
                "aw": f.aw,
                "d_mu": op_json(&f.d_mu),
                "i_lambda": op_json(&f.i_lambda),
            })
        })
        .collect();
    let fuzzy = fs[0].flc.cfg;
    let doc = json!({
        "format": "gantry_rs controller",
        "version": FORMAT_VERSION,
        "generator": format!("gantry_rs {}", env!("CARGO_PKG_VERSION")),
        "law": p.law.name(),
        "units": {"position": "um", "voltage": "V", "time": "s"},
        "ts": cfg.ts,
        "inv_ts": 1.0 / cfg.ts,
        "sync": label(&cfg.sync),
        "kc": cand.kc,
        "abort_error": cfg.abort_error,
        "fuzzy": {
            "t_norm": label(&fuzzy.t_norm),
            "aggregation": label(&fuzzy.aggregation),
            "input_peaks": INPUT_PEAKS,
            "half_width": 0.5,
            "output_singletons": OUTPUT_SINGLETONS,
        },
        "parameters": names.iter().zip(&vector).map(|(n, v)| json!([n, v])).collect::<Vec<_>>(),
        "axes": axes,
        "effort": effort.json(),
        "margins": margins,
        "config": serde_json::to_value(cfg).map_err(|e| Error::config("config", e.to_string()))?,
    });
    serde_json::to_string_pretty(&doc).map_err(|e| Error::config("config", e.to_string()))
}

fn header(name: &str, cfg: &Config, max_n: usize, p: &Params, effort: &EffortCheck) -> String {
    let up = name.to_ascii_uppercase();
    let layout: Layout = p.layout();
    let mut gains = String::new();
    for (n, v) in layout.names().iter().zip(p.to_vector()) {
        let _ = writeln!(gains, " *   {n:<20} {v:?}");
    }
    format!(
        r#"/* {name}.h: the {title} gantry controller exported by gantry_rs {version}.
 *
 * One call per sample at ts = {ts:?} s: the measured positions in, the three
 * motor voltages out (x, Y master, Y slave), in the simulator's units
 * (positions in um, voltages in V). Compiled as C99 without floating-point
 * contraction (gcc/clang: -ffp-contract=off) it returns what the simulator's
 * controller returns, to the bit; with contraction the results differ at the
 * rounding level.
 *
 * Parameters:
{gains} *
{effort} */
#ifndef {up}_H
#define {up}_H

#ifdef __cplusplus
extern "C" {{
#endif

/* Sample time (s). */
#define {up}_TS {ts_hex} /* {ts:?} */
/* Voltage saturation (V). */
#define {up}_U_MAX {umax_hex} /* {umax:?} */

/* Most Oustaloup sections of an operator. */
#define {up}_MAX_SECTIONS {max_n}

/* One fractional operator's state: its integer stages' last input and
 * output, its Oustaloup filter's states, whether it has seen a sample. */
typedef struct {{
    double stage_in[2];
    double stage_out[2];
    double s[{up}_MAX_SECTIONS];
    int started;
}} {name}_op_state;

typedef struct {{
    {name}_op_state d_mu;
    {name}_op_state i_lambda;
    double excess; /* the last sample's saturation excess u - v (anti-windup) */
}} {name}_axis_state;

/* The controller's whole state: the axes x, Y master, Y slave. */
typedef struct {{
    {name}_axis_state axis[3];
}} {name}_state;

/* Zero the state (the simulator starts every run from it). */
void {name}_init({name}_state *st);

/* One sample: the references rx, ry and the measured positions x, y_M, y_S
 * (um) give the voltages u[0] (x), u[1] (master), u[2] (slave), saturated to
 * +-{up}_U_MAX. Returns 0, or 1 when the simulator's divergence rule trips
 * (some tracking or sync error beyond {abort:?} um, or a NaN, or a voltage
 * that is not finite): the simulator stops there, and a real loop should
 * switch its drives off. */
int {name}_step({name}_state *st, double rx, double ry, double x, double ym, double ys,
{pad}double u[3]);

#ifdef __cplusplus
}}
#endif

#endif /* {up}_H */
"#,
        version = env!("CARGO_PKG_VERSION"),
        title = law_text(p.law).0,
        ts = cfg.ts,
        ts_hex = c_double(cfg.ts),
        umax = cfg.u_max,
        umax_hex = c_double(cfg.u_max),
        max_n = max_n.max(1),
        abort = cfg.abort_error,
        pad = " ".repeat(name.len() + 10),
        effort = effort.comment(),
    )
}

/// A C array of `v` (one 0 for an empty one: C has no empty arrays).
fn c_array(name: &str, v: &[f64]) -> String {
    let mut s = format!("static const double {name}[] = {{");
    if v.is_empty() {
        s.push_str("0.0");
    }
    for (i, x) in v.iter().enumerate() {
        let sep = if i == 0 { "" } else { "," };
        let _ = write!(s, "{sep}\n    {} /* {x:?} */", c_double(*x));
    }
    s.push_str("\n};\n");
    s
}

/// The op's static tables and its initialiser.
fn op_c(prefix: &str, op: &FracOp) -> (String, String) {
    let mut tables = String::new();
    let null = || "NULL".to_string();
    let mut arrays: [String; 5] = std::array::from_fn(|_| null());
    let (mut direct, mut gain, mut n, mut form_id) = (0.0, 1.0, 0, 0);
    let mut table = |slot: usize, suffix: &str, v: &[f64]| {
        let name = format!("{prefix}_{suffix}");
        tables.push_str(&c_array(&name, v));
        arrays[slot] = name;
    };
    if let Some(par) = &op.parallel {
        (direct, n, form_id) = (par.direct, par.pole.len(), 1);
        table(0, "POLE", &par.pole);
        table(1, "WEIGHT", &par.weight);
    } else if !op.sections.is_empty() {
        (gain, n, form_id) = (op.gain, op.sections.len(), 2);
        let col = |f: fn(&crate::fractional::Section) -> f64| -> Vec<f64> {
            op.sections.iter().map(f).collect()
        };
        table(2, "B0", &col(|s| s.b0));
        table(3, "B1", &col(|s| s.b1));
        table(4, "A1", &col(|s| s.a1));
    }
    let init = format!(
        "{{ /* s^{q:?} */ {int_order}, {form_id}, {n}, {gain} /* {gain_d:?} */, {direct} /* {direct_d:?} */,\n      \
         {a} }}",
        q = op.q,
        int_order = op.int_order,
        gain = c_double(gain),
        gain_d = gain,
        direct = c_double(direct),
        direct_d = direct,
        a = arrays.join(", "),
    );
    (tables, init)
}

/// The C source. Its file-local identifiers never end as the public ones
/// do (`_init`, `_step`, `_state`, `_H`, `_TS`, `_U_MAX`, `_MAX_SECTIONS`), so
/// no `name` makes a public symbol or macro collide with them.
fn source(name: &str, cand: &Candidate, cfg: &Config) -> String {
    let mut tables = String::new();
    let mut laws = Vec::new();
    let fs = fofpids(cand);
    for (f, axis) in fs.iter().zip(AXES) {
        let up = axis.to_ascii_uppercase();
        let (td, d) = op_c(&format!("{up}_D"), &f.d_mu);
        let (ti, i) = op_c(&format!("{up}_I"), &f.i_lambda);
        tables.push_str(&td);
        tables.push_str(&ti);
        laws.push(format!(
            "    /* {axis} */\n    {{ {fuzzy}, {ki_n} /* {ki_n_d:?} */,\n      \
             {ke_n} /* {ke_n_d:?} */, {kde_n} /* {kde_n_d:?} */,\n      \
             {alpha} /* {alpha_d:?} */, {beta} /* {beta_d:?} */,\n      \
             {u_scale} /* {u_scale_d:?} */, {u_max} /* {u_max_d:?} */,\n      \
             {aw} /* {aw_d:?} */,\n      {d},\n      {i} }}",
            fuzzy = f.fuzzy as i32,
            ki_n = c_double(f.ki_n),
            ki_n_d = f.ki_n,
            ke_n = c_double(f.ke_n),
            ke_n_d = f.ke_n,
            kde_n = c_double(f.kde_n),
            kde_n_d = f.kde_n,
            alpha = c_double(f.alpha),
            alpha_d = f.alpha,
            beta = c_double(f.beta),
            beta_d = f.beta,
            u_scale = c_double(f.scale.u_scale),
            u_scale_d = f.scale.u_scale,
            u_max = c_double(f.u_max),
            u_max_d = f.u_max,
            aw = c_double(f.aw),
            aw_d = f.aw,
        ));
    }
    let fuzzy = fs[0].flc.cfg;
    let and = match fuzzy.t_norm {
        TNorm::Min => "min_(a, b)",
        TNorm::Product => "a * b",
    };
    let agg = match fuzzy.aggregation {
        Aggregation::Max => "max_(mu[i + j], w)",
        Aggregation::Sum => "mu[i + j] + w",
    };
    // Only the min t-norm needs min_ (an unused static function is a
    // warning).
    let min_fn = match fuzzy.t_norm {
        TNorm::Min => {
            "\nstatic double min_(double a, double b)\n{\n    if (a != a) return b;\n    \
             if (b != b) return a;\n    return a < b ? a : b;\n}\n"
        }
        TNorm::Product => "",
    };
    let inputs = match cfg.sync {
        Sync::Parallel => "in_m = em;\n    in_s = es;",
        Sync::MasterSlave => "in_m = em;\n    in_s = esync;",
        Sync::CrossCoupled => "in_m = em - KC * esync;\n    in_s = es + KC * esync;",
    };
    let peaks: Vec<String> = INPUT_PEAKS.iter().map(|v| c_double(*v)).collect();
    let singletons: Vec<String> = OUTPUT_SINGLETONS.iter().map(|v| c_double(*v)).collect();
    format!(
        r#"/* {name}.c: the {title} gantry controller exported by gantry_rs {version}
 * (see {name}.h). Each axis: {equations};
 * sync {sync}. */
#include <math.h>
#include <stddef.h>

#include "{name}.h"

/* A fractional operator s^q: |int_order| exact integer stages (backward
 * differences for > 0, trapezoidal integrators for < 0), then the Oustaloup
 * filter of the fractional part in the form it runs: 1 parallel (y = direct v
 * + sum s_k, s_k <- pole_k s_k + weight_k v), 2 cascade (v <- gain v, then
 * per section y = b0 v + s, s <- b1 v - a1 y), 0 none. */
typedef struct {{
    int int_order;
    int form;
    int n;
    double gain;
    double direct;
    const double *pole;
    const double *weight;
    const double *b0;
    const double *b1;
    const double *a1;
}} frac_op;

typedef struct {{
    int fuzzy; /* 1: c = FLC(ke_n e, kde_n de); 0: c = ke_n e + kde_n de */
    double ki_n; /* without the fuzzy controller: the integral's input is ki_n e */
    double ke_n; /* Ke / e_scale (kp / e_scale) */
    double kde_n; /* Kde / de_scale (kd / de_scale) */
    double alpha;
    double beta;
    double u_scale;
    double u_max;
    double aw; /* back-calculation: 1 / (T_t u_scale beta); 0: none */
    frac_op d_mu;
    frac_op i_lambda;
}} axis_law;

static const double TS = {ts} /* {ts_d:?} */;
static const double TS_INV = {inv_ts} /* {inv_ts_d:?} */;
static const double KC = {kc} /* {kc_d:?} */;
static const double ABORT = {abort} /* {abort_d:?} */;
static const double PEAK[5] = {{ {peaks} }};
static const double SINGLETON[9] = {{ {singletons} }};

{tables}
static const axis_law LAW[3] = {{
{laws}
}};

/* max (and min) as the simulator takes them: a NaN loses to a number. */
static double max_(double a, double b)
{{
    if (a != a) return b;
    if (b != b) return a;
    return a > b ? a : b;
}}

{min_fn}
static double frac_update(const frac_op *op, {name}_op_state *st, double x)
{{
    double v = x;
    int i;
    if (op->int_order > 0) {{
        for (i = 0; i < op->int_order; i++) {{
            /* x_{{-1}} = x_0: no derivative kick at the first sample. */
            double prev = st->started ? st->stage_in[i] : v;
            st->stage_in[i] = v;
            v = (v - prev) * TS_INV;
        }}
    }} else if (op->int_order < 0) {{
        for (i = 0; i < -op->int_order; i++) {{
            double y = st->stage_out[i] + 0.5 * TS * (v + st->stage_in[i]);
            st->stage_in[i] = v;
            st->stage_out[i] = y;
            v = y;
        }}
    }}
    st->started = 1;
    if (op->form == 1) {{
        double y = op->direct * v;
        for (i = 0; i < op->n; i++) {{
            y += st->s[i];
            st->s[i] = op->pole[i] * st->s[i] + op->weight[i] * v;
        }}
        v = y;
    }} else if (op->form == 2) {{
        v *= op->gain;
        for (i = 0; i < op->n; i++) {{
            double y = op->b0[i] * v + st->s[i];
            st->s[i] = op->b1[i] * v - op->a1[i] * y;
            v = y;
        }}
    }}
    return v;
}}

static double sat1(double x)
{{
    if (x < -1.0) x = -1.0;
    if (x > 1.0) x = 1.0;
    return x;
}}

/* The 5 x 5 rule base: sets NB..PB peaked at PEAK with half-width 0.5, rule
 * (i, j) fires output singleton i + j, centre-average defuzzification. */
static double flc(double e, double de)
{{
    double mu[9] = {{ 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0 }};
    double num = 0.0, den = 0.0;
    int i, j, k;
    e = sat1(e);
    de = sat1(de);
    for (i = 0; i < 5; i++) {{
        double a = max_(1.0 - fabs(e - PEAK[i]) / 0.5, 0.0);
        for (j = 0; j < 5; j++) {{
            double b = max_(1.0 - fabs(de - PEAK[j]) / 0.5, 0.0);
            double w = {and};
            mu[i + j] = {agg};
        }}
    }}
    for (k = 0; k < 9; k++) {{
        num += SINGLETON[k] * mu[k];
        den += mu[k];
    }}
    return num / den;
}}

static double axis_update(const axis_law *a, {name}_axis_state *st, double e)
{{
    double de = frac_update(&a->d_mu, &st->d_mu, e);
    double en = a->ke_n * e;
    double den = a->kde_n * de;
    double c, ii;
    if (a->fuzzy) {{
        c = flc(en, den);
        ii = c;
    }} else {{
        c = en + den;
        ii = a->ki_n * e;
    }}
    /* Anti-windup (back-calculation): the last excess into the integral. */
    double ci = a->aw != 0.0 ? ii + a->aw * st->excess : ii;
    double ic = frac_update(&a->i_lambda, &st->i_lambda, ci);
    double v = a->u_scale * (a->alpha * c + a->beta * ic);
    double u = v;
    /* A NaN passes unclamped, for the divergence rule to see. */
    if (u < -a->u_max) u = -a->u_max;
    if (u > a->u_max) u = a->u_max;
    st->excess = u - v;
    return u;
}}

void {name}_init({name}_state *st)
{{
    int a, k;
    for (a = 0; a < 3; a++) {{
        {name}_op_state *ops[2];
        int o;
        ops[0] = &st->axis[a].d_mu;
        ops[1] = &st->axis[a].i_lambda;
        for (o = 0; o < 2; o++) {{
            for (k = 0; k < 2; k++) {{
                ops[o]->stage_in[k] = 0.0;
                ops[o]->stage_out[k] = 0.0;
            }}
            for (k = 0; k < {up}_MAX_SECTIONS; k++) ops[o]->s[k] = 0.0;
            ops[o]->started = 0;
        }}
        st->axis[a].excess = 0.0;
    }}
}}

int {name}_step({name}_state *st, double rx, double ry, double x, double ym, double ys,
{pad}double u[3])
{{
    const double ex = rx - x;
    const double em = ry - ym;
    const double es = ry - ys;
    const double esync = ym - ys;
    double in_m, in_s;
    (void)KC;
    {inputs}
    u[0] = axis_update(&LAW[0], &st->axis[0], ex);
    u[1] = axis_update(&LAW[1], &st->axis[1], in_m);
    u[2] = axis_update(&LAW[2], &st->axis[2], in_s);
    return !(fabs(ex) <= ABORT && fabs(em) <= ABORT && fabs(es) <= ABORT
             && fabs(esync) <= ABORT && isfinite(u[0]) && isfinite(u[1])
             && isfinite(u[2]));
}}
"#,
        version = env!("CARGO_PKG_VERSION"),
        title = law_text(cand_law(cand)).0,
        equations = law_text(cand_law(cand)).1,
        sync = label(&cfg.sync),
        ts = c_double(cfg.ts),
        ts_d = cfg.ts,
        inv_ts = c_double(1.0 / cfg.ts),
        inv_ts_d = 1.0 / cfg.ts,
        kc = c_double(cand.kc),
        kc_d = cand.kc,
        abort = c_double(cfg.abort_error),
        abort_d = cfg.abort_error,
        peaks = peaks.join(", "),
        singletons = singletons.join(", "),
        laws = laws.join(",\n"),
        up = name.to_ascii_uppercase(),
        pad = " ".repeat(name.len() + 9),
    )
}

fn replay(name: &str) -> String {
    format!(
        r#"/* {name}_replay.c: replay recorded samples through the exported controller.
 *
 *   cc -std=c99 -O2 -ffp-contract=off {name}.c {name}_replay.c -lm -o replay
 *   ./replay < samples.csv > voltages.csv
 *
 * Input: one line per sample, rx,ry,x,ym,ys (um; any of strtod's number
 * forms: decimal, hexadecimal, nan); a first line that is not five numbers
 * (a header) is skipped. Output: a header, then ux,uym,uys,fault per sample,
 * the voltages with 17 significant digits (they read back exactly). The
 * controller starts from a zeroed state at the first sample. */
#include <stdio.h>
#include <stdlib.h>

#include "{name}.h"

int main(void)
{{
    char line[4096];
    long n = 0;
    {name}_state st;
    {name}_init(&st);
    printf("ux,uym,uys,fault\n");
    while (fgets(line, sizeof line, stdin)) {{
        double v[5], u[3];
        char *p = line, *end;
        int k, fault;
        for (k = 0; k < 5; k++) {{
            v[k] = strtod(p, &end);
            if (end == p) break;
            p = end;
            while (*p == ',' || *p == ' ' || *p == '\t') p++;
        }}
        n++;
        if (k < 5) {{
            if (n == 1) continue;
            fprintf(stderr, "line %ld: need five numbers rx,ry,x,ym,ys\n", n);
            return 2;
        }}
        fault = {name}_step(&st, v[0], v[1], v[2], v[3], v[4], u);
        printf("%.17g,%.17g,%.17g,%d\n", u[0], u[1], u[2], fault);
    }}
    return 0;
}}
"#
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hexadecimal_constants_are_exact() {
        // Closed forms: the significand's 52 bits in 13 hex digits.
        assert_eq!(c_double(1.0), "0x1.0000000000000p+0");
        assert_eq!(c_double(0.5), "0x1.0000000000000p-1");
        assert_eq!(c_double(-3.0), "-0x1.8000000000000p+1");
        assert_eq!(c_double(0.1), "0x1.999999999999ap-4");
        assert_eq!(c_double(0.0), "0x0.0000000000000p-1022");
        assert_eq!(c_double(-0.0), "-0x0.0000000000000p-1022");
        assert_eq!(c_double(f64::from_bits(1)), "0x0.0000000000001p-1022");
        assert_eq!(c_double(f64::MAX), "0x1.fffffffffffffp+1023");
    }

    #[test]
    fn names_must_be_c_identifiers() {
        for good in ["gantry_fofpid", "_x", "A1"] {
            assert!(check_name(good).is_ok(), "{good}");
        }
        for bad in ["", "1abc", "a-b", "a b", "é", &"a".repeat(65)] {
            let e = check_name(bad).unwrap_err();
            assert_eq!(e.field, "name", "{bad}");
        }
    }

    #[test]
    fn the_description_holds_the_operators_as_built() {
        let cfg = Config::default();
        let sim = Simulator::new(&cfg).unwrap();
        let p = crate::presets::paper("paper:GWO").unwrap();
        let ex = export(&sim, &p, "ctl").unwrap();
        let doc: Value = serde_json::from_str(&ex.json).unwrap();
        let cand = sim.candidate(&p).unwrap();
        for (f, axis) in fofpids(&cand)
            .iter()
            .zip(&doc["axes"].as_array().unwrap()[..])
        {
            let par = f.d_mu.parallel.as_ref().unwrap();
            assert_eq!(axis["d_mu"]["form"], "parallel");
            let poles: Vec<f64> = serde_json::from_value(axis["d_mu"]["pole"].clone()).unwrap();
            assert_eq!(poles, par.pole);
            assert_eq!(axis["ke_n"].as_f64().unwrap(), f.ke_n);
        }
        assert!(ex.header.contains("int ctl_step(ctl_state *st"));
        assert!(ex.source.contains("#include \"ctl.h\""));
        assert!(ex.replay.contains("ctl_step(&st, v[0]"));
    }
}
