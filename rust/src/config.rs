//! The one configuration schema (specification §12), shared by Rust, TOML files
//! and the Python `SimConfig`. A partial document fills the rest with
//! defaults; an unknown key is an error naming its path.

use crate::contours::Variant;
use crate::controller::AntiWindup;
use crate::error::{check_positive, Error, ErrorKind, Result};
use crate::fractional::{IntegralMode, OustaloupConfig};
use crate::fuzzy::FuzzyConfig;
use crate::objective::Objective;
use crate::plant::{PlantConfig, RealisationChoice};
use crate::realism::Realism;
use crate::trajectory::TimeLaw;
use serde::{Deserialize, Serialize};

pub use crate::controller::Law;
pub use crate::sync::Sync;

/// Per-axis normalisation of the FOFPID (specification §6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct AxisScale {
    /// Error normalisation (um): `E = sat(Ke e / e_scale)`.
    pub e_scale: f64,
    /// Derivative normalisation (um/s^mu): `dE = sat(Kde D^mu e / de_scale)`.
    pub de_scale: f64,
    /// Output scale (V).
    pub u_scale: f64,
}

impl AxisScale {
    /// From `[e_scale, de_scale, u_scale]`.
    pub fn from_array(a: [f64; 3]) -> AxisScale {
        AxisScale {
            e_scale: a[0],
            de_scale: a[1],
            u_scale: a[2],
        }
    }

    pub const X: AxisScale = AxisScale {
        e_scale: 200.0,
        de_scale: 6000.0,
        u_scale: 10.0,
    };
    pub const Y: AxisScale = AxisScale {
        e_scale: 1300.0,
        de_scale: 130_000.0,
        u_scale: 10.0,
    };
}

/// The optimiser's box for the scales when `tune_scales` is set, in
/// decades (log10 of the scale), the same for every axis.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScaleBounds {
    /// log10 of `e_scale` (um): default [0, 5], 1 um to 10 cm.
    pub e_scale: [f64; 2],
    /// log10 of `de_scale` (um/s^mu): default [1, 8].
    pub de_scale: [f64; 2],
    /// log10 of `u_scale` (V): default [-1, 3].
    pub u_scale: [f64; 2],
}

impl Default for ScaleBounds {
    fn default() -> Self {
        ScaleBounds {
            e_scale: [0.0, 5.0],
            de_scale: [1.0, 8.0],
            u_scale: [-1.0, 3.0],
        }
    }
}

/// Largest |log10| of a tuned scale: 10^x stays a normal positive number
/// far from overflow.
pub const MAX_LOG_SCALE: f64 = 12.0;

impl ScaleBounds {
    /// `[e_scale, de_scale, u_scale]` bounds, in the vector's order.
    pub fn per_axis(&self) -> [[f64; 2]; 3] {
        [self.e_scale, self.de_scale, self.u_scale]
    }

    fn validate(&self) -> Result<()> {
        for (name, [lo, hi]) in SCALE_NAMES.iter().zip(self.per_axis()) {
            let ok = lo.is_finite()
                && hi.is_finite()
                && lo < hi
                && lo >= -MAX_LOG_SCALE
                && hi <= MAX_LOG_SCALE;
            if !ok {
                return Err(Error::config(
                    format!("scale_bounds.{name}"),
                    format!(
                        "must be [lower, upper] in decades with -{MAX_LOG_SCALE} <= lower < \
                         upper <= {MAX_LOG_SCALE}, got [{lo}, {hi}]"
                    ),
                ));
            }
        }
        Ok(())
    }
}

/// The scales of one axis, in vector order.
pub const SCALE_NAMES: [&str; 3] = ["e_scale", "de_scale", "u_scale"];

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct AxisScaleRaw {
    e_scale: Option<f64>,
    de_scale: Option<f64>,
    u_scale: Option<f64>,
}

