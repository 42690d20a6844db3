//! `gantry-tune`: headless tuning runs with TOML configs, progress,
//! checkpoints and resume. Exit codes: 0 done, 2 bad config or arguments,
//! 130 interrupted (checkpoint written), 1 other failure.

use clap::{Args, Parser, Subcommand};
use gantry_rs::optim::nonfinite::F;
use gantry_rs::optim::{
    Algorithm, Flow, Horizon, Observer, Outcome, Problem, Record, Run, Settings,
};
use gantry_rs::rundir::{
    metrics_json, params_from_json, read_text, write_atomic, DiskRun, RunConfig, RunDir,
    DEFAULT_RUN_FILE,
};
use gantry_rs::tuning::GantryProblem;
use gantry_rs::{Config, ErrorKind, Params, Scenario, Simulator, Trace};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "gantry-tune",
    version,
    about = "Headless FOFPID gantry tuning (gantry_rs)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
    /// No progress bar.
    #[arg(long, global = true)]
    quiet: bool,
    /// Print one JSON line per iteration on stdout.
    #[arg(long, global = true)]
    json_progress: bool,
    /// Worker threads for the population evaluation (default: all cores).
    #[arg(long, global = true)]
    threads: Option<usize>,
}

#[derive(Args)]
#[group(required = true, multiple = false)]
struct ParamsSource {
    /// JSON file of parameters by name (or a best.json).
    #[arg(long)]
    params: Option<PathBuf>,
    /// A paper preset: paper:PSO, paper:IWO, paper:BBO or paper:GWO.
    #[arg(long)]
    preset: Option<String>,
}

