//! `rollo-bench bench`: the latency benchmark of the set on this machine.
//!
//! For each load — idle, then both cores loaded by CPU hogs the benchmark
//! starts and stops itself — it runs, one after the other:
//! 1. the bare timer probe at the controller's core and priority;
//! 2. the whole set in real time (`rollo up`) on the deployment;
//! 3. the socket pipeline: the same chain with Unix-domain sockets.
//!
//! Then the pinning plans compared, and a rate sweep. Writes `bench.json`,
//! the table (`bench.txt`), `.hgrm` files and a percentile plot per load.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use rollo_model::simulation::Scenario;
use rollo_runtime::config::{Deployment, RunConfig};
use rollo_runtime::histogram::{Latency, Percentiles};
use rollo_runtime::results::ServiceResult;
use rollo_runtime::scenario::ScenarioConfig;
use serde::Serialize;

use crate::reference::{SOCKET_STAGES, StageCounts};
use rollo::launcher::{DEFAULT_DEPLOYMENT, UpOptions, launch};

/// What to run.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Seconds per run of the main comparison (probe, set, sockets; idle and loaded).
    pub duration: f64,
    /// Seconds per run of the plan comparison and the rate sweep.
    pub compare_duration: f64,
    /// Scenario.
    pub scenario: String,
    /// Output folder.
    pub out: PathBuf,
    /// Skip the plan comparison and the rate sweep.
    pub main_only: bool,
}

/// The pinning and priority plans compared (as deployment overrides of
/// `deploy/sim.toml`; the first is the deployment itself, measured in the
/// main comparison).
pub const PLANS: [(&str, &[&str]); 5] = [
    ("chain-and-plant-on-core-1-fifo", &[]),
    (
        "chain-descending-fifo",
        &[
            "processes.estimator.priority=82",
            "processes.controller.priority=81",
            "processes.allocator.priority=80",
        ],
    ),
    ("plant-on-core-0", &["processes.plant.core=0"]),
    (
        "spread-fifo",
        &[
            "processes.allocator.core=0",
            "processes.terrain-map.core=0",
            "processes.estimator.core=0",
        ],
    ),
    (
        "chain-on-core-1-no-rt",
        &[
            "processes.plant.priority=0",
            "processes.estimator.priority=0",
            "processes.controller.priority=0",
            "processes.allocator.priority=0",
            "processes.terrain-map.priority=0",
            "processes.plant.lock_memory=false",
            "processes.estimator.lock_memory=false",
            "processes.controller.lock_memory=false",
            "processes.allocator.lock_memory=false",
            "processes.terrain-map.lock_memory=false",
        ],
    ),
];

/// The load label of the pair run without PM QoS.
pub const NO_PM_QOS: &str = "idle, no PM QoS";

/// The rates of the sweep (Hz).
pub const RATES: [u64; 4] = [1000, 2000, 5000, 10000];

/// One measured configuration.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// What ran.
    pub what: String,
    /// idle or loaded.
    pub load: String,
    /// Rate (Hz).
    pub rate_hz: u64,
    /// Wake-up lateness (µs).
    pub wake: Percentiles,
    /// Cycle time (µs), the set and the sockets.
    pub cycle: Option<Percentiles>,
    /// Terrain in cycle (µs), the set.
    pub terrain_query: Option<Percentiles>,
    /// End to end (µs).
    pub end_to_end: Option<Percentiles>,
    /// Deadline misses (count).
    pub deadline_misses: u64,
    /// Cycles (count).
    pub cycles: u64,
    /// CPU time per process (% of one core).
    pub cpu_percent: Vec<(String, f64)>,
    /// Each hop's wake latency, publish to woken (µs): IMU → estimator,
    /// estimate → controller, wrench → allocator.
    pub hops: Vec<(String, Percentiles)>,
}

impl Row {
    fn cpu_total(&self) -> f64 {
        self.cpu_percent.iter().map(|c| c.1).sum()
    }

    /// CPU of the chain's processes (the set's estimator, controller,
    /// allocator, terrain-map).
    fn chain_cpu(&self) -> f64 {
        self.cpu_percent
            .iter()
            .filter(|c| {
                rollo::launcher::report::CHAIN
                    .iter()
                    .any(|p| p.name() == c.0)
            })
            .map(|c| c.1)
            .sum()
    }
}

/// The bench's CPU load: a hog per core, stopped when dropped.
pub(crate) struct Hogs(Vec<Child>);

