//! `rollo up`: the launcher. Starts the set as separate OS processes, pins
//! and prioritises them by the deployment, waits until all are ready, runs
//! the scenario, stops them, removes every iceoryx2 resource of its prefix,
//! and writes the run report.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use rollo_model::simulation::{Scenario, Summary, tracked_norm};
use rollo_runtime::clock::now_ns;
use rollo_runtime::config::{Deployment, PROCESSES, RunConfig};
use rollo_runtime::histogram::{Latency, Percentiles};
use rollo_runtime::lifecycle::terminating;
use rollo_runtime::record::PoseRow;
use rollo_runtime::results::ServiceResult;
use rollo_runtime::scenario::ScenarioConfig;
use serde::Serialize;

use crate::plot;

/// The deployment used when `--config` is not given (`deploy/sim.toml`).
pub const DEFAULT_DEPLOYMENT: &str = include_str!("../../../deploy/sim.toml");

/// What `rollo up` is asked to do.
#[derive(Debug, Clone)]
pub struct UpOptions {
    /// Scenario name.
    pub scenario: String,
    /// Duration (s); default the scenario's.
    pub duration: Option<f64>,
    /// Lockstep instead of real time.
    pub lockstep: bool,
    /// Deployment file; default `deploy/sim.toml` (built in).
    pub config: Option<PathBuf>,
    /// Processes to leave out.
    pub without: Vec<String>,
    /// Output folder.
    pub out: Option<PathBuf>,
    /// iceoryx2 prefix; default unique per run.
    pub prefix: Option<String>,
    /// Scenario parameter overrides.
    pub params: Vec<String>,
    /// Scenario parameter file.
    pub params_file: Option<PathBuf>,
    /// Deployment overrides `key=value` (TOML), applied after the file.
    pub set: Vec<String>,
    /// Record every service to this MCAP file.
    pub record: Option<PathBuf>,
    /// Print less.
    pub quiet: bool,
}

impl UpOptions {
    /// The defaults: the paper's trajectory scenario in real time.
    pub fn new(scenario: &str) -> Self {
        Self {
            scenario: scenario.into(),
            duration: None,
            lockstep: false,
            config: None,
            without: vec![],
            record: None,
            out: None,
            prefix: None,
            params: vec![],
            params_file: None,
            set: vec![],
            quiet: false,
        }
    }
}

/// One process in the report.
#[derive(Debug, Clone, Serialize)]
pub struct ProcessReport {
    /// Name.
    pub name: String,
    /// PID.
    pub pid: u32,
    /// Core it was pinned to (null: not pinned).
    pub core: Option<usize>,
    /// SCHED_FIFO priority in force (0: normal scheduler).
    pub priority: i32,
    /// Memory locked.
    pub memory_locked: bool,
    /// What the system refused.
    pub refused: Vec<String>,
    /// CPU time used (µs).
    pub cpu_time_us: u64,
    /// CPU time as a share of one core over the run (%).
    pub cpu_percent_of_one_core: f64,
    /// Its counters.
    pub counters: std::collections::BTreeMap<String, u64>,
}

/// Tracking figures from the plant's true state, over the axes with feedback.
#[derive(Debug, Clone, Serialize)]
pub struct Tracking {
    /// Which error components are covered (those with feedback).
    pub tracked_axes: [bool; 3],
    /// RMS of |e| over the run.
    pub rms_error: f64,
    /// |e| at the start.
    pub initial_error: f64,
    /// max |e| after the settle time (2 % band); `None` when |e| never
    /// stayed inside the band (a run too short, or too disturbed, to settle).
    pub max_error_after_settle: Option<f64>,
    /// Settle time (s).
    pub settle_time_s: Option<f64>,
    /// RMS of |e| from the settle time on: the steady tracking error.
    pub rms_error_after_settle: Option<f64>,
    /// |e| at the end.
    pub final_error: f64,
    /// |e| at 1.5 s.
    pub error_at_1_5_s: Option<f64>,
    /// min λ·n (N).
    pub min_normal_force_n: f64,
}

/// What the recorder wrote.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingReport {
    /// The MCAP file.
    pub file: String,
    /// Messages written.
    pub messages: u64,
    /// Messages missed (gaps in a publisher's sequence numbers).
    pub missed: u64,
}

