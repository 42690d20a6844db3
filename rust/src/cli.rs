//! The command line of `gantry-tune` (the Python-free binary) and of the
//! Python package's `gantry-rs` for the same subcommands: headless tuning
//! runs with TOML configs, progress, checkpoints and resume, simulation,
//! evaluation, identification, export. One implementation, reached from
//! both through [`run`]. Exit codes: 0 done, 2 bad config, arguments or a
//! path that cannot be read or written, 130 interrupted (checkpoint
//! written), 1 a failure of the program itself.

use crate::optim::nonfinite::F;
use crate::optim::{Algorithm, Flow, Horizon, Observer, Outcome, Problem, Record, Run, Settings};
use crate::rundir::{
    metrics_json, params_from_json, read_text, write_atomic, DiskRun, RunConfig, RunDir,
    DEFAULT_RUN_FILE,
};
use crate::tuning::GantryProblem;
use crate::{Config, ErrorKind, Params, Scenario, Simulator, Trace};
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::ffi::OsString;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "gantry-tune",
    version,
    about = "Tune, simulate, evaluate, identify and export the gantry controllers: the FOFPID and its PID baselines (gantry_rs)",
    after_help = "Exit codes: 0 done, 2 bad config, arguments or a path that cannot be read \
                  or written, 130 interrupted (checkpoint written), 1 a failure of the program \
                  itself. gantry-rs (pip) runs these subcommands with the \
                  same flags, and adds reproduce, presets and calibrate-paper."
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
    /// Accepted before the subcommand too, for tune and resume only.
    #[command(flatten)]
    flags: RunFlags,
}

/// How a tuning run reports and runs (tune and resume).
#[derive(Args, Default)]
struct RunFlags {
    /// No progress bar (tune, resume).
    #[arg(long)]
    quiet: bool,
    /// Print one JSON line per iteration on stdout (tune, resume).
    #[arg(long)]
    json_progress: bool,
    /// Worker threads for the population evaluation (tune, resume; default: all cores).
    #[arg(long, value_name = "N", allow_negative_numbers = true, value_parser = parse_count)]
    threads: Option<usize>,
}