impl Hogs {
    pub(crate) fn start() -> Result<Self> {
        let exe = std::env::current_exe()?;
        let cores = core_affinity_count();
        let mut v = Vec::new();
        for c in 0..cores {
            v.push(
                Command::new(&exe)
                    .args(["hog", "--core", &c.to_string()])
                    .stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .spawn()
                    .context("starting a CPU hog")?,
            );
        }
        std::thread::sleep(Duration::from_millis(300));
        Ok(Self(v))
    }
}

impl Drop for Hogs {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn core_affinity_count() -> usize {
    std::thread::available_parallelism().map_or(2, |n| n.get())
}

/// A progress bar on stderr over the whole benchmark (indicatif: drawn on
/// a terminal only, hidden when stderr is a file or a pipe).
struct Progress {
    bar: indicatif::ProgressBar,
}

impl Progress {
    fn new(total_s: f64) -> Self {
        let bar = indicatif::ProgressBar::new(total_s.ceil() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "[{elapsed_precise}] [{bar:30}] {percent:>3}%  {msg}",
            )
            .expect("a valid template")
            .progress_chars("#>."),
        );
        if !bar.is_hidden() {
            bar.enable_steady_tick(Duration::from_millis(500));
        }
        Self { bar }
    }

    fn run<T>(&mut self, label: &str, seconds: f64, f: impl FnOnce() -> Result<T>) -> Result<T> {
        self.bar.set_message(label.to_string());
        let r = f();
        self.bar.inc(seconds.ceil() as u64);
        r
    }
}

fn run_config(
    dep: &Deployment,
    scenario: &str,
    duration: f64,
    out: &Path,
) -> Result<(RunConfig, PathBuf)> {
    let preset =
        Scenario::by_name(scenario).ok_or_else(|| anyhow!("unknown scenario `{scenario}`"))?;
    let sc = ScenarioConfig::from_scenario(&preset)
        .with_overrides(None, &[format!("duration={duration:?}")])?;
    std::fs::create_dir_all(out)?;
    let out = out.canonicalize()?;
    let run = RunConfig {
        prefix: format!("rollobench{}", std::process::id()),
        out_dir: out.clone(),
        lockstep: false,
        duration_s: duration,
        scenario_name: scenario.into(),
        deployment: dep.clone(),
        scenario: sc,
    };
    let path = out.join("run.toml");
    run.save(&path)?;
    Ok((run, path))
}

fn probe_row(dep: &Deployment, o: &BenchOptions, load: &str, out: &Path, rate: u64) -> Result<Row> {
    let (run, path) = run_config(dep, &o.scenario, o.duration, out)?;
    let children = vec![(
        "probe".to_string(),
        vec![
            "reference-probe".into(),
            "--run".into(),
            path.display().to_string(),
        ],
    )];
    let (r, s) = launch(out, &children, run.duration_s, Some("probe"), None);
    r?;
    s?;
    let p = ServiceResult::read(out, "probe")?;
    let wake = p.latency("wake");
    wake.write_hgrm(&out.join("wake.hgrm"))?;
    let counts: StageCounts = p.counts();
    Ok(Row {
        what: "bare timer probe".into(),
        load: load.into(),
        rate_hz: rate,
        wake: wake.summary(),
        cycle: None,
        terrain_query: None,
        end_to_end: None,
        deadline_misses: counts.deadline_misses.unwrap_or(0),
        cycles: counts.cycles.unwrap_or(0),
        cpu_percent: vec![("probe".into(), p.cpu_percent_of_one_core())],
        hops: Vec::new(),
    })
}