/// Estimation errors against the truth (RMS and max over the rows matched).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Estimation {
    /// Rows matched by sample time.
    pub rows: usize,
    /// Centre position error |p̂ − p| (m), RMS.
    pub centre_rms_m: f64,
    /// Centre position error (m), max.
    pub centre_max_m: f64,
    /// Contact-point velocity error (m/s), RMS.
    pub contact_velocity_rms_mps: f64,
    /// Contact-point velocity error (m/s), max.
    pub contact_velocity_max_mps: f64,
    /// Orientation error angle (rad), RMS.
    pub orientation_rms_rad: f64,
    /// Orientation error angle (rad), max.
    pub orientation_max_rad: f64,
    /// ω error (rad/s), RMS.
    pub omega_rms_radps: f64,
}

/// Compares the estimates with the truth row by row (same sample times).
pub fn estimation_errors(truth: &[PoseRow], estimates: &[PoseRow]) -> Option<Estimation> {
    use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};
    let q = |r: &PoseRow| {
        UnitQuaternion::from_quaternion(Quaternion::new(r.q[0], r.q[1], r.q[2], r.q[3]))
    };
    let mut errs: Vec<[f64; 4]> = Vec::with_capacity(estimates.len());
    let mut i = 0;
    for e in estimates {
        while i < truth.len() && truth[i].t < e.t - 1e-9 {
            i += 1;
        }
        let Some(t) = truth.get(i).filter(|t| (t.t - e.t).abs() <= 1e-9) else {
            continue;
        };
        errs.push([
            (Vector3::from(e.centre) - Vector3::from(t.centre)).norm(),
            (Vector2::from(e.contact_velocity) - Vector2::from(t.contact_velocity)).norm(),
            (q(t) * q(e).inverse()).scaled_axis().norm(),
            (Vector3::from(e.omega) - Vector3::from(t.omega)).norm(),
        ]);
    }
    if errs.is_empty() {
        return None;
    }
    let rms = |k: usize| (errs.iter().map(|e| e[k] * e[k]).sum::<f64>() / errs.len() as f64).sqrt();
    let max = |k: usize| errs.iter().map(|e| e[k]).fold(0.0, f64::max);
    Some(Estimation {
        rows: errs.len(),
        centre_rms_m: rms(0),
        centre_max_m: max(0),
        contact_velocity_rms_mps: rms(1),
        contact_velocity_max_mps: max(1),
        orientation_rms_rad: rms(2),
        orientation_max_rad: max(2),
        omega_rms_radps: rms(3),
    })
}

/// The latency histograms of the report (µs).
#[derive(Debug, Clone, Serialize)]
pub struct Latencies {
    /// Controller wake-up lateness.
    pub wake: Percentiles,
    /// Controller cycle: wake → wrench published, terrain included.
    pub cycle: Percentiles,
    /// Time inside the cycle spent obtaining the terrain jet.
    pub terrain_query: Percentiles,
    /// Terrain query sent → answer published by the server.
    pub terrain_turnaround: Percentiles,
    /// IMU sample → rotor command published (at the allocator).
    pub end_to_end: Percentiles,
}

/// `report.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// Scenario.
    pub scenario: String,
    /// Lockstep or real time.
    pub lockstep: bool,
    /// The iceoryx2 prefix.
    pub prefix: String,
    /// Duration (s).
    pub duration_s: f64,
    /// Controller cycles run.
    pub cycles: u64,
    /// Cycles whose wrench request missed the plant's next tick, plus skipped cycles.
    pub deadline_misses: u64,
    /// Control period (µs).
    pub period_us: u64,
    /// Latency percentiles (µs): p50, p99, p999, p9999, max, count.
    pub latency_us: Latencies,
    /// Tracking from the true state.
    pub tracking: Tracking,
    /// The estimate against the plant's true state at the 10 ms record
    /// times; `None` when the estimator wrote no `estimates.csv` (another
    /// program in its place).
    pub estimation: Option<Estimation>,
    /// The recording, when `--record` was given: file, messages, missed.
    pub recording: Option<RecordingReport>,
    /// The processes.
    pub processes: Vec<ProcessReport>,
    /// Processes left out (`--without`).
    pub without: Vec<String>,
    /// iceoryx2 files of the prefix left after the run (must be 0).
    pub leftover_iceoryx2_files: usize,
    /// Dead nodes whose resources were cleaned.
    pub dead_nodes_cleaned: usize,
    /// The output folder.
    pub out_dir: PathBuf,
}