impl AxisScaleRaw {
    fn fill(self, d: AxisScale) -> AxisScale {
        AxisScale {
            e_scale: self.e_scale.unwrap_or(d.e_scale),
            de_scale: self.de_scale.unwrap_or(d.de_scale),
            u_scale: self.u_scale.unwrap_or(d.u_scale),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(from = "AxesRaw")]
pub struct Axes {
    pub x: AxisScale,
    pub ym: AxisScale,
    pub ys: AxisScale,
}

impl Default for Axes {
    fn default() -> Self {
        Axes {
            x: AxisScale::X,
            ym: AxisScale::Y,
            ys: AxisScale::Y,
        }
    }
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct AxesRaw {
    #[serde(default)]
    x: AxisScaleRaw,
    #[serde(default)]
    ym: AxisScaleRaw,
    #[serde(default)]
    ys: AxisScaleRaw,
}

impl From<AxesRaw> for Axes {
    fn from(r: AxesRaw) -> Self {
        Axes {
            x: r.x.fill(AxisScale::X),
            ym: r.ym.fill(AxisScale::Y),
            ys: r.ys.fill(AxisScale::Y),
        }
    }
}

/// Every simulation setting, with the specification's defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Controller sampling period (s).
    pub ts: f64,
    /// Horizon per contour (s) for the time-based laws.
    pub duration: f64,
    pub time_law: TimeLaw,
    /// Feed rate for `constant-feed` (um/s).
    pub feed: f64,
    /// Ramp time at both ends for `constant-feed` (s).
    pub ramp: f64,
    /// Control saturation (V).
    pub u_max: f64,
    /// Tracking error beyond which a run counts as diverged (um).
    pub abort_error: f64,
    pub sync: Sync,
    /// The axis controllers' law (every axis runs the same one).
    pub controller: Law,
    /// Cross-coupling gain for `cross-coupled`.
    pub kc: f64,
    /// Tune `kc` as a 19th parameter.
    pub tune_kc: bool,
    pub kc_bounds: [f64; 2],
    /// Tune the nine scales (`axes`), in log10 over `scale_bounds`, as
    /// parameters after the gains (and `kc`).
    pub tune_scales: bool,
    pub scale_bounds: ScaleBounds,
    pub integral_mode: IntegralMode,
    pub contour_variant: Variant,
    /// How the plant's models are realised (the same transfer functions, the
    /// same exact discretisation; rounding differs).
    pub plant_realisation: RealisationChoice,
    pub oustaloup: OustaloupConfig,
    pub fuzzy: FuzzyConfig,
    pub axes: Axes,
    pub plant: PlantConfig,
    /// What the fitness minimises per contour (the paper's ITAE by default).
    pub objective: Objective,
    /// Encoder, noise, delay, DAC and disturbances; all off by default.
    pub realism: Realism,
    /// Anti-windup of the controllers' integral paths; off by default.
    pub anti_windup: AntiWindup,
    /// The plants the fitness combines (robust tuning); off by default.
    pub plant_set: crate::plantset::PlantSetConfig,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            ts: 1e-3,
            duration: 10.0,
            time_law: TimeLaw::MinJerkArc,
            feed: 20_000.0,
            ramp: 0.5,
            u_max: 10.0,
            abort_error: 225_000.0,
            sync: Sync::Parallel,
            controller: Law::Fofpid,
            kc: -5.0,
            tune_kc: false,
            kc_bounds: [-10.0, 10.0],
            tune_scales: false,
            scale_bounds: ScaleBounds::default(),
            integral_mode: IntegralMode::Paper,
            contour_variant: Variant::Corrected,
            plant_realisation: RealisationChoice::Modal,
            oustaloup: OustaloupConfig::default(),
            fuzzy: FuzzyConfig::default(),
            axes: Axes::default(),
            plant: PlantConfig::default(),
            objective: Objective::default(),
            realism: Realism::default(),
            anti_windup: AntiWindup::default(),
            plant_set: Default::default(),
        }
    }
}

/// Longest horizon accepted (samples), so a typo cannot exhaust memory.
pub const MAX_SAMPLES: f64 = 1e7;

impl Config {
    pub fn validate(&self) -> Result<()> {
        let c = ErrorKind::Config;
        check_positive(c, "ts", self.ts)?;
        check_positive(c, "duration", self.duration)?;
        check_positive(c, "feed", self.feed)?;
        if !self.ramp.is_finite() || self.ramp < 0.0 {
            return Err(Error::config(
                "ramp",
                format!("must be finite and >= 0, got {:?}", self.ramp),
            ));
        }
        check_positive(c, "u_max", self.u_max)?;
        check_positive(c, "abort_error", self.abort_error)?;
        if self.duration / self.ts > MAX_SAMPLES {
            return Err(Error::config(
                "duration",
                format!(
                    "duration / ts = {:.3e} samples exceeds the limit {MAX_SAMPLES:.0e}",
                    self.duration / self.ts
                ),
            ));
        }
        if !self.kc.is_finite() {
            return Err(Error::config(
                "kc",
                format!("must be finite, got {:?}", self.kc),
            ));
        }
        let [lo, hi] = self.kc_bounds;
        if !lo.is_finite() || !hi.is_finite() || lo >= hi {
            return Err(Error::config(
                "kc_bounds",
                format!("must be finite with lower < upper, got [{lo}, {hi}]"),
            ));
        }
        self.oustaloup.validate(self.ts)?;
        self.scale_bounds.validate()?;
        for (name, a) in [
            ("x", &self.axes.x),
            ("ym", &self.axes.ym),
            ("ys", &self.axes.ys),
        ] {
            check_positive(c, &format!("axes.{name}.e_scale"), a.e_scale)?;
            check_positive(c, &format!("axes.{name}.de_scale"), a.de_scale)?;
            check_positive(c, &format!("axes.{name}.u_scale"), a.u_scale)?;
        }
        self.plant.validate()?;
        self.objective.validate()?;
        self.realism.validate()?;
        self.anti_windup.validate(self.ts)?;
        self.plant_set.validate()?;
        Ok(())
    }