fn wake_chain_row(
    dep: &Deployment,
    o: &BenchOptions,
    load: &str,
    out: &Path,
    rate: u64,
    flavour: &str,
) -> Result<Row> {
    let (run, path) = run_config(dep, &o.scenario, o.duration, out)?;
    let children: Vec<(String, Vec<String>)> = crate::wake_chain::STAGES
        .iter()
        .rev() // receivers first
        .map(|s| {
            (
                format!("wake-{flavour}-{s}"),
                vec![
                    "wake-stage".into(),
                    s.to_string(),
                    "--events".into(),
                    flavour.into(),
                    "--run".into(),
                    path.display().to_string(),
                ],
            )
        })
        .collect();
    let source = format!("wake-{flavour}-plant");
    // The source ends the run after its duration; the launcher's own stop
    // comes later, so it never races the source's end.
    let (r, s) = launch(out, &children, run.duration_s + 5.0, Some(&source), None);
    r?;
    s?;
    let res: Vec<ServiceResult> = crate::wake_chain::STAGES
        .iter()
        .map(|s| ServiceResult::read(out, &format!("wake-{flavour}-{s}")))
        .collect::<Result<_, _>>()?;
    let e2e = res[3].latency("end_to_end");
    e2e.write_hgrm(&out.join("end_to_end.hgrm"))?;
    let hops: Vec<(String, Percentiles)> = ["imu", "estimate", "wrench"]
        .iter()
        .zip(&res[1..])
        .map(|(h, r)| (h.to_string(), r.latency("wake").summary()))
        .collect();
    Ok(Row {
        what: format!("wake chain ({flavour} events)"),
        load: load.into(),
        rate_hz: rate,
        wake: res[1].latency("wake").summary(),
        cycle: Some(res[0].latency("notify").summary()),
        terrain_query: None,
        end_to_end: Some(e2e.summary()),
        deadline_misses: 0,
        cycles: res[3].counts::<StageCounts>().samples.unwrap_or(0),
        cpu_percent: res
            .iter()
            .map(|r| (r.name.clone(), r.cpu_percent_of_one_core()))
            .collect(),
        hops,
    })
}

fn socket_row(
    dep: &Deployment,
    o: &BenchOptions,
    load: &str,
    out: &Path,
    rate: u64,
) -> Result<Row> {
    let (run, path) = run_config(dep, &o.scenario, o.duration, out)?;
    let dir = crate::reference::socket_dir(out);
    std::fs::create_dir_all(&dir)?;
    let children: Vec<(String, Vec<String>)> = SOCKET_STAGES
        .iter()
        .rev() // receivers first
        .map(|s| {
            (
                format!("uds-{s}"),
                vec![
                    "reference-stage".into(),
                    s.to_string(),
                    "--run".into(),
                    path.display().to_string(),
                    "--dir".into(),
                    dir.display().to_string(),
                ],
            )
        })
        .collect();
    let (r, s) = launch(out, &children, run.duration_s, None, None);
    r?;
    s?;
    let _ = std::fs::remove_dir_all(&dir);
    let res: Vec<ServiceResult> = SOCKET_STAGES
        .iter()
        .map(|s| ServiceResult::read(out, &format!("uds-{s}")))
        .collect::<Result<_, _>>()?;
    let ctl = &res[2];
    let ctl_counts: StageCounts = ctl.counts();
    let alloc = &res[3];
    let (wake, cycle, e2e) = (
        ctl.latency("wake"),
        ctl.latency("cycle"),
        alloc.latency("end_to_end"),
    );
    wake.write_hgrm(&out.join("wake.hgrm"))?;
    cycle.write_hgrm(&out.join("cycle.hgrm"))?;
    e2e.write_hgrm(&out.join("end_to_end.hgrm"))?;
    Ok(Row {
        what: "socket pipeline".into(),
        load: load.into(),
        rate_hz: rate,
        wake: wake.summary(),
        cycle: Some(cycle.summary()),
        terrain_query: None,
        end_to_end: Some(e2e.summary()),
        deadline_misses: ctl_counts.deadline_misses.unwrap_or(0),
        cycles: ctl_counts.cycles.unwrap_or(0),
        cpu_percent: res
            .iter()
            .map(|r| (r.name.clone(), r.cpu_percent_of_one_core()))
            .collect(),
        hops: Vec::new(),
    })
}

