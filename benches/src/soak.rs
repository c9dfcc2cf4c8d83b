//! `rollo-bench soak`: the set in real time for a long run (default an hour),
//! sampling every process's resident memory and open file descriptors and
//! the shared-memory entries, before, during and after.
//!
//! It starts `rollo up` as a child (the same launcher as every run), finds
//! the set's processes by their run file in `/proc`, and reads
//! `/proc/PID/status` (VmRSS, VmHWM) and `/proc/PID/fd` at each interval.
//! The figures that matter: resident memory and descriptors at the end
//! against those after the warm-up (a leak grows them), and `/dev/shm`
//! entries before the run against after it (a set must leave none).
//!
//! By default everyone is attached, as on a robot with its ground station:
//! the recorder, the live view with a Foxglove client subscribed to every
//! channel, and the gateway with a far Zenoh client subscribed to the
//! estimates ([`clients`]), under the bench's CPU load (a hog per core).
//! Each far client's message ages are taken per sampling window: a backlog
//! anywhere between the set and a client grows them from window to window.

mod clients;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use rollo_runtime::counts::{FoxgloveCounts, GatewayCounts, RecorderCounts};
use rollo_runtime::histogram::Percentiles as Summary;
use rollo_runtime::results::ServiceResult;
use serde::Serialize;

/// What `rollo-bench soak` is asked to do.
#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// Run length (s).
    pub duration_s: f64,
    /// Sampling interval (s).
    pub interval_s: f64,
    /// Samples taken before this time (s) are the warm-up: growth is measured from the first after it.
    pub warmup_s: f64,
    /// Scenario.
    pub scenario: String,
    /// Output folder.
    pub out: PathBuf,
    /// Under the bench's CPU load (a hog per core).
    pub loaded: bool,
    /// With the recorder, the live view and the gateway, each with its far side.
    pub attached: bool,
}

/// A far client over the soak: its message ages per window (µs).
#[derive(Debug, Clone, Default, Serialize)]
pub struct SoakClient {
    /// `foxglove` (WebSocket, every channel) or `zenoh` (the gateway's estimates).
    pub name: String,
    /// Messages received over the run (count).
    pub received: u64,
    /// Ages in the first window after the warm-up (µs).
    pub first_window: Summary,
    /// Ages in the last window with messages (µs).
    pub last_window: Summary,
    /// Largest median age of any window after the warm-up (µs).
    pub max_window_p50_us: f64,
}

/// One process over the soak.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SoakProcess {
    /// Process name.
    pub name: String,
    /// PID.
    pub pid: u32,
    /// Resident memory at the first sample after the warm-up (KiB).
    pub rss_after_warmup_kib: u64,
    /// Resident memory at the last sample (KiB).
    pub rss_end_kib: u64,
    /// Largest resident memory sampled (KiB).
    pub rss_max_kib: u64,
    /// Peak resident memory the kernel saw (VmHWM, KiB) at the last sample.
    pub rss_peak_kib: u64,
    /// Open file descriptors after the warm-up (count).
    pub fds_after_warmup: u64,
    /// Open file descriptors at the last sample (count).
    pub fds_end: u64,
    /// Largest number of descriptors sampled (count).
    pub fds_max: u64,
    /// Samples taken (count).
    pub samples: u64,
}