/// The parameters to run: a run directory, a parameters file or a preset.
#[derive(Args)]
struct ParamsSource {
    /// A run directory (written by the tune command, or by
    /// tune(checkpoint=...) in Python): its best.json, under its config.toml.
    #[arg(value_name = "RUN_DIR")]
    run: Option<PathBuf>,
    /// JSON file of parameters by name (or a best.json); inside a run
    /// directory, that run's config.toml is used unless --config is given.
    #[arg(long, value_name = "FILE")]
    params: Option<PathBuf>,
    /// A paper preset: paper:PSO, paper:IWO, paper:BBO or paper:GWO.
    #[arg(long, value_name = "NAME")]
    preset: Option<String>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Tune the controller's parameters (the FOFPID's 18, 19 with kc); writes a run directory.
    Tune {
        /// The run file (TOML): simulation settings and an [optimizer]
        /// table (the config command's --print-default writes one).
        #[arg(long, value_name = "FILE")]
        config: PathBuf,
        /// Override [optimizer].algorithm (pso, iwo, gwo, bbo, de, cmaes).
        #[arg(long)]
        algorithm: Option<String>,
        /// Override [optimizer].seed (0 to 2^63 - 1).
        #[arg(long, allow_negative_numbers = true, value_parser = parse_seed)]
        seed: Option<u64>,
        /// Override [objective].kind: itae (the paper's), effort or
        /// constrained (docs/objectives.md).
        #[arg(long)]
        objective: Option<String>,
        /// Run directory (default: runs/<algorithm>-seed<seed>).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        #[command(flatten)]
        flags: RunFlags,
    },
    /// Continue an interrupted run from its checkpoint.
    Resume {
        /// The run directory to continue.
        #[arg(value_name = "RUN_DIR")]
        dir: PathBuf,
        #[command(flatten)]
        flags: RunFlags,
    },
    /// Simulate one contour; writes its trace and metrics.
    ///
    /// Files: trace_<contour>.csv and metrics_<contour>.json in --out.
    Simulate {
        #[command(flatten)]
        source: ParamsSource,
        /// Run file or config TOML (default: the run directory's
        /// config.toml, else the defaults).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// The contour: star, bow, circle or heart.
        #[arg(long)]
        contour: String,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Print the per-contour metrics table of a parameter set.
    ///
    /// Units: itae in um s^2 (eq. 20), ate, tesd, max_sync, max_error and
    /// contour_error_mean in um, du_rms_max (the largest
    /// per-axis RMS voltage change, what chatter tests against 0.05) in V
    /// per sample. The last row averages the contours; its du_rms_max is
    /// the worst contour's, its flags whether any contour has them.
    Evaluate {
        #[command(flatten)]
        source: ParamsSource,
        /// Run file or config TOML (default: the run directory's
        /// config.toml, else the defaults).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Contours, comma-separated (default: the config's [optimizer].contours).
        #[arg(long, value_delimiter = ',')]
        contours: Option<Vec<String>>,
    },
    /// Fit a transfer function to a measured experiment.
    ///
    /// The experiment is a CSV of time in s, input in V and output; the fit
    /// is by output error. Prints the model with its uncertainty and can
    /// write it into a run file (--out).
    #[command(
        after_help = "gantry-rs identify --demo (Python) runs the worked example on the \
                            paper's plant; --demo --help lists its options."
    )]
    Identify {
        /// CSV file with a header line.
        data: PathBuf,
        /// The time, input and output columns.
        #[arg(long, default_value = "t,u,y")]
        columns: String,
        /// integrator+1, integrator+2 (the paper's K / (s (s^2 + a1 s + a0))) or integrator+3.
        #[arg(long, default_value = "integrator+2")]
        structure: String,
        /// Output units (um) per count.
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true)]
        resolution: f64,
        /// fit (a constant output offset fitted with the model), initial or none.
        #[arg(long, default_value = "fit")]
        offset: String,
        /// Fit a constant input bias too.
        #[arg(long)]
        input_bias: bool,
        /// Which of the plant's models this is: x, mm, ms, ss or sm.
        #[arg(long, default_value = "x")]
        model: String,
        /// Put the model into this run file as its [plant.<model>] table:
        /// replaced or added, the rest of the file and its comments kept
        /// (created if missing).
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Write a parameter set's controller as C99, JSON and a replay program.
    ///
    /// Files: <name>.h and <name>.c (one call per sample), <name>.json (every
    /// coefficient) and <name>_replay.c (replays recorded samples through
    /// it); docs/export.md.
    Export {
        #[command(flatten)]
        source: ParamsSource,
        /// Run file or config TOML (default: the run directory's
        /// config.toml, else the defaults).
        #[arg(long, value_name = "FILE")]
        config: Option<PathBuf>,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR", default_value = "controller")]
        out: PathBuf,
        /// The C symbols' prefix and the files' stem (default: gantry_<law>,
        /// gantry_fofpid for the FOFPID).
        #[arg(long)]
        name: Option<String>,
        /// Refuse (exit 2, nothing written) a controller that chatters or
        /// diverges on the paper's contours; without it, a warning.
        #[arg(long)]
        strict: bool,
    },
    /// Print the default run file (--print-default).
    Config {
        /// Write the default run file, every field commented, to stdout.
        #[arg(long)]
        print_default: bool,
    },
}

enum Fail {
    /// Bad config or arguments: exit 2.
    Usage(String),
    /// Interrupted, checkpoint written: exit 130.
    Interrupted,
    /// Anything else: exit 1.
    Other(String),
}

impl From<crate::Error> for Fail {
    fn from(e: crate::Error) -> Fail {
        match e.kind {
            // A path the user gave that cannot be written is theirs to fix,
            // as a bad argument is: exit 2, one line.
            ErrorKind::Io => Fail::Usage(format!("cannot write {}: {}", e.field, e.message)),
            _ => Fail::Usage(e.to_string()),
        }
    }
}

/// `--seed`: a whole number a TOML integer holds (the run file records it).
fn parse_seed(s: &str) -> Result<u64, String> {
    match s.trim().parse::<u64>() {
        Ok(v) if v < 1 << 63 => Ok(v),
        _ => Err(format!(
            "must be a whole number from 0 to 2^63 - 1, got {s}"
        )),
    }
}

/// `--threads`: a whole number (its range is checked where it is used).
fn parse_count(s: &str) -> Result<usize, String> {
    s.trim()
        .parse::<usize>()
        .map_err(|_| format!("must be a whole number >= 1, got {s}"))
}

fn io(e: std::io::Error, what: &Path) -> Fail {
    Fail::Usage(format!("cannot write {}: {e}", what.display()))
}

