//! The run report: what the set itself knows (histograms, counters,
//! estimates, commands, faults), and the truth where a plant publishes it.

use std::path::PathBuf;

use anyhow::Result;
use rollo_model::simulation::{Sample, Scenario, Summary, saturated_time, tracked_norm};
use rollo_runtime::config::RunConfig;
use rollo_runtime::counts::{ControllerCounts, PlantCounts, RecorderCounts};
use rollo_runtime::histogram::{Latency, Percentiles};
use rollo_runtime::process::Process;
use rollo_runtime::record::PoseRow;
use rollo_runtime::results::ServiceResult;
use serde::Serialize;

use super::deaths::FaultRecord;
use crate::plot;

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

impl ProcessReport {
    /// Its typed counters (`rollo_runtime::counts`).
    pub fn counts<C: serde::de::DeserializeOwned>(&self) -> C {
        rollo_runtime::counts::from_map(&self.counters)
    }
}

/// Tracking figures over the axes with feedback.
#[derive(Debug, Clone, Serialize)]
pub struct Tracking {
    /// Where the figures come from: `"truth"` (the plant's true state,
    /// `trajectory.csv`) or, with no plant in the set (drivers in its
    /// place), `"controller"` (the law's own error on the estimates,
    /// `control.csv`).
    pub source: &'static str,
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
    /// min λ·n (N); `None` without the truth (the set does not measure it).
    pub min_normal_force_n: Option<f64>,
}