/// `soak.json`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SoakReport {
    /// Run length asked (s).
    pub duration_s: f64,
    /// Wall time of the whole soak (s).
    pub wall_s: f64,
    /// Entries in /dev/shm before the set started (count).
    pub dev_shm_before: usize,
    /// Largest number of /dev/shm entries while it ran (count).
    pub dev_shm_max_during: usize,
    /// Entries in /dev/shm after it stopped (count).
    pub dev_shm_after: usize,
    /// iceoryx2 files of the set's own prefix while it ran, fewest and
    /// most sampled (count): constant when nothing leaks (/dev/shm holds
    /// other programs' entries too).
    pub prefix_files_during: [usize; 2],
    /// iceoryx2 files of the set's prefix left after it stopped (count).
    pub prefix_files_after: usize,
    /// The processes.
    pub processes: Vec<SoakProcess>,
    /// Controller cycles (from the run's report).
    pub cycles: u64,
    /// Deadline misses (from the run's report).
    pub deadline_misses: u64,
    /// Under the bench's CPU load.
    pub loaded: bool,
    /// The far clients (none when not attached).
    pub clients: Vec<SoakClient>,
    /// Samples the recorder missed (sequence gaps, count), when attached.
    pub recorder_missed: Option<u64>,
    /// Samples the live view missed (count), when attached.
    pub live_view_missed: Option<u64>,
    /// Messages the gateway dropped from its queue to the far side (count), when attached.
    pub gateway_queue_dropped: Option<u64>,
    /// The run's report.json.
    pub report: PathBuf,
}

fn dev_shm_entries() -> usize {
    std::fs::read_dir("/dev/shm").map_or(0, |d| d.count())
}

/// (VmRSS, VmHWM) in KiB of `pid`.
pub(crate) fn rss_kib(pid: u32) -> Option<(u64, u64)> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |k: &str| {
        s.lines()
            .find(|l| l.starts_with(k))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|v| v.parse().ok())
    };
    Some((field("VmRSS:")?, field("VmHWM:")?))
}

/// Open file descriptors of `pid` (count).
pub(crate) fn fd_count(pid: u32) -> Option<u64> {
    Some(std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u64)
}

/// The processes whose command line names `run_toml`: (name, pid).
fn set_processes(run_toml: &Path) -> Vec<(String, u32)> {
    let want = run_toml.display().to_string();
    let mut out = Vec::new();
    let Ok(dir) = std::fs::read_dir("/proc") else {
        return out;
    };
    for e in dir.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(raw) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
            continue;
        };
        let args: Vec<String> = raw
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).to_string())
            .collect();
        if !args.contains(&want) {
            continue;
        }
        let name = match args.iter().position(|a| a == "service") {
            Some(i) => args.get(i + 1).cloned().unwrap_or_default(),
            None if args.iter().any(|a| a == "record") => "recorder".into(),
            None if args.iter().any(|a| a == "foxglove") => "foxglove".into(),
            // A sibling executable (`rollo-gateway --run …`): its own name.
            None => match Path::new(&args[0]).file_name() {
                Some(n) if n.to_string_lossy().starts_with("rollo-") => {
                    n.to_string_lossy().trim_start_matches("rollo-").to_string()
                }
                _ => continue,
            },
        };
        out.push((name, pid));
    }
    out.sort();
    out
}

