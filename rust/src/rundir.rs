//! Tuning runs on disk: the run file (the simulation config plus an
//! `[optimizer]` table) and the run directory the `gantry-tune` binary
//! writes (config.toml, history.csv, best.json, trace_<contour>.csv,
//! checkpoint.json).
//!
//! Every file is written atomically (temporary file, fsync, rename), so an
//! interrupted or killed process leaves the previous version intact.

use crate::config::{parse_toml, serde_error, Config};
use crate::contours::CONTOUR_NAMES;
use crate::controller::{Law, Layout, Params};
use crate::error::{Error, Result};
use crate::metrics::Metrics;
use crate::optim::nonfinite::F;
use crate::optim::{
    build, execute, Bounds, Budget, Flow, Observer, Outcome, Problem, Record, Run, Scores, Settings,
};
use crate::sim::{Trace, TRACE_COLUMNS};
use crate::tuning::GantryProblem;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The default run file with every field commented (unit and source):
/// `gantry-tune config --print-default`.
pub const DEFAULT_RUN_FILE: &str = include_str!("default_run.toml");

/// The largest seed: a run file's integers are TOML's (64-bit signed), and
/// a seed the file cannot hold would make its run impossible to resume.
/// Python's `tune` and `optimize` take the same range.
pub const MAX_SEED: u64 = i64::MAX as u64;

/// The `[optimizer]` table of a run file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimizerSection {
    /// pso | iwo | gwo | bbo | de | cmaes
    pub algorithm: String,
    pub seed: u64,
    /// Update steps after the initial population (neither this nor
    /// `max_evaluations` given: the paper's 200; only `max_evaluations`
    /// given: the run and its schedules end at the budget).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iterations: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_evaluations: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target: Option<f64>,
    /// Seconds.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub time_limit: Option<f64>,
    pub contours: Vec<String>,
    /// Write checkpoint.json every this many iterations (0: only on exit
    /// and on SIGINT/SIGTERM).
    pub checkpoint_every: usize,
    /// The algorithm's own settings by name (defaults: the paper's).
    pub settings: toml::Table,
    /// Stop an evaluation as soon as its fitness can no longer change the
    /// search (PSO, GWO, DE and IWO; exact: the same results).
    pub early_abandoning: bool,
}

impl Default for OptimizerSection {
    fn default() -> Self {
        OptimizerSection {
            algorithm: "gwo".into(),
            seed: 0,
            iterations: None,
            max_evaluations: None,
            target: None,
            time_limit: None,
            contours: CONTOUR_NAMES.iter().map(|s| s.to_string()).collect(),
            checkpoint_every: 10,
            settings: toml::Table::new(),
            early_abandoning: true,
        }
    }
}

/// A whole run file, resolved and validated.
#[derive(Debug, Clone, PartialEq)]
pub struct RunConfig {
    pub sim: Config,
    pub optimizer: OptimizerSection,
    pub settings: Settings,
    /// The optimizer section's budget, validated.
    budget: Budget,
}

impl RunConfig {
    pub fn from_toml(text: &str) -> Result<RunConfig> {
        let mut table = parse_toml(text)?;
        let opt = match table.remove("optimizer") {
            None => OptimizerSection::default(),
            Some(v) => serde_path_to_error::deserialize(v).map_err(|e| {
                serde_error(format!("optimizer.{}", e.path()), e.inner().to_string())
            })?,
        };
        let sim = Config::from_toml_table(table)?;
        Self::resolve(sim, opt)
    }

    /// Validate the optimizer section and resolve its settings.
    pub fn resolve(sim: Config, mut optimizer: OptimizerSection) -> Result<RunConfig> {
        let json = serde_json::to_string(&optimizer.settings)
            .map_err(|e| Error::config("optimizer.settings", e.to_string()))?;
        let settings = Settings::from_json(&optimizer.algorithm, &json).map_err(|e| {
            let field = if e.field == "algorithm" {
                "optimizer.algorithm".to_string()
            } else {
                format!("optimizer.settings.{}", e.field)
            };
            Error::config(field, e.message)
        })?;
        optimizer.algorithm = settings.algorithm().name().to_string();
        optimizer.settings = serde_json::from_str(&settings.to_json())
            .map_err(|e| Error::config("optimizer.settings", e.to_string()))?;
        if optimizer.seed > MAX_SEED {
            return Err(Error::config(
                "optimizer.seed",
                format!(
                    "{} is above {MAX_SEED}, the largest seed a run file holds \
                     (TOML integers are 64-bit signed)",
                    optimizer.seed
                ),
            ));
        }
        if optimizer.contours.is_empty() {
            return Err(Error::config(
                "optimizer.contours",
                "need at least one contour",
            ));
        }
        for (i, c) in optimizer.contours.iter().enumerate() {
            if optimizer.contours[..i].contains(c) {
                return Err(Error::config(
                    "optimizer.contours",
                    format!("{c:?} is listed twice; each contour counts once"),
                ));
            }
            if !CONTOUR_NAMES.contains(&c.as_str()) {
                return Err(Error::config(
                    "optimizer.contours",
                    format!("unknown contour {c:?}; valid: {}", CONTOUR_NAMES.join(", ")),
                ));
            }
        }
        let budget = Budget::new(
            optimizer.iterations,
            optimizer.max_evaluations,
            optimizer.target,
            optimizer.time_limit,
            "optimizer.",
        )?;
        optimizer.iterations = budget.iterations;
        Ok(RunConfig {
            sim,
            budget,
            optimizer,
            settings,
        })
    }