/// What the recorder wrote.
#[derive(Debug, Clone, Serialize)]
pub struct RecordingReport {
    /// The MCAP file (the first part).
    pub file: String,
    /// The files written: `file`, then the parts beside it (`STEM.N.mcap`).
    pub parts: Vec<String>,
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

/// The processes of the chain, whose CPU the report adds up (the plant
/// stands in for the robot and is not part of it).
pub const CHAIN: [Process; 4] = [
    Process::Estimator,
    Process::Controller,
    Process::Allocator,
    Process::TerrainMap,
];

/// The latency histograms of the report (µs).
#[derive(Debug, Clone, Serialize)]
pub struct Latencies {
    /// The controller's wake-up: with `trigger = "estimate"` the estimate
    /// hop (estimate published → controller woken), with `trigger =
    /// "timer"` how late the timer woke it.
    pub wake: Percentiles,
    /// IMU hop: sample published by the plant (or IMU driver) → estimator woken.
    pub imu_hop: Percentiles,
    /// Estimator stage: woken → estimate published (before its notify).
    pub estimator_stage: Percentiles,
    /// Controller cycle: woken → wrench request published (before its
    /// notify), terrain included.
    pub cycle: Percentiles,
    /// Wrench hop: request published → allocator woken.
    pub wrench_hop: Percentiles,
    /// Allocator stage: woken → rotor command published (before its notify).
    pub allocator_stage: Percentiles,
    /// Time inside the cycle spent obtaining the terrain jet.
    pub terrain_query: Percentiles,
    /// Terrain query sent → answer published by the server.
    pub terrain_turnaround: Percentiles,
    /// IMU sample → rotor command published (at the allocator).
    pub end_to_end: Percentiles,
}

/// The contact and the rotors as the plant saw them (10 ms records).
#[derive(Debug, Clone, Serialize)]
pub struct ContactFigures {
    /// Records checked.
    pub checks: u64,
    /// Records with λ·n < 0 (the sphere would leave the ground).
    pub lift_off_samples: u64,
    /// Lift-off episodes.
    pub lift_off_episodes: u64,
    /// Records with |λ_t| > μ λ·n (the sphere would slip).
    pub slip_samples: u64,
    /// Slip episodes.
    pub slip_episodes: u64,
    /// min λ·n (N).
    pub min_normal_force_n: f64,
    /// max |λ_t|/λ·n where λ·n > 0: the friction the run needed.
    pub max_required_friction: f64,
    /// Time with τ not produced on the axes served first (s): x, y of a
    /// governed path, every axis otherwise.
    pub saturated_time_s: f64,
    /// ψ at the end (rad).
    pub psi_final_rad: f64,
    /// max |ψ| (rad).
    pub psi_max_abs_rad: f64,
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
    /// Duration (s): the run's, as asked.
    pub duration_s: f64,
    /// How long it ran (s): from the set's start to its stop, wall time;
    /// below `duration_s` when it was interrupted.
    pub ran_s: f64,
    /// The signal that stopped the run before its end (`SIGINT`: Ctrl-C,
    /// `SIGTERM`: a service manager's stop), or null.
    pub interrupted: Option<String>,
    /// Controller cycles run.
    pub cycles: u64,
    /// Cycles whose wrench request missed the plant's next tick, plus skipped cycles.
    pub deadline_misses: u64,
    /// Control period (µs).
    pub period_us: u64,
    /// Latency percentiles (µs): p50, p99, p999, p9999, max, count.
    pub latency_us: Latencies,
    /// Tracking: from the true state where a plant publishes it, else
    /// from the controller's own errors; `None` when neither was recorded.
    pub tracking: Option<Tracking>,
    /// The governed reference's figures (path error after the transition,
    /// path rate, speed against the paper's, the governor's cost), from the
    /// true contact point (the estimate's without a plant) and the
    /// controller's path times; `None` without a governor.
    pub path: Option<crate::sim::GovernorReport>,
    /// The contact as the plant saw it at its 10 ms records; `None` without
    /// a plant.
    pub contact: Option<ContactFigures>,
    /// The estimate against the plant's true state at the 10 ms record
    /// times; `None` when the estimator wrote no `estimates.csv` (another
    /// program in its place).
    pub estimation: Option<Estimation>,
    /// The recording, when `--record` was given: file, messages, missed.
    pub recording: Option<RecordingReport>,
    /// The processes.
    pub processes: Vec<ProcessReport>,
    /// CPU of the chain — estimator, controller, allocator, terrain-map —
    /// in % of one core over the run.
    pub chain_cpu_percent: f64,
    /// CPU of every process of the set (% of one core).
    pub set_cpu_percent: f64,
    /// Processes left out (`--without`).
    pub without: Vec<Process>,
    /// iceoryx2 files of the prefix left after the run (must be 0).
    pub leftover_iceoryx2_files: usize,
    /// Dead nodes whose resources were cleaned.
    pub dead_nodes_cleaned: usize,
    /// Processes that died while the set ran, and what followed.
    pub faults: Vec<FaultRecord>,
    /// Restarts (count).
    pub restarts: usize,
    /// The CPU latency QoS the launcher held for the run, or why not.
    pub pm_qos: rollo_runtime::pm_qos::PmQosReport,
    /// Inputs refused by their receivers, `process/input/reason` → count
    /// (non-zero only; sequence gaps are counted apart, they refuse nothing).
    pub inputs_rejected: std::collections::BTreeMap<String, u64>,
    /// Their sum (count).
    pub inputs_rejected_total: u64,
    /// Samples lost upstream (sequence gaps), `process/input` → count.
    pub sequence_gaps: std::collections::BTreeMap<String, u64>,
    /// Messages corrupted by `[[faults]]` injection, per process (count).
    pub faults_injected: std::collections::BTreeMap<String, u64>,
    /// Rows of the per-10-ms records dropped because a process's writer
    /// fell behind, per process (count; non-zero only).
    pub record_rows_dropped: std::collections::BTreeMap<String, u64>,
    /// The output folder.
    pub out_dir: PathBuf,
}

pub(crate) fn make_report(
    run: &RunConfig,
    scenario: &Scenario,
    names: &[Process],
    without: &[Process],
    leftovers: usize,
    cleaned: usize,
) -> Result<Report> {
    let out = &run.out_dir;
    let results: Vec<ServiceResult> = names
        .iter()
        .map(|n| ServiceResult::read(out, n.name()))
        .collect::<Result<_, _>>()?;
    let get = |p: Process| results.iter().find(|r| r.name == p.name());
    let empty = ServiceResult::default();
    let ctl = get(Process::Controller).unwrap_or(&empty);
    let ctl_counts: ControllerCounts = ctl.counts();
    let alloc = get(Process::Allocator).unwrap_or(&empty);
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
    let est = get(Process::Estimator).unwrap_or(&empty);
    let imu_hop = hist(est, "imu_hop", "imu_hop")?;
    let est_stage = hist(est, "stage", "estimator_stage")?;
    let wrench_hop = hist(alloc, "wrench_hop", "wrench_hop")?;
    let alloc_stage = hist(alloc, "stage", "allocator_stage")?;
    plot::latency_percentiles(
        &out.join("latency.svg"),
        &format!(
            "{} latency, period {} µs",
            run.scenario_name, run.deployment.period_us
        ),
        &[
            ("IMU hop", &imu_hop),
            ("estimator stage", &est_stage),
            ("controller wake-up", &wake),
            ("cycle", &cycle),
            ("wrench hop", &wrench_hop),
            ("allocator stage", &alloc_stage),
            ("terrain in cycle", &terrain),
            ("terrain turnaround", &turnaround),
            ("end to end", &e2e),
        ],
        run.deployment.period_us as f64,
    )?;
    // The truth where a plant wrote it, else what the controller recorded.
    let (source, file) = if out.join("trajectory.csv").exists() {
        ("truth", "trajectory.csv")
    } else {
        ("controller", "control.csv")
    };
    let samples = match rollo_runtime::record::read_csv(&out.join(file)) {
        Ok(s) => s,
        Err(_) if !out.join(file).exists() => vec![],
        Err(e) => return Err(e.into()),
    };
    // A governed run's law tracks the governor's target, which the plant
    // does not know: its tracking figures are the controller's errors.
    let tracking = match rollo_runtime::record::read_csv(&out.join("control.csv")) {
        Ok(control) if scenario.governor.is_some() => tracking(
            &control,
            "controller",
            run.scenario.settle_fraction,
            scenario,
        ),
        _ => tracking(&samples, source, run.scenario.settle_fraction, scenario),
    };
    let plant = get(Process::Plant);
    let contact = plant
        .filter(|_| source == "truth" && !samples.is_empty())
        .map(|p| contact_figures(p, &samples, scenario));
    let path = scenario.governor.and_then(|settings| {
        let end_us = ctl_counts.governor_transition_end_us?;
        // The controller's path time at each record instant.
        let control = rollo_runtime::record::read_csv(&out.join("control.csv")).ok()?;
        let by_t: std::collections::HashMap<u64, (f64, f64)> = control
            .iter()
            .map(|c| ((c.t * 1e6).round() as u64, (c.path_time, c.path_rate)))
            .collect();
        let joined: Vec<Sample> = samples
            .iter()
            .filter_map(|s| {
                let (path_time, path_rate) = *by_t.get(&((s.t * 1e6).round() as u64))?;
                Some(Sample {
                    path_time,
                    path_rate,
                    ..*s
                })
            })
            .collect();
        let g = rollo_model::governor::Governor::new(&scenario.law, scenario.body, settings);
        let cost = ctl.latency("governor").summary();
        let ns = |us: f64| (us * 1e3).round() as u64;
        Some(crate::sim::governor_report(
            &g,
            end_us as f64 * 1e-6,
            &joined,
            [ns(cost.p50_us), ns(cost.p99_us), ns(cost.max_us)],
        ))
    });
    if !samples.is_empty() {
        plot::terrain_with_path(&out.join("terrain.svg"), scenario, &samples)?;
        plot::errors(&out.join("errors.svg"), scenario, &samples)?;
    }
    let processes: Vec<ProcessReport> = results
        .iter()
        .map(|r| ProcessReport {
            name: r.name.clone(),
            pid: r.pid,
            core: r.realtime.core,
            priority: r.realtime.priority,
            memory_locked: r.realtime.memory_locked,
            refused: r.realtime.refused.clone(),
            cpu_time_us: r.cpu_time_us,
            cpu_percent_of_one_core: r.cpu_percent_of_one_core(),
            counters: r.counters.clone(),
        })
        .collect();
    let CounterTotals {
        inputs_rejected,
        sequence_gaps,
        faults_injected,
        record_rows_dropped,
    } = counter_totals(&results);
    Ok(Report {
        scenario: run.scenario_name.clone(),
        lockstep: run.lockstep,
        prefix: run.prefix.clone(),
        duration_s: run.duration_s,
        ran_s: run.duration_s,
        interrupted: None,
        cycles: ctl_counts.cycles,
        deadline_misses: ctl_counts.deadline_misses,
        period_us: run.deployment.period_us,
        latency_us: Latencies {
            wake: wake.summary(),
            imu_hop: imu_hop.summary(),
            estimator_stage: est_stage.summary(),
            cycle: cycle.summary(),
            wrench_hop: wrench_hop.summary(),
            allocator_stage: alloc_stage.summary(),
            terrain_query: terrain.summary(),
            terrain_turnaround: turnaround.summary(),
            end_to_end: e2e.summary(),
        },
        tracking,
        path,
        contact,
        estimation: match (
            rollo_runtime::record::read_poses(&out.join("truth.csv")),
            rollo_runtime::record::read_poses(&out.join("estimates.csv")),
        ) {
            (Ok(t), Ok(e)) => estimation_errors(&t, &e),
            _ => None,
        },
        recording: get(Process::Recorder).map(|r| {
            let c: RecorderCounts = r.counts();
            RecordingReport {
                file: r.notes.first().cloned().unwrap_or_default(),
                parts: r.notes.clone(),
                messages: c.messages,
                missed: c.missed,
            }
        }),
        chain_cpu_percent: processes
            .iter()
            .filter(|p| CHAIN.iter().any(|c| c.name() == p.name))
            .map(|p| p.cpu_percent_of_one_core)
            .sum(),
        set_cpu_percent: processes.iter().map(|p| p.cpu_percent_of_one_core).sum(),
        processes,
        without: without.to_vec(),
        leftover_iceoryx2_files: leftovers,
        dead_nodes_cleaned: cleaned,
        faults: vec![],
        restarts: 0,
        pm_qos: Default::default(),
        inputs_rejected_total: inputs_rejected.values().sum(),
        inputs_rejected,
        sequence_gaps,
        faults_injected,
        record_rows_dropped,
        out_dir: out.clone(),
    })
}

/// The plant's contact counters and the figures of its records.
fn contact_figures(
    plant: &ServiceResult,
    samples: &[Sample],
    scenario: &Scenario,
) -> ContactFigures {
    let c: PlantCounts = plant.counts();
    let summary = Summary::of(samples, 0.02, scenario.law.tracked_axes());
    ContactFigures {
        checks: c.contact_checks,
        lift_off_samples: c.contact_lost_samples,
        lift_off_episodes: c.contact_lost_episodes,
        slip_samples: c.slip_samples,
        slip_episodes: c.slip_episodes,
        min_normal_force_n: summary.map_or(f64::NAN, |s| s.min_normal_force),
        max_required_friction: summary.map_or(f64::NAN, |s| s.max_required_friction),
        saturated_time_s: saturated_time(samples, scenario.primary_axes(), 1e-6),
        psi_final_rad: samples.last().map_or(0.0, |s| s.psi),
        psi_max_abs_rad: samples.iter().map(|s| s.psi.abs()).fold(0.0, f64::max),
    }
}

/// The report's sums of the processes' counters, non-zero only.
#[derive(Default)]
struct CounterTotals {
    /// `process/input/reason` → count.
    inputs_rejected: std::collections::BTreeMap<String, u64>,
    /// `process/input` → count.
    sequence_gaps: std::collections::BTreeMap<String, u64>,
    /// process → count.
    faults_injected: std::collections::BTreeMap<String, u64>,
    /// process → count.
    record_rows_dropped: std::collections::BTreeMap<String, u64>,
}

/// The refusals, gaps, injections and dropped record rows in the
/// processes' counters (`input.{input}.{reason}`, `faults_injected`,
/// `record_rows_dropped`).
fn counter_totals(results: &[ServiceResult]) -> CounterTotals {
    let mut t = CounterTotals::default();
    let (rejected, gaps) = (&mut t.inputs_rejected, &mut t.sequence_gaps);
    for r in results {
        for (k, &v) in &r.counters {
            if v > 0 {
                match k.as_str() {
                    "faults_injected" => t.faults_injected.insert(r.name.clone(), v),
                    "record_rows_dropped" => t.record_rows_dropped.insert(r.name.clone(), v),
                    _ => None,
                };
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
    t
}

/// The tracking figures of `samples` (from `source`), over the law's axes
/// with feedback.
fn tracking(
    samples: &[Sample],
    source: &'static str,
    settle_fraction: f64,
    scenario: &Scenario,
) -> Option<Tracking> {
    let tracked = scenario.law.tracked_axes();
    let s = Summary::of(samples, settle_fraction, tracked)?;
    let norm = |e: &nalgebra::Vector3<f64>| tracked_norm(e, tracked);
    Some(Tracking {
        source,
        rms_error: s.rms_error,
        initial_error: s.initial_error,
        max_error_after_settle: s.settle_time.map(|_| s.max_error_after_settle),
        settle_time_s: s.settle_time,
        rms_error_after_settle: s.settle_time.map(|ts| {
            let after: Vec<f64> = samples
                .iter()
                .filter(|x| x.t >= ts - 1e-9)
                .map(|x| norm(&x.error))
                .collect();
            (after.iter().map(|e| e * e).sum::<f64>() / after.len().max(1) as f64).sqrt()
        }),
        final_error: s.final_error,
        error_at_1_5_s: samples
            .iter()
            .find(|x| (x.t - 1.5).abs() < 1e-9)
            .map(|x| norm(&x.error)),
        tracked_axes: tracked,
        min_normal_force_n: (source == "truth").then_some(s.min_normal_force),
    })
}