/// Runs the soak and writes `soak.csv` and `soak.json` into `opts.out`.
pub fn soak(opts: &SoakOptions) -> Result<SoakReport> {
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("creating {}", opts.out.display()))?;
    let out = opts.out.canonicalize()?;
    let run_dir = out.join("run");
    let prefix = rollo::launcher::unique_prefix();
    let before = dev_shm_entries();
    let exe = std::env::current_exe()?;
    let _hogs = if opts.loaded {
        Some(crate::bench::Hogs::start()?)
    } else {
        None
    };
    let mut args: Vec<String> = vec!["up".into(), "--scenario".into(), opts.scenario.clone()];
    args.extend(["--duration".into(), format!("{}", opts.duration_s)]);
    args.extend(["--prefix".into(), prefix.clone()]);
    args.extend(["--out".into(), run_dir.display().to_string()]);
    let endpoint = if opts.attached {
        rollo::launcher::gateway_executable()?;
        let port = std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        args.extend(["--gateway".into(), "--set".into()]);
        args.push(format!("gateway.listen=[\"{endpoint}\"]"));
        args.extend(["--foxglove".into(), "127.0.0.1:0".into()]);
        args.extend([
            "--record".into(),
            run_dir.join("soak.mcap").display().to_string(),
        ]);
        Some(endpoint)
    } else {
        None
    };
    let log = std::fs::File::create(out.join("up.log"))?;
    let started = Instant::now();
    let mut child = Command::new(exe)
        .args(&args)
        .stdout(Stdio::from(log.try_clone()?))
        .stderr(Stdio::from(log))
        .spawn()
        .context("starting rollo up")?;
    // The far sides, attached once the set listens.
    let mut far: Vec<(&str, clients::SharedAges)> = Vec::new();
    let mut _zenoh = None;
    let mut _ws = None;
    if let Some(endpoint) = &endpoint {
        let (h, ages) = clients::foxglove(&run_dir.join("foxglove.addr"), Duration::from_secs(30))?;
        _ws = Some(h);
        far.push(("foxglove", ages));
        let (session, ages) = clients::zenoh(endpoint)?;
        _zenoh = Some(session);
        far.push(("zenoh", ages));
    }
    let mut seen: Vec<SoakClient> = far
        .iter()
        .map(|(n, _)| SoakClient {
            name: n.to_string(),
            ..SoakClient::default()
        })
        .collect();
    let mut clients_csv = String::from("t_s,client,received,age_p50_us,age_p99_us,age_max_us\n");
    let run_toml = run_dir.join("run.toml");
    let mut csv =
        String::from("t_s,process,pid,rss_kib,rss_peak_kib,fds,dev_shm_entries,prefix_files\n");
    let mut procs: Vec<SoakProcess> = Vec::new();
    let mut shm_max = before;
    let (mut prefix_min, mut prefix_max) = (usize::MAX, 0usize);
    let interval = Duration::from_secs_f64(opts.interval_s);
    let mut next = Instant::now() + interval;
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        next += interval;
        let t = started.elapsed().as_secs_f64();
        let shm = dev_shm_entries();
        shm_max = shm_max.max(shm);
        let own = rollo_runtime::ipc::leftover_files(&prefix).len();
        for ((name, ages), c) in far.iter().zip(seen.iter_mut()) {
            let (w, total) = {
                let mut a = clients::lock(ages);
                (a.take_window(), a.total())
            };
            clients_csv.push_str(&format!(
                "{t:.1},{name},{total},{:.1},{:.1},{:.1}\n",
                w.p50_us, w.p99_us, w.max_us
            ));
            c.received = total;
            if t >= opts.warmup_s && w.count > 0 {
                if c.first_window.count == 0 {
                    c.first_window = w;
                }
                c.max_window_p50_us = c.max_window_p50_us.max(w.p50_us);
                c.last_window = w;
            }
        }
        prefix_min = prefix_min.min(own);
        prefix_max = prefix_max.max(own);
        for (name, pid) in set_processes(&run_toml) {
            let (Some((rss, hwm)), Some(fds)) = (rss_kib(pid), fd_count(pid)) else {
                continue;
            };
            csv.push_str(&format!(
                "{t:.1},{name},{pid},{rss},{hwm},{fds},{shm},{own}\n"
            ));
            let p = match procs.iter_mut().find(|p| p.pid == pid) {
                Some(p) => p,
                None => {
                    procs.push(SoakProcess {
                        name: name.clone(),
                        pid,
                        ..SoakProcess::default()
                    });
                    procs.last_mut().expect("pushed")
                }
            };
            p.samples += 1;
            if t >= opts.warmup_s && p.rss_after_warmup_kib == 0 {
                p.rss_after_warmup_kib = rss;
                p.fds_after_warmup = fds;
            }
            p.rss_end_kib = rss;
            p.rss_peak_kib = hwm;
            p.rss_max_kib = p.rss_max_kib.max(rss);
            p.fds_end = fds;
            p.fds_max = p.fds_max.max(fds);
        }
        std::fs::write(out.join("soak.csv"), &csv)?;
        if !far.is_empty() {
            std::fs::write(out.join("soak_clients.csv"), &clients_csv)?;
        }
    };
    if !status.success() {
        bail!(
            "rollo up failed ({status}); see {}",
            out.join("up.log").display()
        );
    }
    let report_path = run_dir.join("report.json");
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&report_path)
            .with_context(|| format!("reading {}", report_path.display()))?,
    )?;
    let r = SoakReport {
        duration_s: opts.duration_s,
        wall_s: started.elapsed().as_secs_f64(),
        dev_shm_before: before,
        dev_shm_max_during: shm_max,
        dev_shm_after: dev_shm_entries(),
        prefix_files_during: [prefix_min.min(prefix_max), prefix_max],
        prefix_files_after: rollo_runtime::ipc::leftover_files(&prefix).len(),
        processes: procs,
        cycles: report["cycles"].as_u64().unwrap_or(0),
        deadline_misses: report["deadline_misses"].as_u64().unwrap_or(0),
        loaded: opts.loaded,
        clients: seen,
        recorder_missed: opts
            .attached
            .then(|| ServiceResult::read_counts::<RecorderCounts>(&run_dir))
            .transpose()?
            .map(|c| c.missed),
        live_view_missed: opts
            .attached
            .then(|| ServiceResult::read_counts::<FoxgloveCounts>(&run_dir))
            .transpose()?
            .map(|c| c.missed),
        gateway_queue_dropped: opts
            .attached
            .then(|| ServiceResult::read_counts::<GatewayCounts>(&run_dir))
            .transpose()?
            .map(|c| c.queue_dropped),
        report: report_path,
    };
    std::fs::write(
        out.join("soak.json"),
        serde_json::to_string_pretty(&r)? + "\n",
    )?;
    Ok(r)
}