struct Running {
    name: String,
    child: Child,
    stdin: Option<ChildStdin>,
}

/// A prefix no other run uses.
pub fn unique_prefix() -> String {
    let n = now_ns() % 1_000_000_000;
    format!("rollo{}x{n}", std::process::id())
}

/// Applies `key=value` overrides to a deployment (TOML values); unknown keys
/// are refused with their name.
pub fn deployment_with(base: &Deployment, set: &[String]) -> Result<Deployment> {
    let mut table = toml::Table::try_from(base)?;
    for pair in set {
        let (k, v) = pair
            .split_once('=')
            .ok_or_else(|| anyhow!("--set `{pair}`: expected key=value"))?;
        let value: toml::Value = match format!("v = {v}").parse::<toml::Table>() {
            Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(v.into())),
            Err(_) => toml::Value::String(v.trim().into()),
        };
        let mut t = &mut table;
        let parts: Vec<&str> = k.trim().split('.').collect();
        for (i, p) in parts.iter().enumerate() {
            if i + 1 == parts.len() {
                t.insert((*p).to_string(), value.clone());
            } else {
                t = t
                    .entry((*p).to_string())
                    .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                    .as_table_mut()
                    .ok_or_else(|| anyhow!("--set `{pair}`: `{p}` is not a table"))?;
            }
        }
    }
    let d: Deployment = toml::Value::Table(table)
        .try_into()
        .map_err(|e| anyhow!("--set: {e}"))?;
    d.validate().map_err(|e| anyhow!("--set: {e}"))?;
    Ok(d)
}

/// Runs the set and returns its report.
pub fn up(opts: &UpOptions) -> Result<Report> {
    rollo_runtime::lifecycle::install_signal_handlers();
    let Some(preset) = Scenario::by_name(&opts.scenario) else {
        bail!(
            "--scenario `{}` is not known; choose one of {}",
            opts.scenario,
            Scenario::NAMES.join(", ")
        );
    };
    for w in &opts.without {
        if !PROCESSES.contains(&w.as_str()) {
            bail!(
                "--without `{w}`: no such process (known: {})",
                PROCESSES.join(", ")
            );
        }
    }
    let deployment = match &opts.config {
        Some(p) => Deployment::load(p)?,
        None => Deployment::parse(DEFAULT_DEPLOYMENT, "deploy/sim.toml (built in)")?,
    };
    let deployment = deployment_with(&deployment, &opts.set)?;
    let mut params = opts.params.clone();
    if let Some(d) = opts.duration {
        params.push(format!("duration={d:?}"));
    }
    let scenario_cfg = ScenarioConfig::from_scenario(&preset)
        .with_overrides(opts.params_file.as_deref(), &params)?;
    let scenario = scenario_cfg.build(&opts.scenario)?;
    let out = opts
        .out
        .clone()
        .unwrap_or_else(|| crate::sim::fresh_out_dir("up"));
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let out = out.canonicalize()?;
    let prefix = opts.prefix.clone().unwrap_or_else(unique_prefix);
    let run = RunConfig {
        prefix: prefix.clone(),
        out_dir: out.clone(),
        lockstep: opts.lockstep,
        duration_s: scenario.duration,
        scenario_name: opts.scenario.clone(),
        deployment,
        scenario: scenario_cfg.clone(),
    };
    let run_path = out.join("run.toml");
    run.save(&run_path)?;
    let stale = rollo_runtime::ipc::cleanup_dead_nodes(&prefix).unwrap_or(0);

    let mut names: Vec<&str> = PROCESSES
        .iter()
        .copied()
        .filter(|n| !opts.without.iter().any(|w| w == n))
        .collect();
    let mut children: Vec<(String, Vec<String>)> = names
        .iter()
        .map(|n| {
            let args = vec![
                "service".into(),
                n.to_string(),
                "--run".into(),
                run_path.display().to_string(),
            ];
            (n.to_string(), args)
        })
        .collect();
    if let Some(file) = &opts.record {
        // First, so it is subscribed before anything is published.
        children.insert(
            0,
            (
                "recorder".into(),
                vec![
                    "record".into(),
                    "--run".into(),
                    run_path.display().to_string(),
                    "--out".into(),
                    file.display().to_string(),
                ],
            ),
        );
        names.push("recorder");
    }
    let done_when = (opts.lockstep && names.contains(&"plant")).then_some("plant");
    let (result, stop_result) = launch(&out, &children, scenario.duration, done_when);
    let cleaned = rollo_runtime::ipc::cleanup_dead_nodes(&prefix).unwrap_or(0) + stale;
    let mut leftovers = rollo_runtime::ipc::leftover_files(&prefix);
    for f in &leftovers {
        let _ = std::fs::remove_file(f);
    }
    leftovers.retain(|f| f.exists());
    result?;
    stop_result?;
    let report = make_report(
        &run,
        &scenario,
        &names,
        &opts.without,
        leftovers.len(),
        cleaned,
    )?;
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    if !opts.quiet {
        print_report(&report);
    }
    Ok(report)
}

