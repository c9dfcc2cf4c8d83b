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
    /// `kill -9` of process `name` at `t` s after the start (real time).
    pub kill: Vec<(String, f64)>,
    /// A TOML file of `[[faults]]` to add to the deployment's.
    pub faults: Option<PathBuf>,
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
            kill: vec![],
            faults: None,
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
    /// Processes that died while the set ran, and what followed.
    pub faults: Vec<FaultRecord>,
    /// Restarts (count).
    pub restarts: usize,
    /// Inputs refused by their receivers, `process/input/reason` → count
    /// (non-zero only; sequence gaps are counted apart, they refuse nothing).
    pub inputs_rejected: std::collections::BTreeMap<String, u64>,
    /// Their sum (count).
    pub inputs_rejected_total: u64,
    /// Samples lost upstream (sequence gaps), `process/input` → count.
    pub sequence_gaps: std::collections::BTreeMap<String, u64>,
    /// Messages corrupted by `[[faults]]` injection, per process (count).
    pub faults_injected: std::collections::BTreeMap<String, u64>,
    /// The output folder.
    pub out_dir: PathBuf,
}

struct Running {
    name: String,
    child: Child,
    stdin: Option<ChildStdin>,
    /// A pidfd of the child (readable once it ended), or -1.
    pidfd: i32,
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

/// The `[[faults]]` of a TOML file (nothing else in it); errors name the
/// file, line and key.
pub fn load_faults(path: &Path) -> Result<Vec<rollo_runtime::faults::FaultSpec>> {
    #[derive(serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        faults: Vec<rollo_runtime::faults::FaultSpec>,
    }
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let f: File = toml::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    for (i, spec) in f.faults.iter().enumerate() {
        spec.validate(i)
            .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    }
    Ok(f.faults)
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
    let mut deployment = deployment_with(&deployment, &opts.set)?;
    if let Some(f) = &opts.faults {
        deployment.faults.extend(load_faults(f)?);
    }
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
    // A plant state left by an earlier run in this folder is not this run's.
    let _ = std::fs::remove_file(rollo_plant::Resume::path(&out));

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
    // In lockstep there is no supervision node: make the node counter
    // owner-only before the processes open the domain all the same.
    let counter = if opts.lockstep {
        let n = rollo_runtime::ipc::SetNode::new(&prefix, "launcher")?;
        restrict_global_counter(&prefix);
        Some(n)
    } else {
        None
    };
    let supervise = (!opts.lockstep).then(|| Supervise {
        prefix: prefix.clone(),
        policy: run.deployment.supervisor.clone(),
        period_ns: run.period_ns(),
        kills: opts.kill.clone(),
        out: out.clone(),
    });
    let (result, stop_result) = launch(
        &out,
        &children,
        scenario.duration,
        done_when,
        supervise.as_ref(),
    );
    drop(counter);
    let cleaned = rollo_runtime::ipc::cleanup_dead_nodes(&prefix).unwrap_or(0) + stale;
    let mut leftovers = rollo_runtime::ipc::leftover_files(&prefix);
    for f in &leftovers {
        let _ = std::fs::remove_file(f);
    }
    leftovers.retain(|f| f.exists());
    let faults = result?;
    stop_result?;
    let mut report = make_report(
        &run,
        &scenario,
        &names,
        &opts.without,
        leftovers.len(),
        cleaned,
    )?;
    report.restarts = faults.iter().filter(|f| f.restarted).count();
    report.faults = faults;
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&report)? + "\n",
    )?;
    if !opts.quiet {
        print_report(&report);
    }
    Ok(report)
}

/// What the launcher does while the set runs (real time): restart dead
/// processes by the deployment's policy, inject `kill -9`s, watch the rotor
/// commands to time the safe output and the resumption of control.
#[derive(Debug, Clone)]
pub struct Supervise {
    /// The set's prefix.
    pub prefix: String,
    /// The restart policy.
    pub policy: rollo_runtime::config::SupervisorConfig,
    /// Control period (ns).
    pub period_ns: u64,
    /// `kill -9` of process `name` at `t` seconds after the start.
    pub kills: Vec<(String, f64)>,
    /// The run folder, where a restarted plant finds its state.
    pub out: PathBuf,
}