    /// The resolved run file (every field written out).
    /// The run file. [`RunConfig::resolve`] admits only what TOML can hold;
    /// a table that still cannot be written is an error, never left out.
    pub fn to_toml(&self) -> Result<String> {
        let fail =
            |what: &str, e: String| Error::config(what, format!("cannot be written as TOML: {e}"));
        let mut t = match toml::Value::try_from(&self.sim) {
            Ok(toml::Value::Table(t)) => t,
            Ok(other) => return Err(fail("config", format!("not a table: {other}"))),
            Err(e) => return Err(fail("config", e.to_string())),
        };
        let opt =
            toml::Value::try_from(&self.optimizer).map_err(|e| fail("optimizer", e.to_string()))?;
        t.insert("optimizer".into(), opt);
        toml::to_string(&t).map_err(|e| fail("config", e.to_string()))
    }

    pub fn budget(&self) -> Budget {
        self.budget.clone()
    }

    pub fn problem(&self) -> Result<GantryProblem> {
        let names: Vec<&str> = self.optimizer.contours.iter().map(|s| s.as_str()).collect();
        GantryProblem::named(&self.sim, &names)
    }

    /// A fresh run (not started).
    pub fn new_run(&self, problem: &GantryProblem) -> Result<Run> {
        let b = Bounds::new(problem.lower().to_vec(), problem.upper().to_vec())?;
        let opt = build(
            &self.settings,
            b,
            self.budget.horizon(),
            self.optimizer.seed,
            None,
        )?;
        let mut run = Run::new(opt, problem.dim(), self.budget());
        run.set_early_abandoning(self.optimizer.early_abandoning);
        Ok(run)
    }
}

pub fn read_text(path: &Path, field: &str) -> Result<String> {
    crate::input::read_text(path, field)
}

/// Write `data` to `path` atomically: a temporary file in the same
/// directory, fsync, rename over the target, fsync the directory.
/// On failure (a full disk, say) the temporary file is removed and the
/// target is as it was. The file's mode is the process's default (0644
/// under the usual umask), on every path that writes through here.
pub fn write_atomic(path: &Path, data: &[u8]) -> std::io::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path.file_name().and_then(|n| n.to_str()).unwrap_or("file");
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let written = (|| {
        let mut f = fs::File::create(&tmp)?;
        f.write_all(data)?;
        f.sync_all()?;
        fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        let _ = fs::remove_file(&tmp);
        return Err(e);
    }
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The plant models a run file holds as `[plant.<model>]` tables.
pub const PLANT_MODELS: [&str; 5] = ["x", "mm", "ms", "ss", "sm"];

/// Whether the TOML line `line` is the table header `[name]` (spaces inside
/// the brackets and a trailing comment allowed, as TOML allows them).
fn is_header(line: &str, name: &str) -> bool {
    let code = line.split('#').next().unwrap_or("");
    let bare: String = code.chars().filter(|c| !c.is_whitespace()).collect();
    bare.len() == name.len() + 2
        && bare.starts_with('[')
        && !bare.starts_with("[[")
        && bare.ends_with(']')
        && &bare[1..bare.len() - 1] == name
}

/// `text` with the TOML table `[name]` replaced by `table`, whose first
/// line is its header (the body up to the next table header; blank lines
/// and comments just before that header stay with it, and so does the old
/// header line with its comment), or with `table` appended when there is
/// none. Every other
/// line, comments included, is kept as it was.
pub fn with_table(text: &str, name: &str, table: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let Some(start) = lines.iter().position(|l| is_header(l, name)) else {
        let sep = if text.is_empty() || text.ends_with("\n\n") {
            ""
        } else if text.ends_with('\n') {
            "\n"
        } else {
            "\n\n"
        };
        return format!("{text}{sep}{table}");
    };
    let mut end = lines[start + 1..]
        .iter()
        .position(|l| l.trim_start().starts_with('['))
        .map_or(lines.len(), |i| start + 1 + i);
    while end > start + 1 && {
        let l = lines[end - 1].trim();
        l.is_empty() || l.starts_with('#')
    } {
        end -= 1;
    }
    let mut out = String::new();
    // The header line as it was (its comment kept), then the new body.
    for l in &lines[..=start] {
        out.push_str(l);
        out.push('\n');
    }
    out.push_str(table.split_once('\n').map_or("", |(_, body)| body));
    for l in &lines[end.min(lines.len())..] {
        out.push_str(l);
        out.push('\n');
    }
    out
}

/// Put `[plant.<model>]` with `num` and `den` into the run file at `path`
/// (created when missing): the table replaced if the file has one, appended
/// otherwise, every other line and comment kept. The result must still be
/// a valid run file, or nothing is written; the write is atomic. Both
/// command lines' `identify --out` and Python reach this one function.
pub fn set_plant_table(path: &Path, model: &str, num: &[f64], den: &[f64]) -> Result<()> {
    if !PLANT_MODELS.contains(&model) {
        return Err(Error::config(
            "model",
            format!("must be one of {}, got {model:?}", PLANT_MODELS.join(", ")),
        ));
    }
    let table = format!("[plant.{model}]\nnum = {num:?}\nden = {den:?}\n");
    let where_ = path.display().to_string();
    // A link is followed: its target is the run file, and stays one.
    let target = match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => fs::canonicalize(path).map_err(|e| {
            Error::config(
                where_.clone(),
                format!("a link to nothing that can be read ({e})"),
            )
        })?,
        _ => path.to_path_buf(),
    };
    let text = match fs::symlink_metadata(&target) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => table,
        _ => {
            let old = crate::input::read_text(&target, "run file")?;
            // A file that is no run file already is said to be so, with its
            // own line numbers (the merged text's misled).
            if let Err(e) = RunConfig::from_toml(&old) {
                return Err(Error::config(
                    where_,
                    format!("is not a valid run file ({e}); left unchanged"),
                ));
            }
            let merged = with_table(
                &old.replace("\r\n", "\n"),
                &format!("plant.{model}"),
                &table,
            );
            // A file written with CRLF keeps its line endings.
            if old.contains("\r\n") {
                merged.replace('\n', "\r\n")
            } else {
                merged
            }
        }
    };
    RunConfig::from_toml(&text).map_err(|e| {
        Error::config(
            where_.clone(),
            format!(
                "would not be a valid run file with [plant.{model}] in it ({e}); left unchanged"
            ),
        )
    })?;
    write_atomic(&target, text.as_bytes())
        .map_err(|e| Error::config(where_, format!("cannot write it: {e}")))
}