struct Ui {
    quiet: bool,
    json: bool,
    stop: Arc<AtomicBool>,
    /// The command's name in messages (gantry-tune or gantry-rs).
    name: String,
}

/// A line on stdout; a closed stdout (the reader has gone, as `| head`
/// does) is not an error: the output stops, the command goes on. Any other
/// failure to write it (a full disk behind `> file`) is remembered, and the
/// command then ends with exit 2 saying so, rather than 0 with the output
/// lost.
macro_rules! say {
    ($($arg:tt)*) => {{
        let mut out = std::io::stdout().lock();
        if let Err(e) = writeln!(out, $($arg)*).and_then(|_| out.flush()) {
            stdout_failed(e);
        }
    }};
}

/// The first failure to write stdout that was not a closed pipe.
static STDOUT_ERROR: std::sync::Mutex<Option<String>> = std::sync::Mutex::new(None);

fn stdout_failed(e: std::io::Error) {
    if e.kind() != std::io::ErrorKind::BrokenPipe {
        if let Ok(mut slot) = STDOUT_ERROR.lock() {
            slot.get_or_insert_with(|| e.to_string());
        }
    }
}

/// Most worker threads `--threads` accepts (starting many thousands takes
/// minutes and helps nothing).
pub const MAX_THREADS: usize = 1024;

/// Run the command line `args` (the first is the program's name, which
/// messages use). `stop` set (by SIGINT or SIGTERM in the binary, by
/// Ctrl-C in Python) interrupts a tuning run after its current iteration,
/// with its checkpoint written. Returns the exit code.
pub fn run<I, T>(args: I, stop: Arc<AtomicBool>) -> u8
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let args: Vec<OsString> = args.into_iter().map(Into::into).collect();
    let name = args
        .first()
        .map(|a| {
            Path::new(a)
                .file_name()
                .map_or_else(|| a.to_string_lossy(), |n| n.to_string_lossy())
                .into_owned()
        })
        .unwrap_or_else(|| "gantry-tune".into());
    let cli = match Cli::try_parse_from(&args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { 2 } else { 0 };
        }
    };
    let r = if matches!(cli.cmd, Cmd::Tune { .. } | Cmd::Resume { .. }) {
        // These poll `stop` between iterations and write their checkpoint.
        dispatch(cli.cmd, cli.flags, stop, &name)
    } else {
        abandon_on_stop(cli.cmd, cli.flags, stop, name.clone())
    };
    let lost = STDOUT_ERROR.lock().ok().and_then(|mut e| e.take());
    let r = match (r, lost) {
        (Ok(()), Some(e)) => Err(Fail::Usage(format!("cannot write the output: {e}"))),
        (r, _) => r,
    };
    match r {
        Ok(()) => 0,
        Err(Fail::Usage(m)) => {
            eprintln!("error: {m}");
            2
        }
        Err(Fail::Interrupted) => 130,
        Err(Fail::Other(m)) => {
            eprintln!("error: {m}");
            1
        }
    }
}

/// A command with no checkpoint to write (simulate, evaluate, identify,
/// export, config) on a worker thread, abandoned when `stop` is set: the
/// command line ends within a poll (20 ms) with exit 130, and the process's
/// exit ends the worker. Those commands write their files atomically at
/// their end, so an interruption leaves either none or whole ones.
fn abandon_on_stop(
    cmd: Cmd,
    flags: RunFlags,
    stop: Arc<AtomicBool>,
    name: String,
) -> Result<(), Fail> {
    let what = command_name(&cmd);
    let (tx, rx) = std::sync::mpsc::channel();
    let worker_stop = stop.clone();
    let spawned = std::thread::Builder::new()
        .name(format!("{name}-{what}"))
        .spawn(move || {
            let _ = tx.send(dispatch(cmd, flags, worker_stop, &name));
        });
    if let Err(e) = spawned {
        return Err(Fail::Other(format!("cannot start {what}: {e}")));
    }
    loop {
        match rx.recv_timeout(std::time::Duration::from_millis(20)) {
            Ok(r) => return r,
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(Fail::Other(format!(
                    "{what} failed unexpectedly (a bug: please report it)"
                )))
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                if stop.load(Ordering::SeqCst) {
                    eprintln!(
                        "interrupted: {what} stopped before it finished (each file it writes \
                         appears whole or not at all)"
                    );
                    return Err(Fail::Interrupted);
                }
            }
        }
    }
}