fn set_row(
    what: &str,
    set: &[String],
    o: &BenchOptions,
    load: &str,
    out: &Path,
    duration: f64,
    rate: u64,
) -> Result<(Row, [Latency; 4])> {
    let mut opts = UpOptions::new(&o.scenario);
    opts.duration = Some(duration);
    opts.out = Some(out.to_path_buf());
    opts.quiet = true;
    opts.set = set.to_vec();
    let r = rollo::launcher::up(&opts)?;
    let read = |f: &str| -> Latency {
        let ctl = ServiceResult::read(out, "controller").unwrap_or_default();
        let alloc = ServiceResult::read(out, "allocator").unwrap_or_default();
        match f {
            "end_to_end" => alloc.latency("end_to_end"),
            other => ctl.latency(other),
        }
    };
    let est = ServiceResult::read(out, "estimator").unwrap_or_default();
    let alloc = ServiceResult::read(out, "allocator").unwrap_or_default();
    let hops = vec![
        ("imu".to_string(), est.latency("imu_hop").summary()),
        ("estimate".to_string(), r.latency_us.wake),
        ("wrench".to_string(), alloc.latency("wrench_hop").summary()),
    ];
    let hists = [
        read("wake"),
        read("cycle"),
        read("terrain_query"),
        read("end_to_end"),
    ];
    Ok((
        Row {
            what: what.into(),
            load: load.into(),
            rate_hz: rate,
            wake: r.latency_us.wake,
            cycle: Some(r.latency_us.cycle),
            terrain_query: Some(r.latency_us.terrain_query),
            end_to_end: Some(r.latency_us.end_to_end),
            deadline_misses: r.deadline_misses,
            cycles: r.cycles,
            cpu_percent: r
                .processes
                .iter()
                .map(|p| (p.name.clone(), p.cpu_percent_of_one_core))
                .collect(),
            hops,
        },
        hists,
    ))
}

/// The sweep's deployment at `rate`: the chain alone on core 1 (the
/// simulated plant's RK4 on core 0), so the highest rate sustained is the
/// chain's, not the simulation's.
fn rate_overrides(rate: u64) -> Vec<String> {
    let period = 1_000_000 / rate;
    vec![
        "processes.plant.core=0".to_string(),
        format!("period_us={period}"),
        format!("controller.phase_us={}", period / 4),
        format!("controller.estimate_deadline_us={}", period / 2),
        format!(
            "controller.terrain_deadline_us={}",
            (period * 3 / 10).max(20)
        ),
    ]
}