/// The files of a run directory.
pub struct RunDir {
    pub path: PathBuf,
}

pub const CHECKPOINT: &str = "checkpoint.json";

#[derive(Serialize, Deserialize)]
struct Checkpoint {
    format: u32,
    version: String,
    /// The resolved run file the run started from: a resume refuses a
    /// config.toml that has changed since.
    #[serde(default)]
    config: Option<String>,
    run: serde_json::Value,
}

/// The header every config.toml of ours starts with.
const CONFIG_HEADER: &str = "# Resolved configuration of this run (gantry_rs";

/// The first dotted key whose value differs between two TOML tables.
fn first_difference(a: &toml::Table, b: &toml::Table, prefix: &str) -> Option<String> {
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    for k in keys {
        let name = format!("{prefix}{k}");
        match (a.get(k), b.get(k)) {
            (Some(toml::Value::Table(x)), Some(toml::Value::Table(y))) => {
                if let Some(d) = first_difference(x, y, &format!("{name}.")) {
                    return Some(d);
                }
            }
            (x, y) if x != y => return Some(name),
            _ => {}
        }
    }
    None
}

impl RunDir {
    pub fn create(path: &Path) -> std::io::Result<RunDir> {
        fs::create_dir_all(path)?;
        Ok(RunDir {
            path: path.to_path_buf(),
        })
    }