/// One death of a process, and what followed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FaultRecord {
    /// Process name.
    pub process: String,
    /// Its PID.
    pub pid: u32,
    /// How it ended (`signal: 9 (SIGKILL)`, `exit status: 1`, …).
    pub status: String,
    /// When the launcher sent SIGKILL (ns, CLOCK_MONOTONIC), if it injected the death.
    pub killed_ns: Option<u64>,
    /// When the launcher saw it dead (ns).
    pub detected_ns: u64,
    /// Detection delay (µs) after the kill; `None` for a death the launcher did not cause.
    pub detection_us: Option<f64>,
    /// Detection delay in control periods (count, rounded up).
    pub detection_cycles: Option<u64>,
    /// Dead iceoryx2 nodes whose resources were removed (count).
    pub dead_nodes_cleaned: usize,
    /// The first rotor command with the safe output after the death: its
    /// delay (µs) after the death (kill, or detection if not injected).
    pub safe_output_after_us: Option<f64>,
    /// Rotor commands with the safe output until control resumed (count).
    pub safe_outputs: u64,
    /// Whether it was restarted.
    pub restarted: bool,
    /// The new PID.
    pub new_pid: Option<u32>,
    /// Death to the new process's READY (µs).
    pub restart_us: Option<f64>,
    /// Death to the first rotor command without the safe output published
    /// after the restart (µs): control resumed.
    pub control_resumed_after_us: Option<f64>,
    /// The same in control periods (count, rounded up).
    pub control_resumed_after_cycles: Option<u64>,
    /// When the new process was READY (ns), internal.
    #[serde(skip)]
    ready_ns: Option<u64>,
}

impl FaultRecord {
    fn origin_ns(&self) -> u64 {
        self.killed_ns.unwrap_or(self.detected_ns)
    }
}

/// A rotor command published at `at` (ns), with the safe output or not,
/// as evidence for the open faults: the first safe output after a death,
/// and the first command without it after the restarted process was ready.
fn attribute(faults: &mut [FaultRecord], at: u64, safe: bool, period_ns: u64) {
    for f in faults
        .iter_mut()
        .filter(|f| f.control_resumed_after_us.is_none())
    {
        if at < f.origin_ns() {
            continue;
        }
        if safe {
            f.safe_outputs += 1;
            f.safe_output_after_us
                .get_or_insert((at - f.origin_ns()) as f64 / 1e3);
        } else if f.ready_ns.is_some_and(|r| at > r) {
            f.control_resumed_after_us = Some((at - f.origin_ns()) as f64 / 1e3);
            f.control_resumed_after_cycles = Some((at - f.origin_ns()).div_ceil(period_ns));
        }
    }
}

fn pidfd(pid: u32) -> i32 {
    // SAFETY: pidfd_open(2) on a PID of a child we own and have not reaped;
    // it returns a new descriptor or -1.
    #[allow(unsafe_code)]
    unsafe {
        libc::syscall(libc::SYS_pidfd_open, pid as libc::pid_t, 0) as i32
    }
}

fn close_fd(fd: i32) {
    if fd >= 0 {
        // SAFETY: closing a descriptor this process opened and owns.
        #[allow(unsafe_code)]
        unsafe {
            libc::close(fd);
        }
    }
}

/// Blocks until one of `fds` is readable (a child ended) or `timeout`;
/// returns the indices of those readable.
fn wait_for_exit(fds: &[i32], timeout: Duration) -> Vec<usize> {
    let mut p: Vec<libc::pollfd> = fds
        .iter()
        .map(|&fd| libc::pollfd {
            fd,
            events: libc::POLLIN,
            revents: 0,
        })
        .collect();
    let ms = timeout.as_millis().min(i32::MAX as u128) as i32;
    // SAFETY: poll(2) on an array of pollfd we own, of the length given.
    #[allow(unsafe_code)]
    let n = unsafe { libc::poll(p.as_mut_ptr(), p.len() as libc::nfds_t, ms) };
    if n <= 0 {
        return vec![];
    }
    p.iter()
        .enumerate()
        .filter(|(_, q)| q.revents != 0)
        .map(|(i, _)| i)
        .collect()
}