/// Starts `children` (name, arguments of this executable) with their logs in
/// `out`, waits for all to be READY, gives them a common epoch, and lets them
/// run for `duration_s` — or, with `done_when`, until that child exits
/// successfully — then stops them all. Returns (run result, stop result).
pub fn launch(
    out: &Path,
    children: &[(String, Vec<String>)],
    duration_s: f64,
    done_when: Option<&str>,
) -> (Result<()>, Result<()>) {
    let exe = match std::env::current_exe().context("locating the rollo executable") {
        Ok(e) => e,
        Err(e) => return (Err(e), Ok(())),
    };
    let mut running: Vec<Running> = Vec::new();
    let (ready_tx, ready_rx) = mpsc::channel::<(String, Result<u32, String>)>();
    let result = (|| -> Result<()> {
        for (name, args) in children {
            let log = std::fs::File::create(out.join(format!("{name}.log")))?;
            let mut child = Command::new(&exe)
                .args(args)
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::from(log.try_clone()?))
                .spawn()
                .with_context(|| format!("starting {name}"))?;
            let stdout = child.stdout.take().expect("piped");
            let stdin = child.stdin.take();
            let tx = ready_tx.clone();
            let n = name.clone();
            std::thread::spawn(move || forward(n, stdout, log, tx));
            running.push(Running {
                name: name.clone(),
                child,
                stdin,
            });
        }
        // Wait until every process says READY.
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut ready = 0;
        while ready < children.len() {
            let left = deadline.saturating_duration_since(Instant::now());
            match ready_rx.recv_timeout(left) {
                Ok((_, Ok(_))) => ready += 1,
                Ok((name, Err(e))) => {
                    // Give its output a moment to reach the log, then quote why.
                    std::thread::sleep(Duration::from_millis(300));
                    let log = out.join(format!("{name}.log"));
                    let why = std::fs::read_to_string(&log).unwrap_or_default();
                    let why: Vec<&str> = why.lines().filter(|l| l.contains("error")).collect();
                    bail!(
                        "{name} failed to start: {e}{}{} (see {})",
                        if why.is_empty() { "" } else { ": " },
                        why.join("; "),
                        log.display()
                    )
                }
                Err(_) => bail!("processes not ready within 20 s"),
            }
        }
        let epoch = now_ns() + 50_000_000;
        for r in running.iter_mut() {
            if let Some(stdin) = r.stdin.as_mut() {
                writeln!(stdin, "START {epoch}").with_context(|| format!("starting {}", r.name))?;
                stdin.flush()?;
            }
        }
        // Run: until the duration passed, or the `done_when` child finished.
        let end = Duration::from_nanos(epoch - now_ns().min(epoch))
            + Duration::from_secs_f64(duration_s)
            + Duration::from_millis(200);
        let started = Instant::now();
        loop {
            std::thread::sleep(Duration::from_millis(10));
            if terminating() {
                return Ok(());
            }
            for r in running.iter_mut() {
                if let Some(status) = r.child.try_wait()? {
                    if done_when == Some(r.name.as_str()) && status.success() {
                        return Ok(());
                    }
                    bail!(
                        "{} exited early ({status}); see {}/{}.log",
                        r.name,
                        out.display(),
                        r.name
                    );
                }
            }
            if done_when.is_none() && started.elapsed() >= end {
                return Ok(());
            }
        }
    })();
    let stop_result = stop_all(&mut running);
    (result, stop_result)
}