    pub fn open(path: &Path) -> Result<RunDir> {
        if !path.join("config.toml").is_file() {
            return Err(Error::config(
                "dir",
                format!("{} is not a run directory (no config.toml)", path.display()),
            ));
        }
        Ok(RunDir {
            path: path.to_path_buf(),
        })
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    pub fn write_config(&self, rc: &RunConfig) -> std::io::Result<()> {
        let text = format!(
            "# Resolved configuration of this run (gantry_rs {}); the resume command reads it.\n{}",
            env!("CARGO_PKG_VERSION"),
            rc.to_toml().map_err(std::io::Error::other)?
        );
        write_atomic(&self.file("config.toml"), text.as_bytes())
    }

    pub fn read_config(&self) -> Result<RunConfig> {
        RunConfig::from_toml(&read_text(&self.file("config.toml"), "config.toml")?)
    }

    pub fn write_checkpoint(&self, run: &Run, config: &RunConfig) -> std::io::Result<()> {
        let cp = Checkpoint {
            format: 1,
            version: env!("CARGO_PKG_VERSION").to_string(),
            config: Some(config.to_toml().map_err(std::io::Error::other)?),
            run: serde_json::from_str(&run.to_json()).map_err(std::io::Error::other)?,
        };
        let text = serde_json::to_string(&cp).map_err(std::io::Error::other)?;
        write_atomic(&self.file(CHECKPOINT), text.as_bytes())
    }

    /// The run in checkpoint.json, which must have started from `config`
    /// (config.toml as it is now): an edited config.toml is refused, naming
    /// the first field that changed.
    pub fn read_checkpoint(&self, config: &RunConfig) -> Result<Run> {
        if !self.file(CHECKPOINT).exists() {
            let d = self.path.display();
            return Err(Error::config(
                CHECKPOINT,
                format!(
                    "{d} has none: the run stopped before its first checkpoint (every \
                     {} iterations), so there is nothing to continue; start it again with the \
                     tune command: tune --config {d}/config.toml --out {d}",
                    config.optimizer.checkpoint_every
                ),
            ));
        }
        let text = read_text(&self.file(CHECKPOINT), CHECKPOINT)?;
        let cp: Checkpoint = serde_json::from_str(&text).map_err(|e| {
            let why = crate::error::without_position(e);
            Error::config("checkpoint", format!("not a valid checkpoint: {why}"))
        })?;
        if cp.format != 1 {
            return Err(Error::config(
                "checkpoint",
                format!("unsupported format {}", cp.format),
            ));
        }
        if let Some(started) = &cp.config {
            let then: toml::Table = toml::from_str(started).map_err(|e| {
                Error::config(
                    "checkpoint.config",
                    format!("not the TOML a run writes: {}", e.message()),
                )
            })?;
            let now: toml::Table = toml::from_str(&config.to_toml()?)
                .map_err(|e| Error::config("config.toml", e.to_string()))?;
            if let Some(field) = first_difference(&then, &now, "") {
                return Err(Error::config(
                    "config.toml",
                    format!(
                        "{field} differs from the configuration checkpoint.json says the run \
                         started with; restore it, or start a new run in another directory"
                    ),
                ));
            }
        }
        // The state's algorithm is the run file's: a state of another
        // would otherwise be refused by the parser, with a character
        // position for a reason.
        let held = cp.run.get("opt").and_then(|o| o.get("algorithm"));
        let want = config.optimizer.algorithm.to_string();
        match held.and_then(|a| a.as_str()) {
            Some(a) if a == want => {}
            Some(a) => {
                return Err(Error::config(
                    "checkpoint.opt.algorithm",
                    format!("the state is {a}'s, and config.toml's algorithm is {want}"),
                ))
            }
            None => {
                let got = held.map_or_else(|| "nothing".to_string(), |v| v.to_string());
                return Err(Error::config(
                    "checkpoint.opt.algorithm",
                    format!("must be the name of an algorithm, got {got}"),
                ));
            }
        }
        Run::from_json(&cp.run.to_string())
    }

    /// history.csv, the best vector's entries under `names`.
    pub fn write_history(&self, run: &Run, names: &[String]) -> std::io::Result<()> {
        write_atomic(
            &self.file("history.csv"),
            history_csv(run, names).as_bytes(),
        )
    }

    pub fn write_trace(&self, contour: &str, tr: &Trace) -> std::io::Result<()> {
        write_atomic(
            &self.file(&format!("trace_{contour}.csv")),
            trace_csv(tr).as_bytes(),
        )
    }

    pub fn write_best(&self, best: &serde_json::Value) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(best).map_err(std::io::Error::other)?;
        write_atomic(&self.file("best.json"), text.as_bytes())
    }
}

/// Evaluates a batch (row-major) on the run's problem, within the
/// optimiser's limits when the run passes them ([`Problem::score`]).
pub type EvaluateOn<'a, E> =
    dyn FnMut(&GantryProblem, &[f64], Option<&[f64]>) -> std::result::Result<Scores, E> + 'a;

/// A tuning run on disk, ready to be driven: its directory, resolved run
/// file, problem and run. Both ways in (a new run, a resume) check what the
/// binary and the Python bindings both rely on.
pub struct DiskRun {
    pub dir: RunDir,
    pub config: RunConfig,
    pub problem: GantryProblem,
    pub run: Run,
    /// Held while the run is driven: one process writes a run directory.
    pub lock: RunLock,
}

/// An exclusive lock on a run directory (its `run.lock` file), released
/// when dropped or when the process ends, however it ends.
#[derive(Debug)]
pub struct RunLock {
    _file: fs::File,
}

/// The lock file of a run directory.
pub const LOCK: &str = "run.lock";

/// The lock file of the other output directories (a study's, a
/// calibration's, an export's).
pub const OUTPUT_LOCK: &str = ".gantry-rs.lock";

impl RunLock {
    /// Take the lock of `dir`, or say that another process holds it.
    pub fn take(dir: &RunDir) -> Result<RunLock> {
        RunLock::take_file(dir, LOCK, "out")
    }

    /// Take the lock file `name` in `dir` (created if missing; the
    /// directory must exist); a holder elsewhere is named in an error of
    /// `field`.
    pub fn take_file(dir: &RunDir, name: &str, field: &str) -> Result<RunLock> {
        let path = dir.file(name);
        let file = fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => Ok(RunLock { _file: file }),
            Err(fs::TryLockError::WouldBlock) => Err(Error::config(
                field,
                format!(
                    "{} is being written by another process; wait for it to end or \
                     choose another directory",
                    dir.path.display()
                ),
            )),
            Err(fs::TryLockError::Error(e)) => Err(Error::io(&path, e)),
        }
    }
}