fn write_pids(out: &Path, running: &[Running]) {
    let text: String = running
        .iter()
        .map(|r| format!("{} {}\n", r.name, r.child.id()))
        .collect();
    let tmp = out.join("pids.tmp");
    if std::fs::write(&tmp, text).is_ok() {
        let _ = std::fs::rename(tmp, out.join("pids"));
    }
}

fn spawn_child(
    exe: &Path,
    out: &Path,
    name: &str,
    args: &[String],
    ready_tx: &mpsc::Sender<(String, Result<u32, String>)>,
    append: bool,
) -> Result<Running> {
    let log = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .append(append)
        .truncate(!append)
        .open(out.join(format!("{name}.log")))?;
    let mut child = Command::new(exe)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::from(log.try_clone()?))
        .spawn()
        .with_context(|| format!("starting {name}"))?;
    let stdout = child.stdout.take().expect("piped");
    let stdin = child.stdin.take();
    let tx = ready_tx.clone();
    let n = name.to_string();
    std::thread::spawn(move || forward(n, stdout, log, tx));
    let fd = pidfd(child.id());
    Ok(Running {
        name: name.to_string(),
        child,
        stdin,
        pidfd: fd,
    })
}

/// Starts `children` (name, arguments of this executable) with their logs in
/// `out`, waits for all to be READY, gives them a common epoch, and lets them
/// run for `duration_s` — or, with `done_when`, until that child exits
/// successfully — then stops them all. With `supervise`, a process that dies
/// is detected at once (a pidfd per child, blocking poll), its iceoryx2
/// resources are cleaned and it is restarted by the policy. Returns (run
/// result with the deaths seen, stop result).
pub fn launch(
    out: &Path,
    children: &[(String, Vec<String>)],
    duration_s: f64,
    done_when: Option<&str>,
    supervise: Option<&Supervise>,
) -> (Result<Vec<FaultRecord>>, Result<()>) {
    let exe = match std::env::current_exe().context("locating the rollo executable") {
        Ok(e) => e,
        Err(e) => return (Err(e), Ok(())),
    };
    let mut running: Vec<Running> = Vec::new();
    let (ready_tx, ready_rx) = mpsc::channel::<(String, Result<u32, String>)>();
    let mut faults: Vec<FaultRecord> = Vec::new();
    let result = (|| -> Result<()> {
        // First, the launcher's own node: it watches the rotor commands (safe
        // output, resumption) and the true state (a restarted plant's state).
        let watch = match supervise {
            Some(s) => {
                let node = rollo_runtime::ipc::SetNode::new(&s.prefix, "launcher")?;
                restrict_global_counter(&s.prefix);
                let rotors = node.recording_subscriber::<rollo_interfaces::RotorCommand>(
                    rollo_interfaces::topics::ROTORS,
                )?;
                let truth = node.recording_subscriber::<rollo_interfaces::TrueState>(
                    rollo_interfaces::topics::TRUTH,
                )?;
                Some((node, rotors, truth))
            }
            None => None,
        };
        for (name, args) in children {
            running.push(spawn_child(&exe, out, name, args, &ready_tx, false)?);
        }
        write_pids(out, &running);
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
        let end_ns = epoch + (duration_s * 1e9) as u64 + 200_000_000;
        let mut kills: Vec<(String, u64)> = supervise
            .map(|s| {
                s.kills
                    .iter()
                    .map(|(n, t)| (n.clone(), epoch + (t * 1e9) as u64))
                    .collect()
            })
            .unwrap_or_default();
        let mut pending_kills: Vec<(String, u64)> = Vec::new();
        let mut restarts: Vec<(String, u64)> = Vec::new();
        let mut restarted: std::collections::BTreeMap<String, u32> = Default::default();
        let mut last_truth: Option<rollo_interfaces::TrueState> = None;
        let mut recent: std::collections::VecDeque<(u64, bool)> =
            std::collections::VecDeque::with_capacity(4096);
        let period_ns = supervise.map_or(1_000_000, |s| s.period_ns);
        loop {
            let now = now_ns();
            let next_event = kills
                .iter()
                .map(|k| k.1)
                .chain(restarts.iter().map(|r| r.1))
                .chain((done_when.is_none()).then_some(end_ns))
                .min()
                .unwrap_or(u64::MAX);
            let timeout = Duration::from_nanos(next_event.saturating_sub(now).min(20_000_000));
            let fds: Vec<i32> = running.iter().map(|r| r.pidfd).collect();
            let exited = wait_for_exit(&fds, timeout);
            if terminating() {
                return Ok(());
            }
            let now = now_ns();
            // Observe the rotor commands and the true state.
            if let Some((_, rotors, truth)) = &watch {
                while let Some(t) = truth.receive().context("receiving true state")? {
                    last_truth = Some(*t);
                }
                while let Some(c) = rotors.receive().context("receiving rotor command")? {
                    let safe = c.flags & rollo_interfaces::rotor_flags::SAFE_OUTPUT != 0;
                    let at = c.header.publish_ns;
                    attribute(&mut faults, at, safe, period_ns);
                    // Kept for a death detected after its first commands:
                    // the kernel's teardown can outlast a staleness bound.
                    if recent.len() == recent.capacity() {
                        recent.pop_front();
                    }
                    recent.push_back((at, safe));
                }
            }
            // Deaths.
            for i in exited {
                let r = &mut running[i];
                let Some(status) = r.child.try_wait()? else {
                    continue;
                };
                close_fd(r.pidfd);
                r.pidfd = -1;
                if done_when == Some(r.name.as_str()) && status.success() {
                    return Ok(());
                }
                let Some(s) = supervise else {
                    bail!(
                        "{} exited early ({status}); see {}/{}.log",
                        r.name,
                        out.display(),
                        r.name
                    );
                };
                let killed_ns = pending_kills
                    .iter()
                    .position(|k| k.0 == r.name)
                    .map(|k| pending_kills.remove(k).1);
                let mut f = FaultRecord {
                    process: r.name.clone(),
                    pid: r.child.id(),
                    status: status.to_string(),
                    killed_ns,
                    detected_ns: now,
                    ..FaultRecord::default()
                };
                if let Some(k) = killed_ns {
                    f.detection_us = Some(now.saturating_sub(k) as f64 / 1e3);
                    f.detection_cycles = Some(now.saturating_sub(k).div_ceil(s.period_ns));
                }
                f.dead_nodes_cleaned = rollo_runtime::ipc::cleanup_dead_nodes(&s.prefix)?;
                let n = restarted.entry(r.name.clone()).or_default();
                let allowed = s.policy.restart == rollo_runtime::config::RestartPolicy::OnFailure
                    && *n < s.policy.max_restarts;
                let name = r.name.clone();
                faults.push(f);
                let k = faults.len() - 1;
                for &(at, safe) in &recent {
                    attribute(&mut faults[k..], at, safe, period_ns);
                }
                if !allowed {
                    bail!(
                        "{name} died ({status}) and the restart policy ({:?}, {} restarts of at most {}) does not restart it; the set was stopped (see {}/{name}.log)",
                        s.policy.restart,
                        n,
                        s.policy.max_restarts,
                        out.display()
                    );
                }
                *n += 1;
                restarts.push((name, now + s.policy.restart_delay_ms * 1_000_000));
            }
            // Restarts due.
            let now = now_ns();
            let (due, later): (Vec<_>, Vec<_>) = restarts.into_iter().partition(|r| r.1 <= now);
            restarts = later;
            for (name, _) in due {
                let s = supervise.expect("restarts only when supervising");
                if name == "plant"
                    && let Some(t) = &last_truth
                {
                    let resume = rollo_plant::Resume::of(t);
                    std::fs::write(
                        rollo_plant::Resume::path(&s.out),
                        serde_json::to_string(&resume)?,
                    )?;
                }
                let args = &children
                    .iter()
                    .find(|c| c.0 == name)
                    .expect("a child of the set")
                    .1;
                let i = running
                    .iter()
                    .position(|r| r.name == name)
                    .expect("running");
                running[i] = spawn_child(&exe, out, &name, args, &ready_tx, true)?;
                write_pids(out, &running);
                let deadline = Instant::now() + Duration::from_secs(20);
                loop {
                    match ready_rx.recv_timeout(deadline.saturating_duration_since(Instant::now()))
                    {
                        Ok((n, Ok(pid))) if n == name => {
                            let ready = now_ns();
                            if let Some(f) = faults.iter_mut().rev().find(|f| f.process == name) {
                                f.restarted = true;
                                f.new_pid = Some(pid);
                                f.ready_ns = Some(ready);
                                f.restart_us = Some((ready - f.detected_ns) as f64 / 1e3);
                            }
                            break;
                        }
                        Ok((n, Err(e))) if n == name => bail!("restarting {name}: {e}"),
                        Ok(_) => continue,
                        Err(_) => bail!("restarting {name}: not ready within 20 s"),
                    }
                }
                let r = &mut running[i];
                if let Some(stdin) = r.stdin.as_mut() {
                    writeln!(stdin, "START {epoch}")
                        .with_context(|| format!("starting {}", r.name))?;
                    stdin.flush()?;
                }
            }
            // Kills due.
            let now = now_ns();
            let (due, later): (Vec<_>, Vec<_>) = kills.into_iter().partition(|k| k.1 <= now);
            kills = later;
            for (name, _) in due {
                let Some(r) = running.iter().find(|r| r.name == name) else {
                    bail!("--kill {name}: no such process in the set");
                };
                let t = now_ns();
                // SAFETY: kill(2) on the PID of a child we own and have not reaped.
                #[allow(unsafe_code)]
                unsafe {
                    libc::kill(r.child.id() as libc::pid_t, libc::SIGKILL);
                }
                pending_kills.push((name, t));
            }
            if done_when.is_none() && now_ns() >= end_ns {
                return Ok(());
            }
        }
    })();
    let stop_result = stop_all(&mut running);
    for r in &running {
        close_fd(r.pidfd);
    }
    (result.map(|()| faults), stop_result)
}