/// Prints the soak's figures.
pub fn print(r: &SoakReport) {
    println!(
        "rollo soak: {} s ({:.0} s wall{}), {} cycles, {} deadline misses",
        r.duration_s,
        r.wall_s,
        if r.loaded { ", loaded" } else { "" },
        r.cycles,
        r.deadline_misses
    );
    println!(
        "  /dev/shm entries: before {}, max during {}, after {}; the set's own files during {}–{}, left {}",
        r.dev_shm_before,
        r.dev_shm_max_during,
        r.dev_shm_after,
        r.prefix_files_during[0],
        r.prefix_files_during[1],
        r.prefix_files_after
    );
    println!(
        "  {:<12} {:>8} {:>14} {:>10} {:>10} {:>10} {:>9} {:>7} {:>7}",
        "process",
        "pid",
        "rss warm KiB",
        "end KiB",
        "max KiB",
        "peak KiB",
        "fds warm",
        "end",
        "max"
    );
    for c in &r.clients {
        println!(
            "  far client {:<8} {} received; age p50/p99 µs: first window {:.0}/{:.0}, last {:.0}/{:.0}, largest window median {:.0}",
            c.name,
            c.received,
            c.first_window.p50_us,
            c.first_window.p99_us,
            c.last_window.p50_us,
            c.last_window.p99_us,
            c.max_window_p50_us
        );
    }
    if let (Some(rec), Some(live), Some(gw)) = (
        r.recorder_missed,
        r.live_view_missed,
        r.gateway_queue_dropped,
    ) {
        println!("  missed: recorder {rec}, live view {live}; gateway queue dropped {gw}");
    }
    for p in &r.processes {
        println!(
            "  {:<12} {:>8} {:>14} {:>10} {:>10} {:>10} {:>9} {:>7} {:>7}",
            p.name,
            p.pid,
            p.rss_after_warmup_kib,
            p.rss_end_kib,
            p.rss_max_kib,
            p.rss_peak_kib,
            p.fds_after_warmup,
            p.fds_end,
            p.fds_max
        );
    }
}