/// Runs the benchmark.
pub fn bench(o: &BenchOptions) -> Result<Vec<Row>> {
    rollo_runtime::lifecycle::install_signal_handlers();
    std::fs::create_dir_all(&o.out)?;
    let dep = Deployment::parse(DEFAULT_DEPLOYMENT, "deploy/sim.toml (built in)")?;
    let rate = 1_000_000 / dep.period_us;
    let compare_runs = if o.main_only {
        0.0
    } else {
        (2 * (PLANS.len() - 1) + 2 * RATES.len()) as f64
    };
    let mut progress = Progress::new(16.0 * o.duration + compare_runs * o.compare_duration);
    // PM QoS as the deployment asks, held by the bench itself for its whole
    // run: the probe, the set, the socket pipeline and the wake chains all
    // run under the same setting (a set's launcher holds the same value).
    let (mut pm_hold, pm_qos) = rollo_runtime::pm_qos::hold(dep.cpu_dma_latency_us);
    eprintln!("rollo-bench: PM QoS {}", pm_qos.summary());
    let mut rows = Vec::new();
    let mut curves: Vec<(String, Vec<(String, Latency)>)> = Vec::new();
    for load in ["idle", "loaded"] {
        let _hogs = if load == "loaded" {
            Some(Hogs::start()?)
        } else {
            None
        };
        let base = o.out.join(load);
        let probe = progress.run(&format!("{load}: bare timer probe"), o.duration, || {
            probe_row(&dep, o, load, &base.join("probe"), rate)
        })?;
        let (set, h) = progress.run(&format!("{load}: the set (iceoryx2)"), o.duration, || {
            set_row(
                "rollo set (iceoryx2)",
                &[],
                o,
                load,
                &base.join("set"),
                o.duration,
                rate,
            )
        })?;
        let (sem, _) = progress.run(
            &format!("{load}: the set, semaphore events"),
            o.duration,
            || {
                set_row(
                    "rollo set, semaphore events",
                    &["events=\"semaphore\"".to_string()],
                    o,
                    load,
                    &base.join("set-semaphore"),
                    o.duration,
                    rate,
                )
            },
        )?;
        let (timer, timer_h) =
            progress.run(&format!("{load}: the set, phase-timed"), o.duration, || {
                set_row(
                    "rollo set, phase-timed (trigger = timer)",
                    &["controller.trigger=\"timer\"".to_string()],
                    o,
                    load,
                    &base.join("set-timer"),
                    o.duration,
                    rate,
                )
            })?;
        let sock = progress.run(&format!("{load}: socket pipeline"), o.duration, || {
            socket_row(&dep, o, load, &base.join("sockets"), rate)
        })?;
        let mut chains = Vec::new();
        for flavour in crate::wake_chain::FLAVOURS {
            chains.push(progress.run(
                &format!("{load}: wake chain, {flavour} events"),
                o.duration,
                || {
                    wake_chain_row(
                        &dep,
                        o,
                        load,
                        &base.join(format!("wake-{flavour}")),
                        rate,
                        flavour,
                    )
                },
            )?);
        }
        let [wake, cycle, terrain, e2e] = h;
        let probe_wake = ServiceResult::read(&base.join("probe"), "probe")?.latency("wake");
        let sock_ctl = ServiceResult::read(&base.join("sockets"), "uds-controller")?;
        let sock_alloc = ServiceResult::read(&base.join("sockets"), "uds-allocator")?;
        let mut series = vec![
            ("probe wake-up".into(), probe_wake),
            ("set estimate hop".into(), wake),
            ("set cycle".into(), cycle),
            ("set terrain in cycle".into(), terrain),
            ("set end to end".into(), e2e),
            ("phase-timed end to end".into(), timer_h[3].clone()),
            ("sockets cycle".into(), sock_ctl.latency("cycle")),
            (
                "sockets end to end".into(),
                sock_alloc.latency("end_to_end"),
            ),
        ];
        for flavour in crate::wake_chain::FLAVOURS {
            let r = ServiceResult::read(
                &base.join(format!("wake-{flavour}")),
                &format!("wake-{flavour}-allocator"),
            )?;
            series.push((
                format!("wake chain ({flavour}) end to end"),
                r.latency("end_to_end"),
            ));
        }
        curves.push((load.into(), series));
        rows.extend([probe, set, sem, timer, sock]);
        rows.extend(chains);
    }
    // One pair without PM QoS, idle (where it matters: an idle core halts),
    // so the setting's effect is measured in the same run.
    if pm_hold.is_some() {
        drop(pm_hold.take());
        let load = NO_PM_QOS;
        let base = o.out.join("idle-no-pm-qos");
        let (set, _) = progress.run(&format!("{load}: the set (iceoryx2)"), o.duration, || {
            set_row(
                "rollo set (iceoryx2)",
                &["cpu_dma_latency_us=\"off\"".to_string()],
                o,
                load,
                &base.join("set"),
                o.duration,
                rate,
            )
        })?;
        let sock = progress.run(&format!("{load}: socket pipeline"), o.duration, || {
            socket_row(&dep, o, load, &base.join("sockets"), rate)
        })?;
        rows.extend([set, sock]);
        pm_hold = rollo_runtime::pm_qos::hold(dep.cpu_dma_latency_us).0;
    }
    if !o.main_only {
        for (name, set) in PLANS.iter().skip(1) {
            for load in ["idle", "loaded"] {
                let _hogs = if load == "loaded" {
                    Some(Hogs::start()?)
                } else {
                    None
                };
                let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
                let out = o.out.join("plans").join(format!("{name}-{load}"));
                let (row, _) =
                    progress.run(&format!("plan {name}, {load}"), o.compare_duration, || {
                        set_row(
                            &format!("plan {name}"),
                            &set,
                            o,
                            load,
                            &out,
                            o.compare_duration,
                            rate,
                        )
                    })?;
                rows.push(row);
            }
        }
        for r in RATES {
            let mut dep_r = dep.clone();
            dep_r.period_us = 1_000_000 / r;
            dep_r.controller.phase_us = dep_r.period_us / 4;
            let mut o_r = o.clone();
            o_r.duration = o.compare_duration;
            let out = o.out.join("rates").join(format!("{r}hz-probe"));
            let mut probe =
                progress.run(&format!("rate {r} Hz, probe"), o.compare_duration, || {
                    probe_row(&dep_r, &o_r, "idle", &out, r)
                })?;
            probe.what = format!("rate sweep {r} Hz, bare probe");
            rows.push(probe);
            let out = o.out.join("rates").join(format!("{r}hz"));
            let (row, _) =
                progress.run(&format!("rate {r} Hz, idle"), o.compare_duration, || {
                    set_row(
                        &format!("rate sweep {r} Hz"),
                        &rate_overrides(r),
                        o,
                        "idle",
                        &out,
                        o.compare_duration,
                        r,
                    )
                })?;
            rows.push(row);
        }
    }
    progress.bar.finish_and_clear();
    drop(pm_hold);
    // The references' iceoryx2 domain (probe, sockets, wake chains): the
    // node counter every node of a domain shares outlives its nodes.
    for f in rollo_runtime::ipc::leftover_files(&format!("rollobench{}", std::process::id())) {
        let _ = std::fs::remove_file(f);
    }
    for (load, series) in &curves {
        let refs: Vec<(&str, &Latency)> = series.iter().map(|(n, l)| (n.as_str(), l)).collect();
        rollo::plot::latency_percentiles(
            &o.out.join(format!("percentiles-{load}.svg")),
            &format!("rollo bench, {load}, {rate} Hz"),
            &refs,
            dep.period_us as f64,
        )?;
    }
    let table = format!(
        "PM QoS: {} (the pair `{NO_PM_QOS}` without it)\n{}",
        pm_qos.summary(),
        format_table(&rows, dep.period_us)
    );
    print!("{table}");
    std::fs::write(o.out.join("bench.txt"), &table)?;
    std::fs::write(
        o.out.join("bench.json"),
        serde_json::to_string_pretty(&rows)? + "\n",
    )?;
    println!(
        "wrote {}/{{bench.txt, bench.json, percentiles-idle.svg, percentiles-loaded.svg, */*.hgrm}}",
        o.out.display()
    );
    Ok(rows)
}