/// iceoryx2 creates its node counter (`…node.…global_mgmt`, 16 bytes)
/// readable and writable by everyone, so that processes of different users
/// may share a domain; the set's domain is its own user's: make it owner-only.
fn restrict_global_counter(prefix: &str) {
    use std::os::unix::fs::PermissionsExt;
    for f in rollo_runtime::ipc::leftover_files(prefix) {
        if f.to_string_lossy().ends_with(".global_mgmt") {
            let _ = std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o600));
        }
    }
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
    let (mut inputs_rejected, mut sequence_gaps, mut faults_injected) =
        (Default::default(), Default::default(), Default::default());
    input_counts(
        &results,
        &mut inputs_rejected,
        &mut sequence_gaps,
        &mut faults_injected,
    );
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
        faults: vec![],
        restarts: 0,
        inputs_rejected_total: inputs_rejected.values().sum(),
        inputs_rejected,
        sequence_gaps,
        faults_injected,
        out_dir: out.clone(),
    })
}

/// The refusals, gaps and injections in the processes' counters
/// (`input.{input}.{reason}`, `faults_injected`).
fn input_counts(
    results: &[ServiceResult],
    rejected: &mut std::collections::BTreeMap<String, u64>,
    gaps: &mut std::collections::BTreeMap<String, u64>,
    injected: &mut std::collections::BTreeMap<String, u64>,
) {
    for r in results {
        for (k, &v) in &r.counters {
            if k == "faults_injected" && v > 0 {
                injected.insert(r.name.clone(), v);
            }
            let Some(rest) = k.strip_prefix("input.") else {
                continue;
            };
            let Some((input, reason)) = rest.split_once('.') else {
                continue;
            };
            if v == 0 {
                continue;
            }
            if reason == "sequence_gaps" {
                gaps.insert(format!("{}/{input}", r.name), v);
            } else {
                rejected.insert(format!("{}/{input}/{reason}", r.name), v);
            }
        }
    }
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
    if r.inputs_rejected_total > 0 {
        let list: Vec<String> = r
            .inputs_rejected
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        println!(
            "  inputs refused: {} ({})",
            r.inputs_rejected_total,
            list.join(", ")
        );
    }
    for f in &r.faults {
        let us = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{:.0} µs", v));
        println!(
            "  {} (pid {}) died: {}; detected after {}, safe output after {}, restarted {}, control resumed after {}",
            f.process,
            f.pid,
            f.status,
            us(f.detection_us),
            us(f.safe_output_after_us),
            if f.restarted { "yes" } else { "no" },
            us(f.control_resumed_after_us)
        );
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
