//! `rollo-bench crash-soak`: the compass's reliability goal, measured. One
//! real-time run of the set with the recorder, the live view and the
//! gateway attached, under the bench's CPU load, in which the launcher
//! kills (`--kill`, SIGKILL) a random process at a random time, 100 times.
//!
//! Each death's figures come from the launcher's own report (`faults[]`:
//! detection, first safe output, restart, control back). Around them the
//! soak samples the launcher's resident memory and descriptors, and after
//! the run it checks that nothing of the prefix is left in /dev/shm or
//! /tmp/iceoryx2 and that every rotor command in the recordings (a killed
//! recorder's file is kept and read up to where it ends; its successor
//! records on in `STEM.N.mcap`) is finite and inside the rotors' bounds.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use rollo_runtime::counts::PlantCounts;
use rollo_runtime::histogram::{Latency, Percentiles};
use rollo_runtime::process::{Process, Role};
use rollo_runtime::results::ServiceResult;
use serde::Serialize;

/// What may be killed: the chain, the plant, and the observers.
pub const VICTIMS: [Process; 8] = [
    Process::Plant,
    Process::Estimator,
    Process::TerrainMap,
    Process::Controller,
    Process::Allocator,
    Process::Recorder,
    Process::Foxglove,
    Process::Gateway,
];

/// What `rollo-bench crash-soak` is asked to do.
#[derive(Debug, Clone)]
pub struct CrashSoakOptions {
    /// Kills (count).
    pub kills: usize,
    /// Seed of the victims and times.
    pub seed: u64,
    /// Scenario (bounded rotors, so that "inside the bounds" means something).
    pub scenario: String,
    /// Under the bench's CPU load (a hog per core).
    pub loaded: bool,
    /// Output folder.
    pub out: PathBuf,
}

/// One group of deaths' figures (µs percentiles over the deaths).
#[derive(Debug, Clone, Default, Serialize)]
pub struct DeathFigures {
    /// Deaths (count).
    pub deaths: usize,
    /// Kill to detection.
    pub detection_us: Option<Percentiles>,
    /// Kill to the first rotor command with the safe output.
    pub safe_output_us: Option<Percentiles>,
    /// Deaths of the chain with no safe output seen (count).
    pub without_safe_output: usize,
    /// Kill to the first rotor command without the safe output after the
    /// restart (control back); `None` for the observers, whose deaths
    /// never stop control (`observer_safe_outputs` shows it).
    pub control_back_us: Option<Percentiles>,
    /// Deaths with control back later than 100 ms (count).
    pub control_back_over_100_ms: usize,
    /// Deaths not restarted (count).
    pub not_restarted: usize,
}

/// `crash-soak.json`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct CrashSoakReport {
    /// Kills asked (count).
    pub kills: usize,
    /// Deaths the launcher reported (count).
    pub deaths: usize,
    /// Kills by victim.
    pub by_victim: std::collections::BTreeMap<String, usize>,
    /// The chain's deaths but the allocator's (the chain gives the safe output).
    pub chain: DeathFigures,
    /// The allocator's deaths (the rotors' driver falls to its failsafe
    /// after `plant.stale_command_cycles`: the plant's `failsafe_ticks`).
    pub allocator: DeathFigures,
    /// The observers' deaths (control is never lost).
    pub observers: DeathFigures,
    /// Safe outputs the observers' deaths were followed by (count; 0: none
    /// of them disturbed the chain).
    pub observer_safe_outputs: u64,
    /// The plant's ticks under the failsafe thrust (last incarnation).
    pub plant_failsafe_ticks: u64,
    /// The launcher's resident memory, first and last sample (KiB).
    pub launcher_rss_kib: [u64; 2],
    /// The launcher's open descriptors, first and last sample (count).
    pub launcher_fds: [u64; 2],
    /// Files of the prefix left in /dev/shm and /tmp/iceoryx2 (count).
    pub leftover_files: usize,
    /// Recordings read (files) and rotor commands in them (count).
    pub recordings: usize,
    /// Rotor commands read from the recordings (count).
    pub rotor_commands: usize,
    /// Of them non-finite or outside [thrust_min, thrust_max] (count).
    pub bad_rotor_commands: usize,
    /// Recordings cut short by their recorder's death (count).
    pub recordings_cut_short: usize,
    /// Controller cycles and deadline misses (the report's).
    pub cycles: u64,
    /// Deadline misses.
    pub deadline_misses: u64,
    /// The run folder.
    pub run_dir: PathBuf,
}