/// Create the output directory `out` (and its parents) for the option
/// `field`: a link to nothing and a path that is a file are refused by
/// name (the system says only "File exists" of both).
pub fn make_out_dir(out: &Path, field: &str) -> Result<()> {
    check_out_dir(out, field)?;
    fs::create_dir_all(out).map_err(|e| Error::io(out, e))
}

/// What [`make_out_dir`] refuses, said before any work (nothing created).
pub fn check_out_dir(out: &Path, field: &str) -> Result<()> {
    if fs::symlink_metadata(out).is_ok() && !out.exists() {
        return Err(Error::config(
            field,
            format!(
                "{} is a link to nothing; remove it or choose another directory",
                out.display()
            ),
        ));
    }
    if out.exists() && !out.is_dir() {
        return Err(Error::config(
            field,
            format!("{} is a file, not a directory", out.display()),
        ));
    }
    Ok(())
}

impl DiskRun {
    /// Start a new run in `out` (created if needed): writes config.toml.
    /// Refuses a directory that already holds a run.
    pub fn create(config: RunConfig, out: &Path) -> Result<DiskRun> {
        make_out_dir(out, "out")?;
        if out.join(LOCK).is_file() {
            // A run being created holds its lock before it has a config:
            // name that writer rather than call its directory a stranger's.
            drop(RunLock::take(&RunDir {
                path: out.to_path_buf(),
            })?);
        }
        // A directory with files that are not a run of ours is a user's:
        // never write over it.
        let ours = crate::input::read_text(&out.join("config.toml"), "config.toml")
            .map(|t| t.starts_with(CONFIG_HEADER))
            .unwrap_or(false);
        let empty = fs::read_dir(out).map_or(true, |d| {
            d.flatten()
                .all(|e| e.file_name() == std::ffi::OsStr::new(LOCK))
        });
        if out.exists() && !ours && !empty {
            return Err(Error::config(
                "out",
                format!(
                    "{} is not empty and is not a run directory; choose a new or empty directory",
                    out.display()
                ),
            ));
        }
        let existed = out.exists();
        let dir = RunDir::create(out).map_err(|e| Error::io(out, e))?;
        let lock = RunLock::take(&dir)?;
        let made = DiskRun::create_in(config, dir, lock);
        if made.is_err() && !existed {
            // A run that could not start (a full disk, a bad config) leaves
            // no half-made directory behind.
            let _ = fs::remove_dir_all(out);
        }
        made
    }

    fn create_in(config: RunConfig, dir: RunDir, lock: RunLock) -> Result<DiskRun> {
        let out = dir.path.as_path();
        if out.join(CHECKPOINT).exists() {
            return Err(Error::config(
                "out",
                format!(
                    "{} already holds a run; continue it with the resume command \
                     (gantry-rs resume {}, or gantry_rs.resume in Python) or choose another \
                     directory",
                    out.display(),
                    out.display()
                ),
            ));
        }
        dir.write_config(&config)
            .map_err(|e| Error::io(&dir.file("config.toml"), e))?;
        let problem = config.problem()?;
        let run = config.new_run(&problem)?;
        Ok(DiskRun {
            dir,
            config,
            problem,
            run,
            lock,
        })
    }

    /// Drive the run to its end or an interruption, keeping the directory
    /// current ([`RunFiles`], first among the observers) and with the
    /// caller's `observers` after it; `evaluate` runs the problem on a batch
    /// (the caller chooses threads, and whether to release a lock such as
    /// Python's).
    pub fn drive<E: From<Error>>(
        &mut self,
        evaluate: &mut EvaluateOn<'_, E>,
        observers: &mut [&mut dyn Observer<E>],
    ) -> std::result::Result<Outcome, E> {
        let mut files = RunFiles::new(&self.dir, &self.config, &self.problem);
        let mut all: Vec<&mut dyn Observer<E>> = Vec::with_capacity(observers.len() + 1);
        all.push(&mut files);
        for o in observers.iter_mut() {
            all.push(&mut **o);
        }
        let problem = &self.problem;
        let mut batch = |pop: &[f64], limits: Option<&[f64]>| evaluate(problem, pop, limits);
        execute(&mut self.run, &mut batch, &mut all)
    }

    /// Reopen an interrupted (or finished) run from its directory.
    pub fn resume(path: &Path) -> Result<DiskRun> {
        let dir = RunDir::open(path)?;
        let lock = RunLock::take(&dir)?;
        let config = dir.read_config()?;
        let mut run = dir.read_checkpoint(&config)?;
        let problem = config.problem()?;
        run.set_early_abandoning(config.optimizer.early_abandoning);
        let bounds = Bounds::new(problem.lower().to_vec(), problem.upper().to_vec())?;
        run.check(&bounds, &config.budget())?;
        if run.optimizer().settings() != config.settings {
            return Err(Error::config(
                "checkpoint.opt.s",
                "the algorithm's settings differ from config.toml's [optimizer] table".to_string(),
            ));
        }
        check_best(&run, &problem)?;
        Ok(DiskRun {
            dir,
            config,
            problem,
            run,
            lock,
        })
    }
}