    /// Number of tuned parameters (18, one more with `tune_kc`, nine more
    /// with `tune_scales`).
    pub fn dim(&self) -> usize {
        crate::controller::Layout::of(self).dim()
    }

    pub fn from_toml(text: &str) -> Result<Config> {
        Self::from_toml_table(parse_toml(text)?)
    }

    /// From an already parsed TOML table (validated). A top-level `preset`
    /// (`"spec"` or `"paper"`, [`crate::presets::conventions`]) is the base
    /// the table's other keys override; without one the base is the
    /// defaults.
    pub fn from_toml_table(mut table: toml::Table) -> Result<Config> {
        if let Some(p) = table.remove("preset") {
            let name = p.as_str().ok_or_else(|| {
                Error::config("preset", format!("expected a name (a string), got {p}"))
            })?;
            let base = crate::presets::conventions(name)?;
            let mut merged: toml::Table = toml::from_str(&base.to_toml())
                .map_err(|e| Error::config("preset", e.to_string()))?;
            merge_tables(&mut merged, table);
            table = merged;
        }
        let cfg: Config = serde_path_to_error::deserialize(toml::Value::Table(table))
            .map_err(|e| serde_error(e.path().to_string(), e.inner().to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# could not serialise config: {e}\n"))
    }

    pub fn from_json(text: &str) -> Result<Config> {
        let mut de = serde_json::Deserializer::from_str(text);
        let cfg: Config = serde_path_to_error::deserialize(&mut de)
            .map_err(|e| serde_error(e.path().to_string(), e.inner().to_string()))?;
        cfg.validate()?;
        Ok(cfg)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// `over` laid over `base`: tables merge key by key, anything else replaces.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Parse TOML text into a table; a syntax error names the key of its line
/// (or the line, where it has no key) and the line number.
pub fn parse_toml(text: &str) -> Result<toml::Table> {
    text.parse().map_err(|e: toml::de::Error| {
        let (field, at) = match e.span() {
            Some(s) => {
                let start = s.start.min(text.len());
                let n = text[..start].matches('\n').count() + 1;
                let line = text.lines().nth(n - 1).unwrap_or("");
                let key = line
                    .split_once('=')
                    .map(|(k, _)| k.trim().trim_matches('"').to_string())
                    .filter(|k| !k.is_empty() && !k.starts_with('['));
                (
                    key.unwrap_or_else(|| format!("line {n}")),
                    format!(" on line {n}"),
                )
            }
            None => ("toml".to_string(), String::new()),
        };
        Error::config(field, format!("invalid TOML{at}: {}", e.message().trim()))
    })
}

/// One of the config's named choices (a contour variant, a t-norm, a
/// realisation, ...) from its name as a run file spells it, or a config
/// error naming `field`, the valid names and the nearest one: the one
/// parser of every such name, from a run file or from Python.
pub fn parse_name<T: serde::de::DeserializeOwned>(field: &str, name: &str) -> Result<T> {
    serde_json::from_value(serde_json::Value::String(name.to_string()))
        .map_err(|e| serde_error(field.to_string(), e.to_string()))
}

/// Map a serde error at `path` to a config error; for an unknown key, name
/// the nearest valid one.
pub(crate) fn serde_error(path: String, msg: String) -> Error {
    let path = if path == "." { String::new() } else { path };
    let msg = without_position(msg.trim()).to_string();
    let msg = match suggest(&msg) {
        Some(s) => format!("{msg} (did you mean `{s}`?)"),
        None => msg,
    };
    Error::config(path, msg)
}

/// A parser's message without its position in the text (" at line 1
/// column 7" from JSON, a trailing "in `key`" from TOML): the texts parsed
/// here are made by the bindings, and the field is named already.
fn without_position(msg: &str) -> &str {
    let msg = match msg.rfind(" at line ") {
        Some(i)
            if msg[i + 9..]
                .split(" column ")
                .all(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit())) =>
        {
            &msg[..i]
        }
        _ => msg,
    };
    match msg.rfind("\nin `") {
        Some(i) if msg.ends_with('`') => msg[..i].trim_end(),
        _ => msg,
    }
}

/// For serde's "unknown field `x`, expected one of `a`, `b`" (or "expected
/// `a` or `b`"), the valid name nearest to `x` by edit distance.
fn suggest(msg: &str) -> Option<String> {
    if !msg.starts_with("unknown field") && !msg.starts_with("unknown variant") {
        return None;
    }
    let names: Vec<&str> = msg.split('`').skip(1).step_by(2).collect();
    let (bad, valid) = names.split_first()?;
    valid
        .iter()
        .map(|v| (edit_distance(bad, v), *v))
        .min()
        .filter(|(d, v)| *d <= v.len().max(bad.len()) / 2 + 1)
        .map(|(_, v)| v.to_string())
}

fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for i in 1..=a.len() {
        let mut cur = vec![i; b.len() + 1];
        for j in 1..=b.len() {
            let sub = prev[j - 1] + usize::from(a[i - 1] != b[j - 1]);
            cur[j] = sub.min(prev[j] + 1).min(cur[j - 1] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parser_positions_are_not_part_of_messages() {
        assert_eq!(
            without_position("expected usize at line 1 column 18"),
            "expected usize"
        );
        assert_eq!(
            without_position("invalid type: string \"a\", expected f64\nin `ts`"),
            "invalid type: string \"a\", expected f64"
        );
        // Text that only looks like a position is kept.
        assert_eq!(
            without_position("stops at line 3 of the table"),
            "stops at line 3 of the table"
        );
        let e = Config::from_json(r#"{"ts": "a"}"#).unwrap_err();
        assert_eq!(e.field, "ts");
        assert!(!e.message.contains("line"), "{e}");
        let e = crate::optim::Settings::from_json("pso", r#"{"population": 2.5}"#).unwrap_err();
        assert_eq!(e.field, "pso.population");
        assert!(!e.message.contains("column"), "{e}");
    }

    #[test]
    fn partial_toml_fills_defaults() {
        let c = Config::from_toml("ts = 5e-4\n[axes.ym]\ne_scale = 900.0\n").unwrap();
        assert_eq!(c.ts, 5e-4);
        assert_eq!(c.axes.ym.e_scale, 900.0);
        assert_eq!(c.axes.ym.de_scale, 130_000.0);
        assert_eq!(c.axes.x, AxisScale::X);
    }

    #[test]
    fn round_trip() {
        let c = Config::default();
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
        assert_eq!(Config::from_json(&c.to_json()).unwrap(), c);
    }

    #[test]
    fn unknown_key_named() {
        let e = Config::from_toml("[oustaloup]\nwhh = 3.0\n").unwrap_err();
        assert!(e.to_string().contains("whh"), "{e}");
        assert!(e.field.contains("oustaloup"), "{e:?}");
        let e = Config::from_toml("[axes.x]\nscale = 3.0\n").unwrap_err();
        assert!(e.to_string().contains("scale"), "{e}");
    }

    #[test]
    fn unknown_key_suggests_nearest() {
        let e = Config::from_toml("tss = 1e-3\n").unwrap_err();
        assert!(e.to_string().contains("did you mean `ts`?"), "{e}");
        let e = Config::from_toml("[oustaloup]\nmethd = \"zoh\"\n").unwrap_err();
        assert!(e.to_string().contains("did you mean `method`?"), "{e}");
        let e = Config::from_toml("sync = \"paralel\"\n").unwrap_err();
        assert!(e.to_string().contains("did you mean `parallel`?"), "{e}");
        let t: crate::fuzzy::TNorm = parse_name("fuzzy.t_norm", "product").unwrap();
        assert_eq!(t, crate::fuzzy::TNorm::Product);
        let e = parse_name::<crate::fuzzy::TNorm>("fuzzy.t_norm", "prodcut").unwrap_err();
        assert_eq!(e.field, "fuzzy.t_norm");
        assert!(
            e.to_string().contains("`min`, `product`")
                || e.to_string().contains("`min` or `product`"),
            "{e}"
        );
        assert!(e.to_string().contains("did you mean `product`?"), "{e}");
    }

    #[test]
    fn nyquist_rejected() {
        let e = Config::from_toml("ts = 0.1\n").unwrap_err();
        assert_eq!(e.field, "oustaloup.wh");
    }
}