fn forward(
    name: String,
    stdout: std::process::ChildStdout,
    mut log: std::fs::File,
    tx: mpsc::Sender<(String, Result<u32, String>)>,
) {
    let mut lines = BufReader::new(stdout).lines();
    match lines.next() {
        Some(Ok(l)) if l.starts_with("READY") => {
            let pid = l
                .split_whitespace()
                .nth(2)
                .and_then(|p| p.parse().ok())
                .unwrap_or(0);
            let _ = tx.send((name, Ok(pid)));
        }
        Some(Ok(l)) => {
            let _ = tx.send((name, Err(format!("unexpected first line `{l}`"))));
        }
        _ => {
            let _ = tx.send((name, Err("exited before READY".into())));
        }
    }
    for l in lines.map_while(Result::ok) {
        let _ = writeln!(log, "{l}");
    }
}

fn stop_all(running: &mut [Running]) -> Result<()> {
    for r in running.iter_mut() {
        r.stdin.take();
        if r.child.try_wait()?.is_none() {
            // SAFETY: kill(2) on the PID of a child we own and have not reaped.
            #[allow(unsafe_code)]
            unsafe {
                libc::kill(r.child.id() as libc::pid_t, libc::SIGTERM);
            }
        }
    }
    let deadline = Instant::now() + Duration::from_secs(5);
    let mut failures = Vec::new();
    for r in running.iter_mut() {
        loop {
            match r.child.try_wait()? {
                Some(status) => {
                    if !status.success() {
                        failures.push(format!("{} exited with {status}", r.name));
                    }
                    break;
                }
                None if Instant::now() >= deadline => {
                    let _ = r.child.kill();
                    let _ = r.child.wait();
                    failures.push(format!("{} did not stop within 5 s and was killed", r.name));
                    break;
                }
                None => std::thread::sleep(Duration::from_millis(5)),
            }
        }
    }
    if failures.is_empty() {
        Ok(())
    } else {
        bail!("{}", failures.join("; "))
    }
}