/// A checkpoint's best candidate, evaluated again (one evaluation, whole):
/// its fitness must be the one recorded, to the bit, or the checkpoint was
/// edited or comes from a build that simulates differently.
fn check_best(run: &Run, problem: &GantryProblem) -> Result<()> {
    use crate::optim::Problem;
    if run.iteration == 0 {
        return Ok(());
    }
    let (x, recorded) = run.best();
    let now = problem.evaluate(&x)[0];
    if now.to_bits() != recorded.to_bits() && !(now.is_infinite() && recorded.is_infinite()) {
        return Err(Error::config(
            "checkpoint",
            format!(
                "its best candidate's fitness is recorded as {recorded} and evaluates to {now} \
                 under config.toml: the checkpoint was edited or written by a build that \
                 simulates differently; start the run again in a new directory"
            ),
        ));
    }
    Ok(())
}

/// Keeps a run directory current: history.csv and checkpoint.json every
/// `checkpoint_every` iterations and on an interruption; at the end those
/// two, the best vector's traces on each contour and best.json.
pub struct RunFiles<'a> {
    dir: &'a RunDir,
    config: &'a RunConfig,
    problem: &'a GantryProblem,
    every: usize,
}

impl<'a> RunFiles<'a> {
    /// The observer that keeps `dir` up to date as the run of `config` on
    /// `problem` goes.
    pub fn new(dir: &'a RunDir, config: &'a RunConfig, problem: &'a GantryProblem) -> Self {
        RunFiles {
            dir,
            config,
            problem,
            every: config.optimizer.checkpoint_every,
        }
    }

    fn save_progress(&self, run: &Run) -> Result<()> {
        self.dir
            .write_history(run, &Layout::of(&self.problem.sim.cfg).names())
            .map_err(|e| Error::io(&self.dir.file("history.csv"), e))?;
        self.dir
            .write_checkpoint(run, self.config)
            .map_err(|e| Error::io(&self.dir.file(CHECKPOINT), e))
    }

    /// Traces and metrics of the best parameters; best.json.
    fn write_result(&self, run: &Run) -> Result<()> {
        let (bx, bf) = run.best();
        let best = self.problem.sim.params(&bx)?;
        let mut metrics = serde_json::Map::new();
        for sc in &self.problem.scenarios {
            let mut tr = Trace::default();
            let m = self.problem.sim.run(&best, sc, Some(&mut tr))?;
            let name = sc.name.clone();
            self.dir
                .write_trace(&name, &tr)
                .map_err(|e| Error::io(&self.dir.file(&format!("trace_{name}.csv")), e))?;
            metrics.insert(name, metrics_json(&m));
        }
        let doc = serde_json::json!({
            "algorithm": self.config.optimizer.algorithm,
            "seed": self.config.optimizer.seed,
            "fitness": F(bf),
            "params": params_json(&best),
            "scales": scales_json(&best),
            "metrics": metrics,
            "evaluations": run.evaluations,
            "iterations": run.iteration.saturating_sub(1),
            "stop": run.stop,
            "wall_time_s": run.elapsed().as_secs_f64(),
            "version": env!("CARGO_PKG_VERSION"),
            "git": option_env!("GANTRY_GIT_DESCRIBE"),
        });
        self.dir
            .write_best(&doc)
            .map_err(|e| Error::io(&self.dir.file("best.json"), e))
    }
}

impl<E: From<Error>> Observer<E> for RunFiles<'_> {
    fn iteration(&mut self, run: &Run, rec: &Record) -> std::result::Result<Flow, E> {
        if self.every > 0 && rec.iteration.is_multiple_of(self.every) {
            self.save_progress(run)?;
        }
        Ok(Flow::Continue)
    }
    fn finished(&mut self, run: &Run) -> std::result::Result<(), E> {
        self.save_progress(run)?;
        Ok(self.write_result(run)?)
    }
    fn interrupted(&mut self, run: &Run) -> std::result::Result<(), E> {
        Ok(self.save_progress(run)?)
    }
}

/// history.csv: iteration, evaluations, best, mean, std, abandoned,
/// abandoned_work, then the best vector by parameter name (`names`, one per
/// entry).
pub fn history_csv(run: &Run, names: &[String]) -> String {
    let mut s = String::from("iteration,evaluations,best,mean,std,abandoned,abandoned_work");
    for n in names.iter().take(run.dim()) {
        let _ = write!(s, ",best.{n}");
    }
    s.push('\n');
    for r in &run.history {
        let _ = write!(
            s,
            "{},{},{},{},{},{},{}",
            r.iteration, r.evaluations, r.best, r.mean, r.std, r.abandoned, r.abandoned_work
        );
        for v in &r.best_x {
            let _ = write!(s, ",{v}");
        }
        s.push('\n');
    }
    s
}

pub fn trace_csv(tr: &Trace) -> String {
    let cols = tr.columns();
    let n = cols[0].1.len();
    let mut s = TRACE_COLUMNS.join(",");
    s.push('\n');
    for i in 0..n {
        for (j, (_, c)) in cols.iter().enumerate() {
            if j > 0 {
                s.push(',');
            }
            let _ = write!(s, "{}", c[i]);
        }
        s.push('\n');
    }
    s
}

