//! The `gantry-tune` binary, run as a user would (needs `--features cli`).
#![cfg(feature = "cli")]

use gantry_rs::rundir::{RunConfig, RunDir, DEFAULT_RUN_FILE};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_gantry-tune");

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("gantry-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn run(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn write(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

/// `gantry-tune tune --config cfg --out out [extra]` started in the background.
fn start_tune(cfg: &str, out: &Path, extra: &[&str], stdout: Stdio, stderr: Stdio) -> Child {
    let mut args = vec!["tune", "--config", cfg, "--out", out.to_str().unwrap()];
    args.extend_from_slice(extra);
    Command::new(BIN)
        .args(args)
        .stdout(stdout)
        .stderr(stderr)
        .spawn()
        .unwrap()
}

const SMALL: &str = "duration = 1.0\n[optimizer]\nalgorithm = \"gwo\"\niterations = 4\ncontours = [\"star\"]\n[optimizer.settings]\npopulation = 5\n";

#[test]
fn short_tune_writes_the_run_directory() {
    let d = tmp("short");
    let cfg = write(&d, "c.toml", SMALL);
    let out = d.join("run");
    let o = run(&[
        "tune",
        "--config",
        &cfg,
        "--out",
        out.to_str().unwrap(),
        "--json-progress",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let lines: Vec<String> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(String::from)
        .collect();
    assert_eq!(lines.len(), 5, "one JSON line per iteration");
    for (i, l) in lines.iter().enumerate() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(v["iteration"], i);
    }
    for f in [
        "config.toml",
        "history.csv",
        "best.json",
        "trace_star.csv",
        "checkpoint.json",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("best.json")).unwrap()).unwrap();
    assert_eq!(best["evaluations"], 25);
    assert!(best["params"]["ym.lambda"].is_number());
    assert!(best["metrics"]["star"]["itae"].as_f64().unwrap() > 0.0);
    // The run is reproducible from its directory alone.
    let rc = RunDir::open(&out).unwrap().read_config().unwrap();
    assert_eq!(rc.optimizer.iterations, Some(4));
    let hist = std::fs::read_to_string(out.join("history.csv")).unwrap();
    assert_eq!(hist.lines().count(), 6);
    assert!(
        hist.starts_with("iteration,evaluations,best,mean,std,abandoned,abandoned_work,best.x.ke")
    );
}

fn wait_for(path: &Path, limit: Duration) {
    let t0 = Instant::now();
    while !path.exists() {
        assert!(
            t0.elapsed() < limit,
            "timed out waiting for {}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn signal(child: &Child, sig: i32) {
    unsafe {
        libc::kill(child.id() as i32, sig);
    }
}

fn strip_wall_time(text: &str) -> serde_json::Value {
    let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
    v.as_object_mut().unwrap().remove("wall_time_s");
    v
}

#[test]
fn sigint_then_resume_equals_uninterrupted() {
    let d = tmp("resume");
    let text = "duration = 3.0\n[optimizer]\nalgorithm = \"bbo\"\niterations = 400\ncontours = [\"circle\", \"heart\"]\ncheckpoint_every = 3\n[optimizer.settings]\npopulation = 12\n";
    let cfg = write(&d, "c.toml", text);
    let a = d.join("a");
    let b = d.join("b");
    let o = run(&[
        "tune",
        "--config",
        &cfg,
        "--out",
        a.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success());

    let child = start_tune(&cfg, &b, &["--quiet"], Stdio::null(), Stdio::piped());
    wait_for(&b.join("checkpoint.json"), Duration::from_secs(60));
    signal(&child, libc::SIGINT);
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("resume"));
    assert!(!b.join("best.json").exists(), "stopped mid-way");
    let partial = std::fs::read_to_string(b.join("history.csv")).unwrap();
    assert!(partial.lines().count() < 402);

    let o = run(&["resume", b.to_str().unwrap(), "--quiet"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in ["history.csv", "trace_circle.csv", "trace_heart.csv"] {
        assert_eq!(
            std::fs::read_to_string(a.join(f)).unwrap(),
            std::fs::read_to_string(b.join(f)).unwrap(),
            "{f}"
        );
    }
    assert_eq!(
        strip_wall_time(&std::fs::read_to_string(a.join("best.json")).unwrap()),
        strip_wall_time(&std::fs::read_to_string(b.join("best.json")).unwrap())
    );
}

#[test]
fn sigterm_also_checkpoints() {
    let d = tmp("term");
    let text = "duration = 2.0\n[optimizer]\nalgorithm = \"pso\"\niterations = 100000\ncontours = [\"bow\"]\ncheckpoint_every = 0\n[optimizer.settings]\npopulation = 10\n";
    let cfg = write(&d, "c.toml", text);
    let out = d.join("r");
    let child = start_tune(
        &cfg,
        &out,
        &["--quiet", "--json-progress"],
        Stdio::piped(),
        Stdio::null(),
    );
    // Signal once the run is a few iterations in (it would run for hours).
    let mut child = child;
    let stdout = child.stdout.take().unwrap();
    let mut lines = std::io::BufRead::lines(std::io::BufReader::new(stdout));
    for _ in 0..3 {
        lines.next().unwrap().unwrap();
    }
    signal(&child, libc::SIGTERM);
    for _ in lines {}
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    let dir = RunDir::open(&out).unwrap();
    let run = dir.read_checkpoint(&dir.read_config().unwrap()).unwrap();
    assert!(!run.finished() && run.iteration > 0);
}

#[test]
fn kill_9_never_corrupts_the_checkpoint() {
    let d = tmp("kill9");
    let text = "duration = 0.5\n[optimizer]\nalgorithm = \"iwo\"\niterations = 100000\ncontours = [\"star\"]\ncheckpoint_every = 1\n[optimizer.settings]\nmax_population = 8\ninitial_population = 4\n";
    let cfg = write(&d, "c.toml", text);
    let out = d.join("r");
    let mut first = true;
    for delay in [150u64, 230, 310, 170, 410, 260, 330, 190] {
        let args: Vec<String> = if first {
            vec![
                "tune".into(),
                "--config".into(),
                cfg.clone(),
                "--out".into(),
                out.to_string_lossy().into(),
                "--quiet".into(),
            ]
        } else {
            vec![
                "resume".into(),
                out.to_string_lossy().into(),
                "--quiet".into(),
            ]
        };
        let mut child = Command::new(BIN)
            .args(&args)
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        if first {
            wait_for(&out.join("checkpoint.json"), Duration::from_secs(30));
            first = false;
        }
        std::thread::sleep(Duration::from_millis(delay));
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let dir = RunDir::open(&out).unwrap();
        let run = dir.read_checkpoint(&dir.read_config().unwrap());
        assert!(
            run.is_ok(),
            "checkpoint unreadable after kill -9: {:?}",
            run.err()
        );
    }
}

fn expect_usage_error(config: &str, needle: &str) {
    let d = tmp(&format!("bad{}", needle.len()));
    let cfg = write(&d, "c.toml", config);
    let o = run(&[
        "tune",
        "--config",
        &cfg,
        "--out",
        d.join("r").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{config}");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(needle), "{config}: {err}");
}

#[test]
fn bad_configs_exit_2_naming_the_problem() {
    expect_usage_error("tss = 1e-3\n", "did you mean `ts`");
    expect_usage_error(
        "[optimizer]\nalgoritm = \"gwo\"\n",
        "did you mean `algorithm`",
    );
    expect_usage_error("ts = \"fast\"\n", "ts");
    expect_usage_error("duration = -1.0\n", "duration");
    expect_usage_error("[oustaloup]\nwh = 5000.0\n", "oustaloup.wh");
    expect_usage_error(
        "[optimizer.settings]\npopulation = 2\n",
        "optimizer.settings.gwo.population",
    );
    expect_usage_error("[optimizer]\nalgorithm = \"aco\"\n", "optimizer.algorithm");
    expect_usage_error("ts = [\n", "invalid TOML");
    // A huge finite time limit is refused (not a panic converting it).
    expect_usage_error("[optimizer]\ntime_limit = 1e300\n", "optimizer.time_limit");
    let o = run(&["tune", "--config", "/nonexistent/c.toml"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("cannot read"));
    let o = run(&["tune"]);
    assert_eq!(o.status.code(), Some(2), "clap usage errors exit 2");
    let o = run(&["evaluate", "--preset", "paper:ACO"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown preset"));
}

#[test]
fn print_default_parses_back_to_defaults() {
    let o = run(&["config", "--print-default"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert_eq!(text, DEFAULT_RUN_FILE);
    let rc = RunConfig::from_toml(&text).unwrap();
    let d = RunConfig::resolve(gantry_rs::Config::default(), Default::default()).unwrap();
    assert_eq!(rc, d);
    let example =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/paper.toml"))
            .unwrap();
    assert_eq!(
        example, text,
        "examples/paper.toml is the commented default run file"
    );
}

#[test]
fn simulate_and_evaluate() {
    let d = tmp("sim");
    let cfg = write(&d, "c.toml", "duration = 1.0\n");
    let out = d.join("s");
    let o = run(&[
        "simulate",
        "--config",
        &cfg,
        "--preset",
        "paper:GWO",
        "--contour",
        "heart",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let trace = std::fs::read_to_string(out.join("trace_heart.csv")).unwrap();
    assert!(trace.starts_with("t,rx,ry,x,ym,ys,ex,eym,eys,esync,ux,uym,uys\n"));
    assert_eq!(trace.lines().count(), 1002);
    let m: serde_json::Value = serde_json::from_str(&String::from_utf8_lossy(&o.stdout)).unwrap();
    assert!(m["itae"].as_f64().unwrap() > 0.0);
    let params = write(
        &d,
        "p.json",
        &gantry_rs::rundir::params_json(&gantry_rs::presets::paper("GWO").unwrap()).to_string(),
    );
    let o = run(&[
        "evaluate",
        "--config",
        &cfg,
        "--params",
        &params,
        "--contours",
        "star,bow",
    ]);
    assert!(o.status.success());
    let table = String::from_utf8_lossy(&o.stdout);
    assert_eq!(table.lines().count(), 4, "{table}");
    assert!(table.contains("star") && table.contains("bow") && table.contains("average"));
    // The paper's GWO gains chatter: the table says so on every row.
    assert!(table.lines().next().unwrap().contains("chatter"), "{table}");
    assert!(
        table
            .lines()
            .skip(1)
            .all(|l| l.trim_end().ends_with("true")),
        "{table}"
    );
    let o2 = run(&[
        "evaluate",
        "--config",
        &cfg,
        "--preset",
        "paper:GWO",
        "--contours",
        "star,bow",
    ]);
    assert_eq!(o.stdout, o2.stdout, "params file and preset agree");
}

/// A long tune started in the background (quiet): the child, its run
/// directory and its run file, once its first checkpoint is written.
fn long_tune(name: &str) -> (Child, PathBuf, String) {
    let d = tmp(name);
    let text = "duration = 2.0\n[optimizer]\nalgorithm = \"gwo\"\niterations = 100000\ncontours = [\"star\"]\ncheckpoint_every = 2\n[optimizer.settings]\npopulation = 8\n";
    let cfg = write(&d, "c.toml", text);
    let out = d.join("run");
    let child = start_tune(&cfg, &out, &["--quiet"], Stdio::null(), Stdio::null());
    wait_for(&out.join("checkpoint.json"), Duration::from_secs(60));
    (child, out, cfg)
}

/// A run interrupted part-way (SIGINT after its first checkpoint): its
/// directory.
fn interrupted_run(name: &str) -> PathBuf {
    let (child, out, _) = long_tune(name);
    signal(&child, libc::SIGINT);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    out
}

#[test]
fn resume_refuses_an_edited_config_or_a_damaged_clock() {
    let out = interrupted_run("edited");
    let cfg_path = out.join("config.toml");
    let original = std::fs::read_to_string(&cfg_path).unwrap();
    for (from, to, field) in [
        (
            "contours = [\"star\"]",
            "contours = [\"circle\"]",
            "optimizer.contours",
        ),
        ("ts = 0.001", "ts = 0.0005", "ts"),
        (
            "iterations = 100000",
            "iterations = 1000",
            "optimizer.iterations",
        ),
    ] {
        assert!(original.contains(from), "{from}");
        std::fs::write(&cfg_path, original.replace(from, to)).unwrap();
        let o = run(&["resume", out.to_str().unwrap(), "--quiet"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{from}: {err}");
        assert!(
            err.contains(field) && err.contains("differs"),
            "{from}: {err}"
        );
    }
    std::fs::write(&cfg_path, &original).unwrap();
    let cp_path = out.join("checkpoint.json");
    let cp = std::fs::read_to_string(&cp_path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&cp).unwrap();
    for bad in [serde_json::json!(-5.0), serde_json::json!(1e300)] {
        v["run"]["elapsed_before"] = bad.clone();
        std::fs::write(&cp_path, v.to_string()).unwrap();
        let o = run(&["resume", out.to_str().unwrap(), "--quiet"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{bad}: {err}");
        assert!(err.contains("elapsed_before"), "{err}");
    }
}

#[test]
fn a_directory_that_is_not_a_run_is_never_written_over() {
    let d = tmp("notarun");
    let cfg = write(&d, "c.toml", SMALL);
    let mine = d.join("mine");
    std::fs::create_dir_all(&mine).unwrap();
    std::fs::write(mine.join("config.toml"), "my own notes\n").unwrap();
    let o = run(&["tune", "--config", &cfg, "--out", mine.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a run directory"));
    assert_eq!(
        std::fs::read_to_string(mine.join("config.toml")).unwrap(),
        "my own notes\n"
    );
    // An empty directory is fine.
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let o = run(&["tune", "--config", &cfg, "--out", empty.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_closed_stdout_does_not_break_the_run() {
    // `gantry-tune ... --json-progress | head -1`: the reader leaves after a
    // line; the run finishes and exits 0.
    let d = tmp("pipe");
    let cfg = write(&d, "c.toml", SMALL);
    let out = d.join("run");
    let mut child = start_tune(
        &cfg,
        &out,
        &["--json-progress"],
        Stdio::piped(),
        Stdio::piped(),
    );
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 16];
    std::io::Read::read_exact(&mut stdout, &mut first).unwrap();
    drop(stdout);
    let o = child.wait_with_output().unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(out.join("best.json").is_file());
}

#[test]
fn limits_are_checked_before_work_starts() {
    // Refused before any thread starts (it used to start them all first).
    let o = run(&["--threads", "100000", "resume", "no-such-run"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--threads: at most"));
    let o = run(&["resume", "--threads", "0", "no-such-run"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--threads: must be >= 1"));
    // A run flag where it does nothing is refused by name.
    let o = run(&["--threads", "2", "evaluate", "--preset", "paper:GWO"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("act on tune and resume only"));
    expect_usage_error(
        "[optimizer]\ncontours = [\"star\", \"star\"]\n",
        "listed twice",
    );
    expect_usage_error(
        "[optimizer.settings]\npopulation = 1000000000\n",
        "gwo.population",
    );
}

#[test]
fn one_process_writes_a_run_directory() {
    let (child, out, cfg) = long_tune("lock");
    // While it runs, neither a resume nor a second tune may write there.
    let dir = RunDir::open(&out).unwrap();
    assert!(gantry_rs::rundir::RunLock::take(&dir).is_err());
    let o = run(&["resume", out.to_str().unwrap(), "--quiet"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("another process"));
    let o = run(&["tune", "--config", &cfg, "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    signal(&child, libc::SIGINT);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130));
    // Once it has ended, however it ended, the lock is free again.
    let dir = RunDir::open(&out).unwrap();
    assert!(gantry_rs::rundir::RunLock::take(&dir).is_ok());
}

#[test]
fn resume_refuses_an_optimiser_state_no_run_can_be_in() {
    let out = interrupted_run("state");
    let cp_path = out.join("checkpoint.json");
    let original: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&cp_path).unwrap()).unwrap();
    type Edit = fn(&mut serde_json::Value);
    let cases: [(Edit, &str); 6] = [
        (
            |v| {
                v["run"]["opt"]["x"].as_array_mut().unwrap().pop();
            },
            "checkpoint.opt.x",
        ),
        (
            |v| v["run"]["opt"]["s"]["population"] = serde_json::json!(50),
            "checkpoint.opt.x",
        ),
        (
            |v| {
                for side in ["lower", "upper"] {
                    v["run"]["opt"]["b"][side]
                        .as_array_mut()
                        .unwrap()
                        .truncate(5);
                }
            },
            "checkpoint.opt.b",
        ),
        (
            |v| v["run"]["opt"]["leaders"][0]["f"] = serde_json::json!("-inf"),
            "checkpoint.opt.leaders[0].f",
        ),
        (
            |v| v["run"]["iteration"] = serde_json::json!(1_000_000_000_000_000_000u64),
            "checkpoint.iteration",
        ),
        (
            |v| v["run"]["budget"]["max_evaluations"] = serde_json::json!(7),
            "checkpoint.budget",
        ),
    ];
    for (edit, field) in cases {
        let mut v = original.clone();
        edit(&mut v);
        std::fs::write(&cp_path, v.to_string()).unwrap();
        let o = run(&["resume", out.to_str().unwrap(), "--quiet"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{field}: {err}");
        assert!(err.contains(field), "{field}: {err}");
    }
    // The untouched checkpoint passes every check.
    std::fs::write(&cp_path, original.to_string()).unwrap();
    let r = gantry_rs::rundir::DiskRun::resume(&out);
    assert!(r.is_ok(), "{:?}", r.err());
}

/// `gantry-tune --quiet tune` on a run file written into a fresh directory
/// `name`, with `extra` arguments; asserts success and returns the directory
/// and the run directory.
fn quick_tune(name: &str, run_file: &str, extra: &[&str]) -> (PathBuf, PathBuf) {
    let d = tmp(name);
    let cfg = write(&d, "c.toml", run_file);
    let out = d.join("run");
    let out_s = out.to_str().unwrap().to_string();
    let mut args = vec!["--quiet", "tune", "--config", &cfg, "--out", &out_s];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (d, out)
}

#[test]
fn a_budget_alone_and_an_algorithm_override() {
    // A run file for CMA-ES with only an evaluation budget, run as DE from
    // the command line: the population carries over, CMA-ES's own settings
    // do not, and the run spends exactly its budget.
    let (_, out) = quick_tune(
        "override",
        "duration = 0.3\n[optimizer]\nalgorithm = \"cmaes\"\nmax_evaluations = 50\n\
         contours = [\"circle\"]\n[optimizer.settings]\npopulation = 8\nsigma0 = 0.2\n",
        &["--algorithm", "de"],
    );
    let rc = RunDir::open(&out).unwrap().read_config().unwrap();
    assert_eq!(rc.optimizer.algorithm, "de");
    assert_eq!(rc.optimizer.iterations, None);
    assert_eq!(rc.optimizer.settings["population"].as_integer(), Some(8));
    assert!(!rc.optimizer.settings.contains_key("sigma0"));
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("best.json")).unwrap()).unwrap();
    assert_eq!(best["evaluations"], 50);
}

#[test]
fn tuned_scales_travel_with_the_best_parameters() {
    // A run that tunes the scales writes them into best.json; `evaluate
    // --params best.json` then runs them under any config, the same bits as
    // the gains alone under a config holding those scales.
    let (d, out) = quick_tune(
        "scales",
        "duration = 0.3\ntune_scales = true\n[optimizer]\nalgorithm = \"gwo\"\n\
         max_evaluations = 40\ncontours = [\"circle\"]\n[optimizer.settings]\npopulation = 8\n",
        &[],
    );
    let best_file = out.join("best.json");
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&best_file).unwrap()).unwrap();
    assert!(best["params"]["ys.log10_u_scale"].is_f64(), "{best}");
    assert_eq!(best["metrics"]["circle"]["itae"], best["fitness"]);
    let plain = write(&d, "plain.toml", "duration = 0.3\n");
    let with_scales = run(&[
        "evaluate",
        "--config",
        &plain,
        "--params",
        best_file.to_str().unwrap(),
        "--contours",
        "circle",
    ]);
    assert!(
        with_scales.status.success(),
        "{}",
        String::from_utf8_lossy(&with_scales.stderr)
    );
    let s = &best["scales"];
    let mut axes = String::from("duration = 0.3\n");
    for a in ["x", "ym", "ys"] {
        axes += &format!(
            "[axes.{a}]\ne_scale = {}\nde_scale = {}\nu_scale = {}\n",
            s[a]["e_scale"], s[a]["de_scale"], s[a]["u_scale"]
        );
    }
    let fixed = write(&d, "fixed.toml", &axes);
    let mut gains = best["params"].as_object().unwrap().clone();
    gains.retain(|k, _| !k.contains("log10_"));
    let gains = write(
        &d,
        "gains.json",
        &serde_json::Value::Object(gains).to_string(),
    );
    let o = run(&[
        "evaluate",
        "--config",
        &fixed,
        "--params",
        &gains,
        "--contours",
        "circle",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(with_scales.stdout, o.stdout);
    let table = String::from_utf8_lossy(&o.stdout);
    let itae = best["fitness"].as_f64().unwrap();
    // The table prints the ITAE to four decimals.
    assert!(table.contains(&format!("{itae:.4}")), "{table}\n{itae}");
}

#[test]
fn export_warns_for_a_chattering_controller_and_strict_refuses_it() {
    let d = tmp("export-strict");
    let cfg = write(&d, "paper.toml", "preset = \"paper\"\n");
    // The paper's GWO gains chatter under the paper conventions.
    let loud = d.join("loud");
    let args = |out: &Path, params: &[&str], strict: bool| {
        let mut a = vec!["export", "--config", &cfg];
        a.extend_from_slice(params);
        a.extend(["--out", out.to_str().unwrap()]);
        if strict {
            a.push("--strict");
        }
        a.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let gwo = ["--preset", "paper:GWO"];
    let o = Command::new(BIN)
        .args(args(&loud, &gwo, false))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("warning: exporting a chattering controller"),
        "{err}"
    );
    let desc = std::fs::read_to_string(loud.join("gantry_fofpid.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&desc).unwrap();
    assert_eq!(v["effort"]["chatter"], true);
    let strict = d.join("strict");
    let o = Command::new(BIN)
        .args(args(&strict, &gwo, true))
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--strict"));
    assert!(!strict.join("gantry_fofpid.h").exists(), "nothing written");
    // Small gains track slowly and smoothly: no warning, and --strict passes.
    let names = gantry_rs::controller::Layout::of(&gantry_rs::Config::default()).names();
    let body: Vec<String> = names.iter().map(|n| format!("\"{n}\": 0.1")).collect();
    let params = write(&d, "slow.json", &format!("{{{}}}", body.join(", ")));
    let smooth = d.join("smooth");
    let o = Command::new(BIN)
        .args(args(&smooth, &["--params", &params], true))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("warning"), "{err}");
    let h = std::fs::read_to_string(smooth.join("gantry_fofpid.h")).unwrap();
    assert!(h.contains("No chatter"), "{h}");
}

#[test]
fn tune_objective_flag_sets_the_run_files_objective() {
    let d = tmp("objective");
    let cfg = write(&d, "c.toml", SMALL);
    let out = d.join("run");
    let o = run(&[
        "tune",
        "--config",
        &cfg,
        "--objective",
        "effort",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let saved = std::fs::read_to_string(out.join("config.toml")).unwrap();
    let rc = RunConfig::from_toml(&saved).unwrap();
    assert_eq!(
        rc.sim.objective.kind,
        gantry_rs::objective::ObjectiveKind::Effort
    );
    // best.json's fitness is the mean objective, above the mean ITAE.
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("best.json")).unwrap()).unwrap();
    let star = &best["metrics"]["star"];
    assert_eq!(best["fitness"], star["objective"]);
    assert!(star["objective"].as_f64().unwrap() > star["itae"].as_f64().unwrap());
    assert!(
        star["du_rms_ym"].is_f64() && star["chatter"].is_boolean(),
        "{star}"
    );
    let o = run(&[
        "tune",
        "--config",
        &cfg,
        "--objective",
        "efort",
        "--out",
        d.join("bad").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--objective"));
}

#[test]
fn params_in_a_run_directory_run_under_that_runs_config() {
    let d = tmp("run-config");
    // A run under the paper conventions (not the defaults).
    let cfg = write(
        &d,
        "c.toml",
        "preset = \"paper\"\nduration = 1.0\n[optimizer]\nalgorithm = \"gwo\"\niterations = 2\ncontours = [\"circle\"]\n[optimizer.settings]\npopulation = 5\n",
    );
    let out = d.join("run");
    let o = run(&["tune", "--config", &cfg, "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let best = out.join("best.json");
    let args = |extra: &[&str]| {
        let mut a = vec![
            "evaluate",
            "--params",
            best.to_str().unwrap(),
            "--contours",
            "circle",
        ];
        a.extend_from_slice(extra);
        run(&a)
    };
    let implicit = args(&[]);
    let err = String::from_utf8_lossy(&implicit.stderr);
    assert!(implicit.status.success(), "{err}");
    assert!(err.contains("using the run's config"), "{err}");
    let run_cfg = out.join("config.toml");
    let explicit = args(&["--config", run_cfg.to_str().unwrap()]);
    assert_eq!(implicit.stdout, explicit.stdout);
    // The fitness best.json records is the table's ITAE for the circle.
    let b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&best).unwrap()).unwrap();
    let itae = b["metrics"]["circle"]["itae"].as_f64().unwrap();
    let table = String::from_utf8_lossy(&implicit.stdout);
    assert!(table.contains(&format!("{itae:.4}")), "{table}\n{itae}");
    // Under the defaults the same gains give another table.
    let defaults = write(&d, "defaults.toml", "duration = 1.0\n");
    let other = args(&["--config", &defaults]);
    assert_ne!(other.stdout, implicit.stdout);
}