fn command_name(cmd: &Cmd) -> &'static str {
    match cmd {
        Cmd::Tune { .. } => "tune",
        Cmd::Resume { .. } => "resume",
        Cmd::Simulate { .. } => "simulate",
        Cmd::Evaluate { .. } => "evaluate",
        Cmd::Identify { .. } => "identify",
        Cmd::Export { .. } => "export",
        Cmd::Config { .. } => "config",
    }
}

/// The worker pool of `--threads`, or None for the default (all cores).
fn pool(threads: Option<usize>) -> Result<Option<rayon::ThreadPool>, Fail> {
    let Some(n) = threads else {
        return Ok(None);
    };
    if n > MAX_THREADS {
        return Err(Fail::Usage(format!(
            "--threads: at most {MAX_THREADS}, got {n}"
        )));
    }
    if n == 0 {
        return Err(Fail::Usage(format!("--threads: must be >= 1, got {n}")));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .map(Some)
        .map_err(|e| Fail::Other(format!("--threads: cannot start {n} threads: {e}")))
}

/// `f` on the pool of `flags.threads` (the default pool without it).
fn on_pool(flags: &RunFlags, f: impl FnOnce() -> Result<(), Fail> + Send) -> Result<(), Fail> {
    match pool(flags.threads)? {
        Some(p) => p.install(f),
        None => f(),
    }
}

impl RunFlags {
    fn given(&self) -> bool {
        self.quiet || self.json_progress || self.threads.is_some()
    }

    /// These flags with those given before the subcommand.
    fn with(self, top: RunFlags) -> RunFlags {
        RunFlags {
            quiet: self.quiet || top.quiet,
            json_progress: self.json_progress || top.json_progress,
            threads: self.threads.or(top.threads),
        }
    }
}

fn dispatch(cmd: Cmd, top: RunFlags, stop: Arc<AtomicBool>, name: &str) -> Result<(), Fail> {
    if top.given() && !matches!(cmd, Cmd::Tune { .. } | Cmd::Resume { .. }) {
        return Err(Fail::Usage(
            "--quiet, --json-progress and --threads act on tune and resume only".into(),
        ));
    }
    let ui = |flags: &RunFlags| Ui {
        quiet: flags.quiet,
        json: flags.json_progress,
        stop: stop.clone(),
        name: name.to_string(),
    };
    match cmd {
        Cmd::Tune {
            config,
            algorithm,
            seed,
            objective,
            out,
            flags,
        } => {
            let flags = flags.with(top);
            let ui = ui(&flags);
            on_pool(&flags, || {
                tune(&ui, &config, algorithm, seed, objective, out)
            })
        }
        Cmd::Resume { dir, flags } => {
            let flags = flags.with(top);
            let ui = ui(&flags);
            on_pool(&flags, || resume(&ui, &dir))
        }
        Cmd::Simulate {
            config,
            source,
            contour,
            out,
        } => simulate(name, config.as_deref(), &source, &contour, &out),
        Cmd::Evaluate {
            config,
            source,
            contours,
        } => evaluate(name, config.as_deref(), &source, contours),
        Cmd::Identify {
            data,
            columns,
            structure,
            resolution,
            offset,
            input_bias,
            model,
            out,
        } => identify(
            &data,
            &columns,
            &structure,
            resolution,
            &offset,
            input_bias,
            &model,
            out.as_deref(),
        ),
        Cmd::Export {
            config,
            source,
            out,
            name: stem,
            strict,
        } => export(
            name,
            config.as_deref(),
            &source,
            &out,
            stem.as_deref(),
            strict,
        ),
        Cmd::Config { print_default } => {
            if print_default {
                say!("{}", DEFAULT_RUN_FILE.trim_end());
                Ok(())
            } else {
                Err(Fail::Usage(
                    "config: nothing to do (use --print-default)".into(),
                ))
            }
        }
    }
}

fn load_run_config(path: Option<&Path>) -> Result<RunConfig, Fail> {
    match path {
        Some(p) => Ok(RunConfig::from_toml(&read_text(p, "--config")?)?),
        None => Ok(RunConfig::resolve(Config::default(), Default::default())?),
    }
}

/// The parameters file of `src`: `--params`, or a run directory's
/// best.json; checks that exactly one source is given.
fn params_file(src: &ParamsSource, name: &str) -> Result<Option<PathBuf>, Fail> {
    let given = [
        src.run.is_some(),
        src.params.is_some(),
        src.preset.is_some(),
    ];
    match given.iter().filter(|g| **g).count() {
        0 => {
            return Err(Fail::Usage(
                "give the parameters: a run directory, --params FILE or --preset NAME".into(),
            ))
        }
        1 => {}
        _ => {
            return Err(Fail::Usage(
                "give one of a run directory, --params and --preset, not several".into(),
            ))
        }
    }
    if let Some(dir) = &src.run {
        if !dir.is_dir() {
            return Err(Fail::Usage(format!(
                "RUN_DIR: {} is not a directory (a file of parameters goes with --params)",
                dir.display()
            )));
        }
        let best = dir.join("best.json");
        if !best.is_file() {
            return Err(Fail::Usage(format!(
                "RUN_DIR: no best.json in {} (an unfinished run continues with: {name} \
                 resume {})",
                dir.display(),
                dir.display()
            )));
        }
        return Ok(Some(best));
    }
    Ok(src.params.clone())
}

/// The run file of a command that takes parameters: `--config` when given;
/// else, for parameters inside a run directory (a `config.toml` beside
/// them), that run's config, said on stderr, since the parameters were
/// tuned under it; else the defaults.
fn config_for(config: Option<&Path>, src: &ParamsSource, name: &str) -> Result<RunConfig, Fail> {
    let params = params_file(src, name)?;
    if config.is_none() {
        let beside = params
            .as_deref()
            .and_then(Path::parent)
            .map(|d| d.join("config.toml"))
            .filter(|c| c.is_file());
        if let Some(c) = beside {
            eprintln!(
                "using the run's config {} (the parameters were tuned under it; --config to \
                 choose another)",
                c.display()
            );
            return load_run_config(Some(&c));
        }
    }
    load_run_config(config)
}

/// The parameters `src` names; a paper preset is read as the config's
/// conventions read Table 4 ([`crate::presets::paper_for`]: under the
/// paper's conventions, mu and lambda exchanged, said on stderr).
fn load_params(
    src: &ParamsSource,
    cfg: &crate::config::Config,
    prog: &str,
) -> Result<Params, Fail> {
    if let Some(p) = params_file(src, prog)? {
        let field = if src.run.is_some() {
            "RUN_DIR"
        } else {
            "--params"
        };
        // The file is named: "--params: invalid JSON" alone does not say
        // which file, nor that it must be JSON.
        return params_from_json(&read_text(&p, field)?, field, cfg.controller).map_err(|e| {
            let first = crate::controller::Layout::of(cfg).name(0);
            // A parameter's own check names the parameter.
            let what = if e.field == field {
                e.message
            } else {
                format!("{}: {}", e.field, e.message)
            };
            Fail::Usage(format!(
                "{field}: {}: {what} (a parameters file is JSON: {{\"{first}\": ..., ...}} or a \
                 best.json)",
                p.display(),
            ))
        });
    }
    if cfg.controller != crate::controller::Law::Fofpid {
        return Err(Fail::Usage(format!(
            "--preset: the paper's presets are FOFPID gains, and the config's controller is {:?}; \
             give --params",
            cfg.controller.name()
        )));
    }
    let name = src.preset.as_deref().unwrap_or_default();
    let (p, reading) = crate::presets::paper_for(name, cfg)?;
    if reading != "literal" {
        eprintln!(
            "reading Table 4 as the paper's conventions do ({reading}: each axis's mu and lambda exchanged)"
        );
    }
    Ok(p)
}

fn tune(
    ui: &Ui,
    config: &Path,
    algorithm: Option<String>,
    seed: Option<u64>,
    objective: Option<String>,
    out: Option<PathBuf>,
) -> Result<(), Fail> {
    let mut rc = RunConfig::from_toml(&read_text(config, "--config")?)?;
    if let Some(kind) = objective {
        rc.sim.objective.kind = crate::objective::ObjectiveKind::parse(&kind)
            .map_err(|e| Fail::Usage(format!("--objective: {}", e.message)))?;
    }
    let mut opt = rc.optimizer.clone();
    if let Some(a) = algorithm {
        if !a.eq_ignore_ascii_case(&opt.algorithm) {
            // The file's settings were for another algorithm: keep those the
            // new one also has (its population, say), drop the rest.
            let known: serde_json::Value =
                serde_json::from_str(&Settings::default_for(Algorithm::parse(&a)?).to_json())
                    .unwrap_or_default();
            opt.settings.retain(|k, _| known.get(k).is_some());
            opt.algorithm = a;
        }
    }
    if let Some(s) = seed {
        opt.seed = s;
    }
    let rc = RunConfig::resolve(rc.sim, opt)?;
    let out = out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!(
            "{}-seed{}",
            rc.optimizer.algorithm, rc.optimizer.seed
        ))
    });
    drive(ui, DiskRun::create(rc, &out)?)
}

