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

mod rows;
mod table;
use rows::*;
pub use table::format_table;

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