/// Metrics as a JSON object with the specification §12 keys.
pub fn metrics_json(m: &Metrics) -> serde_json::Value {
    use crate::metrics::MetricValue::{Flag, Num, Time};
    let num = |v: f64| {
        serde_json::Number::from_f64(v)
            .map(serde_json::Value::Number)
            .unwrap_or(serde_json::Value::Null)
    };
    let mut o = serde_json::Map::new();
    for (name, v) in m.named() {
        let j = match v {
            Num(x) => num(x),
            Flag(b) => serde_json::Value::Bool(b),
            Time(t) => t.map_or(serde_json::Value::Null, num),
        };
        o.insert(name.to_string(), j);
    }
    serde_json::Value::Object(o)
}

/// Params by name, as best.json and `--params` files hold them (tuned
/// scales as their log10, `x.log10_e_scale`, ...).
pub fn params_json(p: &Params) -> serde_json::Value {
    let mut m = serde_json::Map::new();
    for (n, v) in p.layout().names().into_iter().zip(p.to_vector()) {
        m.insert(n, serde_json::json!(v));
    }
    serde_json::Value::Object(m)
}

/// Tuned scales by axis, `{"x": {"e_scale": ...}, ...}` (best.json), or
/// null when the scales were the config's.
pub fn scales_json(p: &Params) -> serde_json::Value {
    p.scales()
        .map_or(serde_json::Value::Null, |a| serde_json::json!(a))
}