fn resume(ui: &Ui, path: &Path) -> Result<(), Fail> {
    drive(ui, DiskRun::resume(path)?)
}

/// The progress bar on stderr (hidden when quiet or not a terminal): it
/// counts iterations when the budget names them, else evaluations.
struct Bar {
    pb: ProgressBar,
    by_evaluations: bool,
}

impl Bar {
    fn new(ui: &Ui, rc: &RunConfig, run: &Run) -> Bar {
        let (total, by_evaluations) = match rc.budget().horizon() {
            Horizon::Iterations(t) => (t as u64 + 1, false),
            Horizon::Evaluations(b) => (b as u64, true),
        };
        let pb = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
        if ui.quiet || !std::io::stderr().is_terminal() {
            pb.set_draw_target(ProgressDrawTarget::hidden());
        }
        pb.set_style(
            ProgressStyle::with_template(
                "{prefix} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        pb.set_prefix(rc.optimizer.algorithm.clone());
        let bar = Bar { pb, by_evaluations };
        bar.pb.set_position(bar.position(run));
        // A resumed run starts part-way: the rate (and so the eta) counts
        // from here, not from zero in no time.
        bar.pb.reset_eta();
        bar
    }

    fn position(&self, run: &Run) -> u64 {
        if self.by_evaluations {
            run.evaluations as u64
        } else {
            run.iteration as u64
        }
    }
}

impl Observer<Fail> for Bar {
    fn iteration(&mut self, run: &Run, rec: &Record) -> Result<Flow, Fail> {
        self.pb.set_position(self.position(run));
        self.pb
            .set_message(format!("best {:.4} ({} evals)", rec.best, rec.evaluations));
        Ok(Flow::Continue)
    }
    fn finished(&mut self, _run: &Run) -> Result<(), Fail> {
        self.pb.finish_and_clear();
        Ok(())
    }
    fn interrupted(&mut self, _run: &Run) -> Result<(), Fail> {
        self.pb.abandon();
        Ok(())
    }
}

/// One JSON line per iteration on stdout; once stdout is closed (a reader
/// such as `head` has gone) the lines stop and the run goes on.
struct JsonLines {
    open: bool,
}

impl Observer<Fail> for JsonLines {
    fn iteration(&mut self, run: &Run, r: &Record) -> Result<Flow, Fail> {
        if !self.open {
            return Ok(Flow::Continue);
        }
        let line = serde_json::json!({
            "iteration": r.iteration,
            "evaluations": r.evaluations,
            "best": F(r.best),
            "mean": F(r.mean),
            "std": F(r.std),
            "abandoned": r.abandoned,
            "abandoned_work": r.abandoned_work,
            "elapsed_s": run.elapsed().as_secs_f64(),
        });
        let mut out = std::io::stdout().lock();
        if let Err(e) = writeln!(out, "{line}").and_then(|_| out.flush()) {
            self.open = false;
            stdout_failed(e);
        }
        Ok(Flow::Continue)
    }
}

/// SIGINT / SIGTERM: interrupt after the current iteration.
struct Signals(Arc<AtomicBool>);

impl Observer<Fail> for Signals {
    fn iteration(&mut self, _run: &Run, _rec: &Record) -> Result<Flow, Fail> {
        Ok(if self.0.load(Ordering::SeqCst) {
            Flow::Interrupt
        } else {
            Flow::Continue
        })
    }
}

fn drive(ui: &Ui, mut disk: DiskRun) -> Result<(), Fail> {
    let mut bar = Bar::new(ui, &disk.config, &disk.run);
    let mut signals = Signals(ui.stop.clone());
    let mut json = JsonLines { open: true };
    let mut observers: Vec<&mut dyn Observer<Fail>> = vec![&mut bar];
    if ui.json {
        observers.push(&mut json);
    }
    observers.push(&mut signals);
    let mut evaluate =
        |p: &GantryProblem, pop: &[f64], limits: Option<&[f64]>| Ok(p.score(pop, limits));
    match disk.drive(&mut evaluate, &mut observers)? {
        Outcome::Finished => {
            let (_, best) = disk.run.best();
            eprintln!(
                "{}: best fitness {best:.6} after {} evaluations ({} iterations, {:.1} s); \
                 written to {}",
                disk.config.optimizer.algorithm,
                disk.run.evaluations,
                disk.run.iteration.saturating_sub(1),
                disk.run.elapsed().as_secs_f64(),
                disk.dir.file("best.json").display()
            );
            Ok(())
        }
        Outcome::Interrupted => {
            eprintln!(
                "interrupted after iteration {}; checkpoint written. Continue with: {} resume {}",
                disk.run.iteration.saturating_sub(1),
                ui.name,
                disk.dir.path.display()
            );
            Err(Fail::Interrupted)
        }
    }
}

fn simulate(
    prog: &str,
    config: Option<&Path>,
    src: &ParamsSource,
    contour: &str,
    out: &Path,
) -> Result<(), Fail> {
    let rc = config_for(config, src, prog)?;
    let p = load_params(src, &rc.sim, prog)?;
    let sim = Simulator::new(&rc.sim)?;
    let sc = Scenario::named(contour, &rc.sim)?;
    let mut tr = Trace::default();
    let m = sim.run(&p, &sc, Some(&mut tr))?;
    let contour = sc.name.as_str();
    crate::rundir::make_out_dir(out, "--out")?;
    let dir = RunDir::create(out).map_err(|e| io(e, out))?;
    dir.write_trace(contour, &tr)
        .map_err(|e| io(e, &dir.file(&format!("trace_{contour}.csv"))))?;
    let mj = serde_json::to_string_pretty(&metrics_json(&m)).unwrap_or_default();
    let mpath = dir.file(&format!("metrics_{contour}.json"));
    crate::rundir::write_atomic(&mpath, mj.as_bytes()).map_err(|e| io(e, &mpath))?;
    say!("{mj}");
    Ok(())
}

fn export(
    prog: &str,
    config: Option<&Path>,
    src: &ParamsSource,
    out: &Path,
    name: Option<&str>,
    strict: bool,
) -> Result<(), Fail> {
    crate::rundir::check_out_dir(out, "--out")?;
    let rc = config_for(config, src, prog)?;
    let p = load_params(src, &rc.sim, prog)?;
    let sim = Simulator::new(&rc.sim)?;
    let name = name
        .map(str::to_string)
        .unwrap_or_else(|| crate::export::default_name(p.law));
    let name = name.as_str();
    let e = crate::export::export(&sim, &p, name)?;
    if let Some(why) = &e.effort.not_deployable {
        if strict {
            return Err(Fail::Usage(format!(
                "export --strict: refusing a {why}; nothing written"
            )));
        }
        eprintln!("warning: exporting a {why}");
    }
    crate::rundir::make_out_dir(out, "--out")?;
    // One writer at a time (held until the files are written).
    let _lock = crate::rundir::RunLock::take_file(
        &RunDir {
            path: out.to_path_buf(),
        },
        crate::rundir::OUTPUT_LOCK,
        "--out",
    )?;
    for (file, text) in [
        (format!("{name}.h"), &e.header),
        (format!("{name}.c"), &e.source),
        (format!("{name}.json"), &e.json),
        (format!("{name}_replay.c"), &e.replay),
    ] {
        let path = out.join(file);
        write_atomic(&path, text.as_bytes()).map_err(|e| io(e, &path))?;
        say!("{}", path.display());
    }
    Ok(())
}

/// The named columns (t, u, y) of a CSV file, through the one CSV reader.
fn read_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, Fail> {
    let cols = crate::input::read_csv_columns(path, "data", names, &["t", "u", "y"], "--columns")?;
    Ok(cols.into_iter().map(Option::unwrap_or_default).collect())
}

#[allow(clippy::too_many_arguments)]
fn identify(
    data: &Path,
    columns: &str,
    structure: &str,
    resolution: f64,
    offset: &str,
    input_bias: bool,
    model: &str,
    out: Option<&Path>,
) -> Result<(), Fail> {
    use crate::identify::{identify, Offset, Options, Structure};
    let models = crate::rundir::PLANT_MODELS;
    if !models.contains(&model) {
        return Err(Fail::Usage(format!(
            "--model: must be one of {}, got {model:?}",
            models.join(", ")
        )));
    }
    let names: Vec<&str> = columns.split(',').map(str::trim).collect();
    if names.len() != 3 {
        return Err(Fail::Usage(format!(
            "--columns: need three names (t,u,y), got {columns:?}"
        )));
    }
    let opts = Options {
        structure: Structure::named(structure)?,
        offset: Offset::parse(offset)?,
        input_bias,
        resolution,
    };
    let c = read_columns(data, &names)?;
    let t0 = std::time::Instant::now();
    let r = identify(&c[0], &c[1], &c[2], &opts)?;
    say!("num = {:?}", r.tf.num);
    say!("den = {:?}", r.tf.den);
    for ((n, v), s) in r.names.iter().zip(&r.values).zip(&r.std) {
        say!("  {n} = {v:.6e} +- {s:.2e}");
    }
    say!(
        "fit {:.4} % over {} samples at ts = {:.6e} s ({} model simulations, {:.2} s)",
        r.nrmse,
        c[0].len(),
        r.ts,
        r.evaluations,
        t0.elapsed().as_secs_f64()
    );
    if let Some(path) = out {
        crate::rundir::set_plant_table(path, model, &r.tf.num, &r.tf.den)
            .map_err(|e| Fail::Usage(format!("--out: {e}")))?;
        eprintln!("wrote [plant.{model}] to {}", path.display());
    }
    Ok(())
}

fn evaluate(
    prog: &str,
    config: Option<&Path>,
    src: &ParamsSource,
    contours: Option<Vec<String>>,
) -> Result<(), Fail> {
    let rc = config_for(config, src, prog)?;
    let p = load_params(src, &rc.sim, prog)?;
    let names = contours.unwrap_or_else(|| rc.optimizer.contours.clone());
    let sim = Simulator::new(&rc.sim)?;
    // Every contour is read before the first row, so a misspelt one fails
    // with nothing printed.
    let mut scenarios = Vec::with_capacity(names.len());
    for n in &names {
        // The message alone: the option is the field.
        let sc = Scenario::named(n, &rc.sim)
            .map_err(|e| Fail::Usage(format!("--contours: {}", e.message)))?;
        if scenarios.iter().any(|s: &Scenario| s.name == sc.name) {
            return Err(Fail::Usage(format!(
                "--contours: {:?} is listed twice",
                sc.name
            )));
        }
        scenarios.push(sc);
    }
    say!(
        "{:<8} {:>14} {:>12} {:>12} {:>12} {:>12} {:>18} {:>10} {:>9} {:>8}",
        "contour",
        "itae",
        "ate",
        "tesd",
        "max_sync",
        "max_error",
        "contour_error_mean",
        "du_rms_max",
        "diverged",
        "chatter"
    );
    /// One table row: name, seven metrics (the last the largest per-axis
    /// RMS du, V per sample, the number the chatter flag tests), the
    /// divergence and chatter flags.
    fn row(name: &str, v: [f64; 7], diverged: bool, chatter: bool) {
        say!(
            "{:<8} {:>14.4} {:>12.4} {:>12.4} {:>12.4} {:>12.4} {:>18.4} {:>10.4} {:>9} {:>8}",
            name,
            v[0],
            v[1],
            v[2],
            v[3],
            v[4],
            v[5],
            v[6],
            diverged,
            chatter
        );
    }
    let mut sum = [0.0f64; 7];
    let (mut any_div, mut any_chatter) = (false, false);
    for sc in &scenarios {
        let mut tr = Trace::default();
        let m = sim.run(&p, sc, Some(&mut tr))?;
        let v = [
            m.itae,
            m.ate,
            m.tesd,
            m.max_sync,
            m.max_error,
            m.contour_error_mean,
            m.effort.du_rms.into_iter().fold(0.0, f64::max),
        ];
        for (s, x) in sum.iter_mut().zip(v).take(6) {
            *s += x;
        }
        // The last column's summary is the worst contour, as chatter's is any.
        sum[6] = sum[6].max(v[6]);
        any_div |= m.diverged;
        any_chatter |= m.effort.chatter();
        row(&sc.name, v, m.diverged, m.effort.chatter());
    }
    let k = scenarios.len() as f64;
    let mut avg = sum.map(|s| s / k);
    avg[6] = sum[6];
    row("average", avg, any_div, any_chatter);
    let set = &rc.sim.plant_set;
    if set.is_on() {
        // The table is the config's own plant; the fitness a tuning saw is
        // the set's.
        let f = sim.fitness(&p.to_vector(), &scenarios)?;
        say!(
            "plant set: fitness {f:.4} ({} over {} plants; the table above is on the config's \
             plant)",
            set.aggregate.name(),
            sim.plants.len()
        );
    }
    Ok(())
}