/// The table, the ratios and the verdicts, as printed.
pub fn format_table(rows: &[Row], period_us: u64) -> String {
    let mut s = String::new();
    let p = |x: &Option<Percentiles>, f: fn(&Percentiles) -> f64| {
        x.as_ref()
            .map_or("-".to_string(), |v| format!("{:.1}", f(v)))
    };
    s += &format!(
        "{:<34} {:<6} {:>6} | {:>8} {:>8} {:>9} | {:>7} {:>8} {:>9} | {:>8} {:>8} {:>9} | {:>7} {:>7}\n",
        "run",
        "load",
        "Hz",
        "wake p50",
        "p99",
        "p99.9",
        "cyc p50",
        "p99",
        "p99.99",
        "e2e p50",
        "p99",
        "p99.9",
        "misses",
        "cpu %"
    );
    for r in rows {
        s += &format!(
            "{:<34} {:<6} {:>6} | {:>8.1} {:>8.1} {:>9.1} | {:>7} {:>8} {:>9} | {:>8} {:>8} {:>9} | {:>7} {:>7.2}\n",
            r.what,
            r.load,
            r.rate_hz,
            r.wake.p50_us,
            r.wake.p99_us,
            r.wake.p999_us,
            p(&r.cycle, |v| v.p50_us),
            p(&r.cycle, |v| v.p99_us),
            p(&r.cycle, |v| v.p9999_us),
            p(&r.end_to_end, |v| v.p50_us),
            p(&r.end_to_end, |v| v.p99_us),
            p(&r.end_to_end, |v| v.p999_us),
            r.deadline_misses,
            r.cpu_total()
        );
    }
    s += "\neach hop's wake-up, publish → woken (µs): p50 / p99 / p99.9; chain CPU (% of a core)\n";
    for r in rows.iter().filter(|r| !r.hops.is_empty()) {
        let hops: Vec<String> = r
            .hops
            .iter()
            .map(|(h, p)| format!("{h} {:.1} / {:.1} / {:.1}", p.p50_us, p.p99_us, p.p999_us))
            .collect();
        s += &format!(
            "  {:<42} {:<6} {} | chain cpu {:.2}\n",
            r.what,
            r.load,
            hops.join(", "),
            r.chain_cpu()
        );
    }
    s += "\nratios and targets (same run):\n";
    for load in ["idle", "loaded"] {
        let find = |w: &str| {
            rows.iter()
                .find(|r| r.load == load && r.what == w && r.rate_hz == 1_000_000 / period_us)
        };
        let (Some(set), Some(timer), Some(probe)) = (
            find("rollo set (iceoryx2)"),
            find("rollo set, phase-timed (trigger = timer)"),
            find("bare timer probe"),
        ) else {
            continue;
        };
        let (Some(e), Some(t), Some(c)) = (&set.end_to_end, &timer.end_to_end, &set.cycle) else {
            continue;
        };
        let verdict = |ok: bool| if ok { "met" } else { "missed" };
        s += &format!(
            "  {load}: end to end p50 {:.1} µs (target ≤ 40: {}), p99 {:.1} µs (target ≤ 250: {}); phase-timed / sensor-synchronous p50 = {:.2} (target ≥ 5: {}), p99 = {:.2}\n",
            e.p50_us,
            verdict(e.p50_us <= 40.0),
            e.p99_us,
            verdict(e.p99_us <= 250.0),
            t.p50_us / e.p50_us.max(1e-9),
            verdict(t.p50_us / e.p50_us.max(1e-9) >= 5.0),
            t.p99_us / e.p99_us.max(1e-9),
        );
        s += &format!(
            "  {load}: cycle p99 {:.1} µs (target ≤ 20: {}); chain CPU {:.2} % of a core (target ≤ 8: {}); misses {} vs the probe's {} ({})\n",
            c.p99_us,
            verdict(c.p99_us <= 20.0),
            set.chain_cpu(),
            verdict(set.chain_cpu() <= 8.0),
            set.deadline_misses,
            probe.deadline_misses,
            verdict(set.deadline_misses <= probe.deadline_misses),
        );
        if let Some(sem) = find("rollo set, semaphore events")
            && let Some(se) = &sem.end_to_end
        {
            s += &format!(
                "  {load}: semaphore events / socket events end to end p50 = {:.2}, p99 = {:.2} (< 1: semaphores ahead)\n",
                se.p50_us / e.p50_us.max(1e-9),
                se.p99_us / e.p99_us.max(1e-9)
            );
        }
    }
    s += "\nratios (same run):\n";
    for load in ["idle", "loaded", NO_PM_QOS] {
        let find = |w: &str| {
            rows.iter()
                .find(|r| r.load == load && r.what == w && r.rate_hz == 1_000_000 / period_us)
        };
        if let (Some(set), Some(so)) = (find("rollo set (iceoryx2)"), find("socket pipeline")) {
            if let Some(pr) = find("bare timer probe") {
                s += &format!(
                    "  {load}: set wake p99.9 / probe wake p99.9 = {:.2} (target ≤ 1.2); set misses {} vs probe misses {}\n",
                    set.wake.p999_us / pr.wake.p999_us.max(1e-9),
                    set.deadline_misses,
                    pr.deadline_misses
                );
            }
            if let (Some(a), Some(b)) = (&set.end_to_end, &so.end_to_end) {
                s += &format!(
                    "  {load}: end-to-end p99 sockets / iceoryx2 = {:.2} (> 1: iceoryx2 ahead); p50 {:.2}\n",
                    b.p99_us / a.p99_us.max(1e-9),
                    b.p50_us / a.p50_us.max(1e-9)
                );
            }
            if let (Some(a), Some(b)) = (&set.cycle, &so.cycle) {
                s += &format!(
                    "  {load}: cycle p99 sockets / iceoryx2 = {:.2}\n",
                    b.p99_us / a.p99_us.max(1e-9)
                );
            }
            s += &format!(
                "  {load}: the whole set used {:.2} % of one core\n",
                set.cpu_total()
            );
        }
    }
    // A rate is sustained when the set misses no more deadlines than the
    // bare probe at that rate, in the same run.
    let sustained: Vec<u64> = rows
        .iter()
        .filter(|r| r.what == format!("rate sweep {} Hz", r.rate_hz))
        .filter(|r| {
            rows.iter()
                .find(|p| p.what == format!("rate sweep {} Hz, bare probe", r.rate_hz))
                .is_some_and(|p| r.deadline_misses <= p.deadline_misses)
        })
        .map(|r| r.rate_hz)
        .collect();
    if rows.iter().any(|r| r.what.starts_with("rate sweep")) {
        s += &match sustained.iter().max() {
            Some(r) => {
                format!("  highest rate whose misses are no more than the bare probe's: {r} Hz\n")
            }
            None => {
                let fewest = rows
                    .iter()
                    .filter(|r| r.what.starts_with("rate sweep") && !r.what.ends_with("probe"))
                    .min_by(|a, b| {
                        let fa = a.deadline_misses as f64 / a.cycles.max(1) as f64;
                        let fb = b.deadline_misses as f64 / b.cycles.max(1) as f64;
                        fa.total_cmp(&fb)
                    })
                    .map(|r| {
                        format!(
                            "{} Hz ({} of {} cycles)",
                            r.rate_hz, r.deadline_misses, r.cycles
                        )
                    })
                    .unwrap_or_default();
                format!(
                    "  no rate ran with no more misses than the bare probe; fewest misses: {fewest}\n"
                )
            }
        };
    }
    s
}