/// A small deterministic generator (xorshift64*): the schedule is the seed's.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The kills: (victim, seconds after the start). The first after 2 s, then
/// every 1–2 s, never the same victim twice in a row (a restart takes
/// 40–200 ms; the next kill of one victim is at least 2 s later).
pub fn schedule(kills: usize, seed: u64) -> Vec<(Process, f64)> {
    let mut rng = Rng(seed.max(1));
    let mut t = 2.0;
    let mut last = usize::MAX;
    let mut out = Vec::with_capacity(kills);
    for _ in 0..kills {
        let mut v = (rng.next() % VICTIMS.len() as u64) as usize;
        if v == last {
            v = (v + 1) % VICTIMS.len();
        }
        last = v;
        out.push((VICTIMS[v], (t * 1000.0_f64).round() / 1000.0));
        t += 1.0 + rng.unit();
    }
    out
}

/// The figures of `faults`; `control` false for deaths that never stop
/// control (the observers'), whose "control back" would measure nothing.
fn figures(faults: &[serde_json::Value], control: bool) -> DeathFigures {
    let mut f = DeathFigures {
        deaths: faults.len(),
        ..DeathFigures::default()
    };
    let (mut det, mut safe, mut back) = (Latency::new(), Latency::new(), Latency::new());
    for x in faults {
        let us = |k: &str| x[k].as_f64();
        if let Some(d) = us("detection_us") {
            det.record_ns((d * 1e3) as u64);
        }
        match us("safe_output_after_us") {
            Some(s) => safe.record_ns((s * 1e3) as u64),
            None => f.without_safe_output += usize::from(control),
        }
        if control {
            match us("control_resumed_after_us") {
                Some(c) => {
                    back.record_ns((c * 1e3) as u64);
                    f.control_back_over_100_ms += usize::from(c > 100_000.0);
                }
                None => f.control_back_over_100_ms += 1,
            }
        }
        f.not_restarted += usize::from(x["restarted"] != true);
    }
    let some = |h: Latency| (!h.is_empty()).then(|| h.summary());
    f.detection_us = some(det);
    f.safe_output_us = some(safe);
    f.control_back_us = some(back);
    f
}

/// The run's recording (`soak.mcap` and the parts its restarted
/// recorders went on in, `soak.N.mcap`): (files, rotor commands, bad ones,
/// files cut short).
fn check_recording(file: &Path, min: f64, max: f64) -> Result<(usize, usize, usize, usize)> {
    let rec = rollo::recording::Recording::read(file)?;
    let commands = rec.decoded::<rollo_interfaces::RotorCommand>(rollo_interfaces::topics::ROTORS);
    let bad = commands
        .iter()
        .filter(|c| {
            !c.thrust
                .iter()
                .all(|f| f.is_finite() && *f >= min && *f <= max)
        })
        .count();
    Ok((
        rec.parts.len(),
        commands.len(),
        bad,
        rec.cut_short().count(),
    ))
}

/// Runs the crash soak and writes `crash-soak.json` into `o.out`.
pub fn crash_soak(o: &CrashSoakOptions) -> Result<CrashSoakReport> {
    std::fs::create_dir_all(&o.out).with_context(|| format!("creating {}", o.out.display()))?;
    let out = o.out.canonicalize()?;
    let run_dir = out.join("run");
    rollo::launcher::gateway_executable()?;
    let kills = schedule(o.kills, o.seed);
    let duration = kills.last().map_or(5.0, |k| k.1 + 3.0);
    let prefix = rollo::launcher::unique_prefix();
    let _hogs = if o.loaded {
        Some(crate::bench::Hogs::start()?)
    } else {
        None
    };
    let mut args: Vec<String> = [
        "up",
        "--scenario",
        &o.scenario,
        "--prefix",
        &prefix,
        "--gateway",
        "--foxglove",
        "127.0.0.1:0",
        "--set",
        &format!("supervisor.max_restarts={}", o.kills + 1),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(["--duration".into(), format!("{duration}")]);
    args.extend(["--out".into(), run_dir.display().to_string()]);
    args.extend([
        "--record".into(),
        run_dir.join("soak.mcap").display().to_string(),
    ]);
    for (v, t) in &kills {
        args.extend(["--kill".into(), format!("{v}@{t}")]);
    }
    let log = std::fs::File::create(out.join("up.log"))?;
    let started = Instant::now();
    let mut child = Command::new(std::env::current_exe()?)
        .args(&args)
        .stdout(Stdio::from(log.try_clone()?))
        .stderr(Stdio::from(log))
        .spawn()
        .context("starting rollo up")?;
    let pid = child.id();
    let (mut rss, mut fd) = ([0u64; 2], [0u64; 2]);
    let status = loop {
        if let Some(s) = child.try_wait()? {
            break s;
        }
        // A bench, not the set: it looks once a second.
        std::thread::sleep(Duration::from_secs(1));
        if started.elapsed() < Duration::from_secs(3) {
            continue;
        }
        if let (Some((r, _)), Some(f)) = (crate::soak::rss_kib(pid), crate::soak::fd_count(pid)) {
            if rss[0] == 0 {
                (rss[0], fd[0]) = (r, f);
            }
            (rss[1], fd[1]) = (r, f);
        }
    };
    if !status.success() {
        bail!(
            "rollo up failed ({status}); see {}",
            out.join("up.log").display()
        );
    }
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("report.json")).context("reading report.json")?,
    )?;
    let faults = report["faults"].as_array().cloned().unwrap_or_default();
    let group = |f: &dyn Fn(&str) -> bool| -> Vec<serde_json::Value> {
        faults
            .iter()
            .filter(|x| f(x["process"].as_str().unwrap_or("")))
            .cloned()
            .collect()
    };
    let observer = |n: &str| {
        n.parse::<Process>()
            .is_ok_and(|p| p.role() == Role::Observer)
    };
    let observers = group(&observer);
    let run = rollo_runtime::config::RunConfig::load(&run_dir.join("run.toml"))?;
    let rotors = run.scenario()?.rotors;
    let (recordings, rotor_commands, bad, cut) = check_recording(
        &run_dir.join("soak.mcap"),
        rotors.thrust_min,
        rotors.thrust_max,
    )?;
    let plant_failsafe_ticks =
        ServiceResult::read_counts::<PlantCounts>(&run_dir).map_or(0, |c| c.failsafe_ticks);
    let mut by_victim = std::collections::BTreeMap::new();
    for (v, _) in &kills {
        *by_victim.entry(v.to_string()).or_default() += 1;
    }
    let r = CrashSoakReport {
        kills: o.kills,
        deaths: faults.len(),
        by_victim,
        chain: figures(&group(&|n| !observer(n) && n != "allocator"), true),
        allocator: figures(&group(&|n| n == "allocator"), true),
        observer_safe_outputs: observers
            .iter()
            .map(|x| x["safe_outputs"].as_u64().unwrap_or(0))
            .sum(),
        observers: figures(&observers, false),
        plant_failsafe_ticks,
        launcher_rss_kib: rss,
        launcher_fds: fd,
        leftover_files: rollo_runtime::ipc::leftover_files(&prefix).len(),
        recordings,
        rotor_commands,
        bad_rotor_commands: bad,
        recordings_cut_short: cut,
        cycles: report["cycles"].as_u64().unwrap_or(0),
        deadline_misses: report["deadline_misses"].as_u64().unwrap_or(0),
        run_dir,
    };
    std::fs::write(
        out.join("crash-soak.json"),
        serde_json::to_string_pretty(&r)? + "\n",
    )?;
    Ok(r)
}