fn make_report(
    run: &RunConfig,
    scenario: &Scenario,
    names: &[&str],
    without: &[String],
    leftovers: usize,
    cleaned: usize,
) -> Result<Report> {
    let out = &run.out_dir;
    let results: Vec<ServiceResult> = names
        .iter()
        .map(|n| ServiceResult::read(out, n))
        .collect::<Result<_>>()?;
    let get = |n: &str| results.iter().find(|r| r.name == n);
    let empty = ServiceResult::default();
    let ctl = get("controller").unwrap_or(&empty);
    let alloc = get("allocator").unwrap_or(&empty);
    let hist = |r: &ServiceResult, h: &str, file: &str| -> Result<Latency> {
        let l = r.latency(h);
        l.write_hgrm(&out.join(format!("{file}.hgrm")))?;
        Ok(l)
    };
    let wake = hist(ctl, "wake", "wake")?;
    let cycle = hist(ctl, "cycle", "cycle")?;
    let terrain = hist(ctl, "terrain_query", "terrain_query")?;
    let turnaround = hist(ctl, "terrain_turnaround", "terrain_turnaround")?;
    let e2e = hist(alloc, "end_to_end", "end_to_end")?;
    plot::latency_percentiles(
        &out.join("latency.svg"),
        &format!(
            "{} latency, period {} µs",
            run.scenario_name, run.deployment.period_us
        ),
        &[
            ("wake-up lateness", &wake),
            ("cycle", &cycle),
            ("terrain in cycle", &terrain),
            ("terrain turnaround", &turnaround),
            ("end to end", &e2e),
        ],
        run.deployment.period_us as f64,
    )?;
    let samples = rollo_runtime::record::read_csv(&out.join("trajectory.csv"))?;
    let tracked = scenario.law.tracked_axes();
    let summary = Summary::of(&samples, run.scenario.settle_fraction, tracked);
    let tracked_norm = |e: &nalgebra::Vector3<f64>| tracked_norm(e, tracked);
    if !samples.is_empty() {
        plot::terrain_with_path(&out.join("terrain.svg"), scenario, &samples)?;
        plot::errors(&out.join("errors.svg"), scenario, &samples)?;
    }
    let wall_s = run.duration_s;
    let processes = results
        .iter()
        .map(|r| ProcessReport {
            name: r.name.clone(),
            pid: r.pid,
            core: r.realtime.core,
            priority: r.realtime.priority,
            memory_locked: r.realtime.memory_locked,
            refused: r.realtime.refused.clone(),
            cpu_time_us: r.cpu_time_us,
            cpu_percent_of_one_core: 100.0 * r.cpu_time_us as f64 / (r.wall_time_us.max(1) as f64),
            counters: r.counters.clone(),
        })
        .collect();
    let _ = wall_s;
    Ok(Report {
        scenario: run.scenario_name.clone(),
        lockstep: run.lockstep,
        prefix: run.prefix.clone(),
        duration_s: run.duration_s,
        cycles: ctl.counters.get("cycles").copied().unwrap_or(0),
        deadline_misses: ctl.counters.get("deadline_misses").copied().unwrap_or(0),
        period_us: run.deployment.period_us,
        latency_us: Latencies {
            wake: wake.summary(),
            cycle: cycle.summary(),
            terrain_query: terrain.summary(),
            terrain_turnaround: turnaround.summary(),
            end_to_end: e2e.summary(),
        },
        tracking: Tracking {
            rms_error: summary.map_or(f64::NAN, |s| s.rms_error),
            initial_error: summary.map_or(f64::NAN, |s| s.initial_error),
            max_error_after_settle: summary
                .filter(|s| s.settle_time.is_some())
                .map(|s| s.max_error_after_settle),
            settle_time_s: summary.and_then(|s| s.settle_time),
            rms_error_after_settle: summary.and_then(|s| s.settle_time).map(|ts| {
                let after: Vec<f64> = samples
                    .iter()
                    .filter(|s| s.t >= ts - 1e-9)
                    .map(|s| tracked_norm(&s.error))
                    .collect();
                (after.iter().map(|e| e * e).sum::<f64>() / after.len().max(1) as f64).sqrt()
            }),
            final_error: summary.map_or(f64::NAN, |s| s.final_error),
            error_at_1_5_s: samples
                .iter()
                .find(|s| (s.t - 1.5).abs() < 1e-9)
                .map(|s| tracked_norm(&s.error)),
            tracked_axes: tracked,
            min_normal_force_n: summary.map_or(f64::NAN, |s| s.min_normal_force),
        },
        estimation: match (
            rollo_runtime::record::read_poses(&out.join("truth.csv")),
            rollo_runtime::record::read_poses(&out.join("estimates.csv")),
        ) {
            (Ok(t), Ok(e)) => estimation_errors(&t, &e),
            _ => None,
        },
        recording: get("recorder").map(|r| RecordingReport {
            file: r.notes.first().cloned().unwrap_or_default(),
            messages: r.counters.get("messages").copied().unwrap_or(0),
            missed: r.counters.get("missed").copied().unwrap_or(0),
        }),
        processes,
        without: without.to_vec(),
        leftover_iceoryx2_files: leftovers,
        dead_nodes_cleaned: cleaned,
        out_dir: out.clone(),
    })
}