/// Read params of `law` by name from a JSON file: either `{"x.ke": ...}`
/// or a best.json (`{"params": {...}}`).
pub fn params_from_json(text: &str, field: &str, law: Law) -> Result<Params> {
    let v: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| Error::params(field, format!("invalid JSON: {e}")))?;
    let obj = v.get("params").unwrap_or(&v);
    let obj = obj
        .as_object()
        .ok_or_else(|| Error::params(field, "expected an object of parameters by name"))?;
    let layout = Layout {
        law,
        kc: None,
        scales: None,
    };
    let all = Layout {
        law,
        kc: Some([0.0, 0.0]),
        scales: Some(Default::default()),
    };
    let scale_names: Vec<String> = all.names().split_off(layout.dim() + 1);
    let mut vec = Vec::with_capacity(all.dim());
    for n in layout.names() {
        let x = obj.get(&n).and_then(|x| x.as_f64()).ok_or_else(|| {
            // Another law's gains, whole: say so rather than what is missing.
            let other = Law::ALL.into_iter().find(|&l| {
                l != law
                    && Layout {
                        law: l,
                        kc: None,
                        scales: None,
                    }
                    .names()
                    .iter()
                    .all(|m| obj.contains_key(m))
            });
            match other {
                Some(l) => Error::params(
                    field,
                    format!(
                        "the file holds {} gains, and the config's controller is {:?}",
                        l.name(),
                        law.name()
                    ),
                ),
                None => Error::params(field, format!("missing or non-numeric parameter {n:?}")),
            }
        })?;
        vec.push(x);
    }
    if let Some(kc) = obj.get("kc") {
        vec.push(
            kc.as_f64()
                .ok_or_else(|| Error::params(field, "kc must be a number"))?,
        );
    }
    if scale_names.iter().any(|n| obj.contains_key(n)) {
        for n in &scale_names {
            let x = obj.get(n).and_then(|x| x.as_f64()).ok_or_else(|| {
                Error::params(
                    field,
                    format!(
                        "missing or non-numeric parameter {n:?} (tuned scales come nine together)"
                    ),
                )
            })?;
            vec.push(x);
        }
    }
    let known = all.names();
    for k in obj.keys() {
        if !known.contains(k) {
            return Err(Error::params(
                field,
                format!("unknown parameter name {k:?}"),
            ));
        }
    }
    Params::from_layout(&all, &vec)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_seed_the_run_file_cannot_hold_is_refused() {
        let ok = RunConfig::from_toml(&format!("[optimizer]\nseed = {}\n", i64::MAX)).unwrap();
        assert_eq!(ok.optimizer.seed, MAX_SEED);
        let back = RunConfig::from_toml(&ok.to_toml().unwrap()).unwrap();
        assert_eq!(back.optimizer.seed, MAX_SEED);
        let opt = OptimizerSection {
            seed: MAX_SEED + 2,
            ..OptimizerSection::default()
        };
        let e = RunConfig::resolve(Config::default(), opt).unwrap_err();
        assert_eq!(e.field, "optimizer.seed");
        assert!(e.message.contains("9223372036854775809"), "{}", e.message);
    }

    #[test]
    fn run_file_round_trip_and_errors() {
        let rc = RunConfig::from_toml(
            "ts = 1e-3\n[optimizer]\nalgorithm = \"PSO\"\n[optimizer.settings]\nw = 0.5\n",
        )
        .unwrap();
        assert_eq!(rc.optimizer.algorithm, "pso");
        let back = RunConfig::from_toml(&rc.to_toml().unwrap()).unwrap();
        assert_eq!(back, rc);
        let e = RunConfig::from_toml("[optimizer]\nalgoritm = \"gwo\"\n").unwrap_err();
        assert!(
            e.field.starts_with("optimizer") && e.to_string().contains("did you mean `algorithm`?"),
            "{e}"
        );
        let e = RunConfig::from_toml("[optimizer.settings]\npopulation = 2\n").unwrap_err();
        assert_eq!(e.field, "optimizer.settings.gwo.population");
        let e = RunConfig::from_toml("[optimizer]\ncontours = [\"square\"]\n").unwrap_err();
        assert_eq!(e.field, "optimizer.contours");
    }

    #[test]
    fn default_run_file_parses_to_defaults() {
        let rc = RunConfig::from_toml(DEFAULT_RUN_FILE).unwrap();
        let d = RunConfig::resolve(Config::default(), OptimizerSection::default()).unwrap();
        assert_eq!(rc, d);
    }

    #[test]
    fn params_file_by_name() {
        let p = crate::presets::paper("GWO").unwrap();
        let j = params_json(&p).to_string();
        assert_eq!(params_from_json(&j, "params", Law::Fofpid).unwrap(), p);
        let wrapped = serde_json::json!({"params": params_json(&p), "fitness": 1.0}).to_string();
        assert_eq!(
            params_from_json(&wrapped, "params", Law::Fofpid).unwrap(),
            p
        );
        assert!(params_from_json("{\"x.ke\": 1}", "params", Law::Fofpid).is_err());
        // Tuned scales travel by name, all nine or none.
        let layout = Layout {
            law: Law::Fofpid,
            kc: None,
            scales: Some(Default::default()),
        };
        let mut v = p.to_vector();
        v.extend([2.0, 3.0, 1.0, 3.0, 5.0, 1.0, 3.0, 5.0, 1.0]);
        let q = Params::from_layout(&layout, &v).unwrap();
        let j = params_json(&q);
        assert_eq!(j["x.log10_de_scale"], 3.0);
        assert_eq!(
            params_from_json(&j.to_string(), "params", Law::Fofpid).unwrap(),
            q
        );
        assert_eq!(scales_json(&q)["x"]["e_scale"], 100.0);
        assert_eq!(scales_json(&p), serde_json::Value::Null);
        let mut partial = j.clone();
        partial.as_object_mut().unwrap().remove("ys.log10_u_scale");
        let e = params_from_json(&partial.to_string(), "params", Law::Fofpid).unwrap_err();
        assert!(e.message.contains("ys.log10_u_scale"), "{e}");
    }

    #[test]
    fn a_plant_table_merges_into_the_default_run_file_whatever_its_comments() {
        let dir = std::env::temp_dir().join(format!("gantry-plant-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.toml");
        fs::write(&path, DEFAULT_RUN_FILE).unwrap();
        let header = DEFAULT_RUN_FILE
            .lines()
            .find(|l| is_header(l, "plant.x"))
            .expect("the default run file has a [plant.x] table");
        assert_ne!(header.trim(), "[plant.x]", "its header carries a comment");
        set_plant_table(&path, "x", &[2.0], &[1.0, 3.0, 0.0]).unwrap();
        set_plant_table(&path, "mm", &[4.0], &[1.0, 5.0, 0.0]).unwrap();
        set_plant_table(&path, "x", &[6.0], &[1.0, 7.0, 0.0]).unwrap();
        let text = fs::read_to_string(&path).unwrap();
        let rc = RunConfig::from_toml(&text).unwrap();
        assert_eq!(rc.sim.plant.x.num, vec![6.0]);
        assert_eq!(rc.sim.plant.x.den, vec![1.0, 7.0, 0.0]);
        assert_eq!(rc.sim.plant.mm.num, vec![4.0]);
        assert_eq!(text.lines().filter(|l| is_header(l, "plant.x")).count(), 1);
        assert!(text.contains(header), "the header keeps its comment");
        // Every line of the default file outside the replaced tables is kept.
        for l in DEFAULT_RUN_FILE
            .lines()
            .filter(|l| l.trim_start().starts_with('#'))
        {
            assert!(text.contains(l), "comment lost: {l}");
        }
        // A file that would not be a run file is left as it was.
        fs::write(&path, "ts = \"fast\"\n").unwrap();
        let e = set_plant_table(&path, "ms", &[1.0], &[1.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("left unchanged"), "{e}");
        assert_eq!(fs::read_to_string(&path).unwrap(), "ts = \"fast\"\n");
        let e = set_plant_table(&path, "q", &[1.0], &[1.0, 1.0]).unwrap_err();
        assert!(e.to_string().starts_with("model:"), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn headers_match_with_spaces_and_comments_only() {
        assert!(is_header("[plant.x]", "plant.x"));
        assert!(is_header("  [ plant.x ]   # the X axis", "plant.x"));
        assert!(!is_header("[plant.xx]", "plant.x"));
        assert!(!is_header("[[plant.x]]", "plant.x"));
        assert!(!is_header("# [plant.x]", "plant.x"));
        assert!(!is_header("x = 1 # [plant.x]", "plant.x"));
    }
}