/// Prints the crash soak's figures.
pub fn print(r: &CrashSoakReport) {
    println!(
        "rollo crash soak: {} kills, {} deaths reported, {} cycles, {} deadline misses",
        r.kills, r.deaths, r.cycles, r.deadline_misses
    );
    println!("  victims: {:?}", r.by_victim);
    let p = |x: &Option<Percentiles>| {
        x.as_ref().map_or("-".to_string(), |p| {
            format!(
                "p50 {:.1} p99 {:.1} max {:.1}",
                p.p50_us / 1e3,
                p.p99_us / 1e3,
                p.max_us / 1e3
            )
        })
    };
    for (name, f) in [
        ("chain (not the allocator)", &r.chain),
        ("allocator", &r.allocator),
        ("observers", &r.observers),
    ] {
        println!(
            "  {name}: {} deaths, not restarted {}\n    detection ms {}\n    safe output ms {} ({} without)\n    control back ms {} ({} over 100 ms or never)",
            f.deaths,
            f.not_restarted,
            p(&f.detection_us),
            p(&f.safe_output_us),
            f.without_safe_output,
            p(&f.control_back_us),
            f.control_back_over_100_ms
        );
    }
    println!(
        "  observers' deaths followed by {} safe outputs; the plant's failsafe ticks (last plant) {}",
        r.observer_safe_outputs, r.plant_failsafe_ticks
    );
    println!(
        "  launcher RSS {} -> {} KiB, descriptors {} -> {}; prefix files left {}",
        r.launcher_rss_kib[0],
        r.launcher_rss_kib[1],
        r.launcher_fds[0],
        r.launcher_fds[1],
        r.leftover_files
    );
    println!(
        "  recordings {} ({} cut short by a kill): {} rotor commands, {} non-finite or out of bounds",
        r.recordings, r.recordings_cut_short, r.rotor_commands, r.bad_rotor_commands
    );
    println!("  run folder {}", r.run_dir.display());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_schedule_is_the_seed_s_and_never_kills_one_victim_twice_in_a_row() {
        let a = schedule(100, 7);
        assert_eq!(a, schedule(100, 7));
        assert_ne!(a, schedule(100, 8));
        assert_eq!(a.len(), 100);
        assert!(a.windows(2).all(|w| w[0].0 != w[1].0));
        assert!(
            a.windows(2)
                .all(|w| (1.0..=2.0 + 1e-9).contains(&(w[1].1 - w[0].1)))
        );
        for v in VICTIMS {
            assert!(a.iter().any(|k| k.0 == v), "{v} never killed");
        }
    }
}