/// Prints the report for a person: each latency against the period.
pub fn print_report(r: &Report) {
    let mode = if r.lockstep { "lockstep" } else { "real time" };
    println!(
        "rollo up: {} ({mode}), {} s, {} cycles, period {} µs, prefix {}",
        r.scenario, r.duration_s, r.cycles, r.period_us, r.prefix
    );
    let budget = r.period_us as f64;
    println!(
        "  {:<20} {:>9} {:>9} {:>9} {:>9} {:>9}   of the {budget} µs budget at p99",
        "latency (µs)", "p50", "p99", "p99.9", "p99.99", "max"
    );
    let row = |name: &str, p: &Percentiles| {
        println!(
            "  {name:<20} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1}   {:>5.1} %",
            p.p50_us,
            p.p99_us,
            p.p999_us,
            p.p9999_us,
            p.max_us,
            100.0 * p.p99_us / budget
        );
    };
    row("wake-up lateness", &r.latency_us.wake);
    row("cycle", &r.latency_us.cycle);
    row("terrain in cycle", &r.latency_us.terrain_query);
    row("terrain turnaround", &r.latency_us.terrain_turnaround);
    row("end to end", &r.latency_us.end_to_end);
    println!("  deadline misses: {}", r.deadline_misses);
    if let Some(rec) = &r.recording {
        println!(
            "  recording: {} messages, {} missed → {}",
            rec.messages, rec.missed, rec.file
        );
    }
    if let Some(e) = &r.estimation {
        println!(
            "  estimation (rms / max): centre {:.2e} / {:.2e} m, contact velocity {:.2e} / {:.2e} m/s, orientation {:.2e} / {:.2e} rad, ω rms {:.2e} rad/s",
            e.centre_rms_m,
            e.centre_max_m,
            e.contact_velocity_rms_mps,
            e.contact_velocity_max_mps,
            e.orientation_rms_rad,
            e.orientation_max_rad,
            e.omega_rms_radps
        );
    }
    println!(
        "  tracking: rms |e| {:.4e}, max |e| after settling {}, final {:.3e}, min normal force {:.3} N",
        r.tracking.rms_error,
        r.tracking
            .max_error_after_settle
            .map_or("(never settled)".to_string(), |e| format!("{e:.4e}")),
        r.tracking.final_error,
        r.tracking.min_normal_force_n
    );
    for p in &r.processes {
        let core = p.core.map_or("-".to_string(), |c| c.to_string());
        let refused = if p.refused.is_empty() {
            String::new()
        } else {
            format!("  refused: {}", p.refused.join("; "))
        };
        println!(
            "  {:<12} pid {:>7} core {core} prio {:>2} mlock {} cpu {:.2} % of a core{refused}",
            p.name,
            p.pid,
            p.priority,
            if p.memory_locked { "yes" } else { "no " },
            p.cpu_percent_of_one_core
        );
    }
    if !r.without.is_empty() {
        println!("  left out: {}", r.without.join(", "));
    }
    println!("  iceoryx2 files left: {}", r.leftover_iceoryx2_files);
    println!(
        "  wrote {}/{{report.json, *.hgrm, latency.svg, trajectory.csv, truth.csv, estimates.csv, terrain.svg, errors.svg}}",
        r.out_dir.display()
    );
}

/// Writes the run file a set started by hand or by systemd reads
/// (`rollo run-file`): the deployment `config` (default `deploy/sim.toml`),
/// the scenario, the prefix. Returns its path (`out/run.toml`).
pub fn write_run_file(
    config: Option<&Path>,
    scenario: &str,
    prefix: &str,
    out: &Path,
    duration_s: f64,
) -> Result<PathBuf> {
    let deployment = match config {
        Some(p) => Deployment::load(p)?,
        None => Deployment::parse(DEFAULT_DEPLOYMENT, "deploy/sim.toml (built in)")?,
    };
    let preset = Scenario::by_name(scenario).ok_or_else(|| {
        anyhow!(
            "--scenario `{scenario}` is not known; choose one of {}",
            Scenario::NAMES.join(", ")
        )
    })?;
    let scenario_cfg = ScenarioConfig::from_scenario(&preset)
        .with_overrides(None, &[format!("duration={duration_s:?}")])?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let out = out.canonicalize()?;
    let run = RunConfig {
        prefix: prefix.into(),
        out_dir: out.clone(),
        lockstep: false,
        duration_s,
        scenario_name: scenario.into(),
        deployment,
        scenario: scenario_cfg,
    };
    run.scenario()?;
    let path = out.join("run.toml");
    run.save(&path)?;
    Ok(path)
}