#[derive(Subcommand)]
enum Cmd {
    /// Tune the 18 (19) parameters; writes a run directory.
    Tune {
        #[arg(long)]
        config: PathBuf,
        /// Override [optimizer].algorithm.
        #[arg(long)]
        algorithm: Option<String>,
        /// Override [optimizer].seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override [objective].kind: itae (the paper's), effort or
        /// constrained (docs/objectives.md).
        #[arg(long)]
        objective: Option<String>,
        /// Run directory (default: runs/<algorithm>-seed<seed>).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Simulate one contour; writes trace_<contour>.csv and metrics_<contour>.json.
    Simulate {
        /// Run file or config TOML (default: the config.toml of the run
        /// directory holding --params, else the defaults).
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        source: ParamsSource,
        #[arg(long)]
        contour: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Print the per-contour metrics table of a parameter set.
    Evaluate {
        /// Run file or config TOML (default: the config.toml of the run
        /// directory holding --params, else the defaults).
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        source: ParamsSource,
        /// Contours (default: the config's [optimizer].contours).
        #[arg(long, value_delimiter = ',')]
        contours: Option<Vec<String>>,
    },
    /// Continue an interrupted run from its checkpoint.
    Resume { dir: PathBuf },
    /// Fit a transfer function to a measured experiment (a CSV of time in
    /// s, input in V, output) by output error; prints the model with its
    /// uncertainty and writes the run file's [plant.<model>] table.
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
        #[arg(long, default_value_t = 1.0)]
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
        /// Write [plant.<model>] to this TOML file; an existing run file keeps
        /// everything else (comments included) and gets the table replaced or
        /// added.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Write the controller of a parameter set as C99 (<name>.h, <name>.c),
    /// a JSON description of every coefficient (<name>.json) and a program
    /// that replays recorded samples through it (<name>_replay.c).
    Export {
        /// Run file or config TOML (default: the config.toml of the run
        /// directory holding --params, else the defaults).
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        source: ParamsSource,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// The C symbols' prefix and the files' stem.
        #[arg(long, default_value = "gantry_fofpid")]
        name: String,
        /// Refuse (exit 2, nothing written) a controller that chatters or
        /// diverges on the paper's contours; without it, a warning.
        #[arg(long)]
        strict: bool,
    },
    /// Config helpers.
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

impl From<gantry_rs::Error> for Fail {
    fn from(e: gantry_rs::Error) -> Fail {
        match e.kind {
            ErrorKind::Io => Fail::Other(format!("cannot write {}: {}", e.field, e.message)),
            _ => Fail::Usage(e.to_string()),
        }
    }
}

fn io(e: std::io::Error, what: &Path) -> Fail {
    Fail::Other(format!("cannot write {}: {e}", what.display()))
}

struct Ui {
    quiet: bool,
    json: bool,
    stop: Arc<AtomicBool>,
}

/// A line on stdout; a closed stdout (the reader has gone, as `| head`
/// does) is not an error: the output stops, the command goes on.
macro_rules! say {
    ($($arg:tt)*) => {{
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, $($arg)*).and_then(|_| out.flush());
    }};
}

/// Most worker threads `--threads` accepts (starting many thousands takes
/// minutes and helps nothing).
const MAX_THREADS: usize = 1024;

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Some(n) = cli.threads {
        if n > MAX_THREADS {
            eprintln!("error: --threads: at most {MAX_THREADS}, got {n}");
            return ExitCode::from(2);
        }
        if n == 0
            || rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build_global()
                .is_err()
        {
            eprintln!("error: --threads: must be >= 1, got {n}");
            return ExitCode::from(2);
        }
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let s = stop.clone();
        // SIGINT and SIGTERM set the flag; the run stops after the current
        // iteration and writes its checkpoint.
        let _ = ctrlc::set_handler(move || s.store(true, Ordering::SeqCst));
    }
    let ui = Ui {
        quiet: cli.quiet,
        json: cli.json_progress,
        stop,
    };
    let r = match cli.cmd {
        Cmd::Tune {
            config,
            algorithm,
            seed,
            objective,
            out,
        } => tune(&ui, &config, algorithm, seed, objective, out),
        Cmd::Simulate {
            config,
            source,
            contour,
            out,
        } => simulate(config.as_deref(), &source, &contour, &out),
        Cmd::Evaluate {
            config,
            source,
            contours,
        } => evaluate(config.as_deref(), &source, contours),
        Cmd::Resume { dir } => resume(&ui, &dir),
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
            name,
            strict,
        } => export(config.as_deref(), &source, &out, &name, strict),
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
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(Fail::Usage(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(2)
        }
        Err(Fail::Interrupted) => ExitCode::from(130),
        Err(Fail::Other(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(1)
        }
    }
}

fn load_run_config(path: Option<&Path>) -> Result<RunConfig, Fail> {
    match path {
        Some(p) => Ok(RunConfig::from_toml(&read_text(p, "--config")?)?),
        None => Ok(RunConfig::resolve(Config::default(), Default::default())?),
    }
}

/// The run file of a command that takes parameters: `--config` when given;
/// else, for `--params` inside a run directory (a `config.toml` beside the
/// parameters file), that run's config, said on stderr, since the
/// parameters were tuned under it; else the defaults.
fn config_for(config: Option<&Path>, src: &ParamsSource) -> Result<RunConfig, Fail> {
    if config.is_none() {
        let beside = src
            .params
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

fn load_params(src: &ParamsSource) -> Result<Params, Fail> {
    if let Some(p) = &src.params {
        return Ok(params_from_json(&read_text(p, "--params")?, "--params")?);
    }
    let name = src.preset.as_deref().unwrap_or_default();
    Ok(gantry_rs::presets::paper(name)?)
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
        rc.sim.objective.kind = gantry_rs::objective::ObjectiveKind::parse(&kind)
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
        self.open = writeln!(out, "{line}").and_then(|_| out.flush()).is_ok();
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
        Outcome::Finished => Ok(()),
        Outcome::Interrupted => {
            eprintln!(
                "interrupted after iteration {}; checkpoint written. Continue with: gantry-tune resume {}",
                disk.run.iteration.saturating_sub(1),
                disk.dir.path.display()
            );
            Err(Fail::Interrupted)
        }
    }
}

fn simulate(
    config: Option<&Path>,
    src: &ParamsSource,
    contour: &str,
    out: &Path,
) -> Result<(), Fail> {
    let rc = config_for(config, src)?;
    let p = load_params(src)?;
    let sim = Simulator::new(&rc.sim)?;
    let sc = Scenario::named(contour, &rc.sim)?;
    let mut tr = Trace::default();
    let m = sim.run(&p, &sc, Some(&mut tr))?;
    let dir = RunDir::create(out).map_err(|e| io(e, out))?;
    dir.write_trace(contour, &tr)
        .map_err(|e| io(e, &dir.file(&format!("trace_{contour}.csv"))))?;
    let mj = serde_json::to_string_pretty(&metrics_json(&m)).unwrap_or_default();
    let mpath = dir.file(&format!("metrics_{contour}.json"));
    gantry_rs::rundir::write_atomic(&mpath, mj.as_bytes()).map_err(|e| io(e, &mpath))?;
    say!("{mj}");
    Ok(())
}

fn export(
    config: Option<&Path>,
    src: &ParamsSource,
    out: &Path,
    name: &str,
    strict: bool,
) -> Result<(), Fail> {
    let rc = config_for(config, src)?;
    let p = load_params(src)?;
    let sim = Simulator::new(&rc.sim)?;
    let e = gantry_rs::export::export(&sim, &p, name)?;
    if let Some(why) = &e.effort.not_deployable {
        if strict {
            return Err(Fail::Usage(format!(
                "export --strict: refusing a {why}; nothing written"
            )));
        }
        eprintln!("warning: exporting a {why}");
    }
    std::fs::create_dir_all(out).map_err(|e| io(e, out))?;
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

/// The named columns of a CSV file with a header line, as numbers.
fn read_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>, Fail> {
    let text = read_text(path, "data")?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(Fail::Usage(format!("data: {} is empty", path.display())));
    };
    let head: Vec<String> = header
        .split(',')
        .map(|h| h.trim().trim_matches('"').to_string())
        .collect();
    let mut idx = Vec::new();
    for (key, n) in ["t", "u", "y"].iter().zip(names) {
        match head.iter().position(|h| h == n) {
            Some(i) => idx.push(i),
            None => {
                return Err(Fail::Usage(format!(
                    "--columns: {key}: no column {n:?} in {}; the data has {head:?}",
                    path.display()
                )))
            }
        }
    }
    let mut cols = vec![Vec::new(); names.len()];
    for (k, line) in lines {
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        for (c, &i) in idx.iter().enumerate() {
            let cell = cells.get(i).copied().unwrap_or("");
            let v: f64 = cell.trim_matches('"').parse().map_err(|_| {
                Fail::Usage(format!(
                    "data: {} line {}: column {:?}: cannot read {cell:?} as a number",
                    path.display(),
                    k + 1,
                    names[c]
                ))
            })?;
            cols[c].push(v);
        }
    }
    Ok(cols)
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
    use gantry_rs::identify::{identify, Offset, Options, Structure};
    const MODELS: [&str; 5] = ["x", "mm", "ms", "ss", "sm"];
    if !MODELS.contains(&model) {
        return Err(Fail::Usage(format!(
            "--model: must be one of {}, got {model:?}",
            MODELS.join(", ")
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
        let table = format!(
            "[plant.{model}]\nnum = {:?}\nden = {:?}\n",
            r.tf.num, r.tf.den
        );
        let text = match std::fs::read_to_string(path) {
            Ok(old) => with_table(&old, &format!("[plant.{model}]"), &table),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => table,
            Err(e) => {
                return Err(Fail::Usage(format!(
                    "--out: cannot read {}: {e}",
                    path.display()
                )))
            }
        };
        // The file must still be a run file: nothing is written otherwise.
        RunConfig::from_toml(&text).map_err(|e| {
            Fail::Usage(format!(
                "--out: {} would not be a valid run file with [plant.{model}] in it ({e}); \
                 left unchanged",
                path.display()
            ))
        })?;
        write_atomic(path, text.as_bytes()).map_err(|e| io(e, path))?;
        eprintln!("wrote [plant.{model}] to {}", path.display());
    }
    Ok(())
}

/// `text` with the TOML table that starts at the line `header` replaced by
/// `table` (up to the next table header), or with `table` appended when
/// there is none; every other line, comments included, is kept.
fn with_table(text: &str, header: &str, table: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let Some(start) = lines.iter().position(|l| l.trim() == header) else {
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
    // Blank lines and comments before the next table belong to it.
    while end > start + 1 && {
        let l = lines[end - 1].trim();
        l.is_empty() || l.starts_with('#')
    } {
        end -= 1;
    }
    let mut out = String::new();
    for l in &lines[..start] {
        out.push_str(l);
        out.push('\n');
    }
    out.push_str(table);
    if end < lines.len() {
        for l in &lines[end..] {
            out.push_str(l);
            out.push('\n');
        }
    }
    out
}

fn evaluate(
    config: Option<&Path>,
    src: &ParamsSource,
    contours: Option<Vec<String>>,
) -> Result<(), Fail> {
    let rc = config_for(config, src)?;
    let p = load_params(src)?;
    let names = contours.unwrap_or_else(|| rc.optimizer.contours.clone());
    let sim = Simulator::new(&rc.sim)?;
    say!(
        "{:<8} {:>14} {:>12} {:>12} {:>12} {:>12} {:>12} {:>10} {:>9} {:>8}",
        "contour",
        "itae",
        "ate",
        "tesd",
        "max_sync",
        "max_error",
        "ce_mean",
        "du_rms",
        "diverged",
        "chatter"
    );
    /// One table row: name, seven metrics (the last the RMS du in V per
    /// sample), the divergence and chatter flags.
    fn row(name: &str, v: [f64; 7], diverged: bool, chatter: bool) {
        say!(
            "{:<8} {:>14.4} {:>12.4} {:>12.4} {:>12.4} {:>12.4} {:>12.4} {:>10.4} {:>9} {:>8}",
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
    for n in &names {
        let sc = Scenario::named(n, &rc.sim)?;
        let mut tr = Trace::default();
        let m = sim.run(&p, &sc, Some(&mut tr))?;
        let v = [
            m.itae,
            m.ate,
            m.tesd,
            m.max_sync,
            m.max_error,
            m.contour_error_mean,
            m.effort.du_rms_all,
        ];
        for (s, x) in sum.iter_mut().zip(v) {
            *s += x;
        }
        any_div |= m.diverged;
        any_chatter |= m.effort.chatter();
        row(n, v, m.diverged, m.effort.chatter());
    }
    let k = names.len() as f64;
    row("average", sum.map(|s| s / k), any_div, any_chatter);
    Ok(())
}
