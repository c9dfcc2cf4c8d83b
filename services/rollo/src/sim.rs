//! `rollo sim`: the paper's experiment, model-in-the-loop in one process.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rollo_model::control::Law;
use rollo_model::simulation::{ClosedLoop, ControlMode, Sample, Scenario, Summary, tracked_norm};
use serde::Serialize;

use crate::plot;

/// What `summary.json` holds.
#[derive(Debug, Clone, Serialize)]
pub struct SimReport {
    /// Scenario name.
    pub scenario: String,
    /// "continuous" or the zero-order-hold rate.
    pub control: String,
    /// Control rate (Hz), if sampled.
    pub control_rate_hz: Option<f64>,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Unit of the error: rad/s (angular velocity) or m (trajectory, x/y; ψ in rad).
    pub error_unit: String,
    /// Which error components the figures cover (those with feedback).
    pub tracked_axes: [bool; 3],
    /// |e(0)|.
    pub initial_error: f64,
    /// |e| at the end.
    pub final_error: f64,
    /// max |e|.
    pub peak_error: f64,
    /// |e| at t = 1.5 s (the paper's check), if the run reaches it.
    pub error_at_1_5_s: Option<f64>,
    /// e at t = 1.5 s, per component.
    pub error_vector_at_1_5_s: Option<[f64; 3]>,
    /// First time after which |e| ≤ settle_fraction·|e(0)| (s).
    pub settle_time_s: Option<f64>,
    /// The settle band.
    pub settle_fraction: f64,
    /// max |e| after settling.
    pub max_error_after_settle: Option<f64>,
    /// RMS of |e|.
    pub rms_error: f64,
    /// max |τ| (N·m for eq 18; mixed N and N·m for eq 28).
    pub peak_generalized_force: f64,
    /// min λ·n (N).
    pub min_normal_force_n: f64,
    /// max |λ_t|/λ_n over the samples in contact: the friction coefficient needed not to slip.
    pub max_required_friction: f64,
    /// Samples (of `samples`) with λ·n ≤ 0, where the sphere would leave the ground.
    pub contact_lost_samples: usize,
    /// Ideal rotor thrust range (N), minimum-norm allocation.
    pub thrust_range_n: [f64; 2],
    /// "ideal" or "bounded".
    pub actuators: String,
    /// Time with τ not fully produced by the rotors (s).
    pub saturated_time_s: f64,
    /// max |unallocated τ|.
    pub peak_unallocated: f64,
    /// Number of rows in trajectory.csv.
    pub samples: usize,
    /// Why the run stopped before its duration, if it did.
    pub stopped_early: Option<String>,
}

/// Runs `scenario` and writes the outputs into `out`. Returns the report.
pub fn run(
    scenario: &Scenario,
    mode: ControlMode,
    settle_fraction: f64,
    out: &Path,
) -> Result<SimReport> {
    std::fs::create_dir_all(out)
        .with_context(|| format!("creating output folder {}", out.display()))?;
    let mut sim = ClosedLoop::new(scenario, mode)?;
    let mut samples: Vec<Sample> = Vec::with_capacity((scenario.duration / 0.01) as usize + 2);
    // A run the plant cannot continue (the sphere rolled where it cannot
    // touch at one point) still writes what it has, and says why it stopped.
    let stopped_early = sim
        .run(scenario.duration, 0.01, |s| samples.push(*s))
        .err()
        .map(|e| format!("simulating {}: {e}", scenario.name));
    if samples.is_empty()
        && let Some(why) = stopped_early
    {
        anyhow::bail!("{why}");
    }
    let tracked = scenario.law.tracked_axes();
    let summary = Summary::of(&samples, settle_fraction, tracked).context("no samples")?;
    let at = samples.iter().find(|s| (s.t - 1.5).abs() < 1e-9);
    let tracked_norm = |e: &nalgebra::Vector3<f64>| tracked_norm(e, tracked);
    let report = SimReport {
        scenario: scenario.name.clone(),
        control: match mode {
            ControlMode::Continuous => "continuous".into(),
            ControlMode::ZeroOrderHold { rate_hz } => format!("zero-order hold at {rate_hz} Hz"),
        },
        control_rate_hz: match mode {
            ControlMode::Continuous => None,
            ControlMode::ZeroOrderHold { rate_hz } => Some(rate_hz),
        },
        duration_s: scenario.duration,
        error_unit: match scenario.law {
            Law::AngularVelocity { .. } => "rad/s".into(),
            Law::Trajectory { .. } => "m (x, y), rad (psi)".into(),
        },
        initial_error: summary.initial_error,
        final_error: summary.final_error,
        peak_error: summary.peak_error,
        error_at_1_5_s: at.map(|s| tracked_norm(&s.error)),
        tracked_axes: tracked,
        error_vector_at_1_5_s: at.map(|s| s.error.into()),
        settle_time_s: summary.settle_time,
        settle_fraction,
        max_error_after_settle: summary.settle_time.map(|_| summary.max_error_after_settle),
        rms_error: summary.rms_error,
        peak_generalized_force: summary.peak_generalized_force,
        min_normal_force_n: summary.min_normal_force,
        max_required_friction: summary.max_required_friction,
        contact_lost_samples: summary.contact_lost_samples,
        thrust_range_n: [summary.min_thrust, summary.peak_thrust],
        actuators: match scenario.actuation {
            rollo_model::simulation::Actuation::Ideal => "ideal".into(),
            rollo_model::simulation::Actuation::Bounded(_) => "bounded".into(),
        },
        saturated_time_s: summary.saturated_time,
        peak_unallocated: summary.peak_unallocated,
        samples: samples.len(),
        stopped_early: stopped_early.clone(),
    };
    rollo_runtime::record::write_csv(&out.join("trajectory.csv"), &samples)?;
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(out.join("summary.json"), json + "\n")
        .with_context(|| format!("writing {}", out.join("summary.json").display()))?;
    plot::terrain_with_path(&out.join("terrain.svg"), scenario, &samples)?;
    plot::errors(&out.join("errors.svg"), scenario, &samples)?;
    if let Some(why) = stopped_early {
        print_summary(&report, out);
        anyhow::bail!("{why}");
    }
    Ok(report)
}

/// Prints the summary for a person.
pub fn print_summary(r: &SimReport, out: &Path) {
    let unit = &r.error_unit;
    println!(
        "rollo sim: {} ({}), {} s",
        r.scenario, r.control, r.duration_s
    );
    println!(
        "  error |e|       initial {:.6}  final {:.3e}  peak {:.6}  [{unit}]",
        r.initial_error, r.final_error, r.peak_error
    );
    if let Some(e) = r.error_at_1_5_s {
        println!("  error at 1.5 s  {e:.3e} [{unit}]");
    }
    match r.settle_time_s {
        Some(t) => println!(
            "  settle time     {t:.2} s (|e| within {:.0}% of |e(0)| from then on)",
            r.settle_fraction * 100.0
        ),
        None => println!(
            "  settle time     never (|e| ends outside {:.0}% of |e(0)|)",
            r.settle_fraction * 100.0
        ),
    }
    println!("  peak |tau|      {:.4}", r.peak_generalized_force);
    println!(
        "  min normal force {:.4} N   max friction needed {:.4}   samples off the ground {}",
        r.min_normal_force_n, r.max_required_friction, r.contact_lost_samples
    );
    println!(
        "  thrusts ({})   [{:.3}, {:.3}] N",
        r.actuators, r.thrust_range_n[0], r.thrust_range_n[1]
    );
    if r.actuators == "bounded" {
        println!(
            "  saturated       {:.2} s of {} s, peak unallocated |tau| {:.4}",
            r.saturated_time_s, r.duration_s, r.peak_unallocated
        );
    }
    if let Some(why) = &r.stopped_early {
        println!("  STOPPED EARLY   {why}");
    }
    println!(
        "  wrote {}/{{trajectory.csv, summary.json, terrain.svg, errors.svg}}",
        out.display()
    );
}

/// A fresh output folder under the current directory: `runs/<prefix>-<time>`.
pub fn fresh_out_dir(prefix: &str) -> PathBuf {
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_millis())
        .unwrap_or(0);
    PathBuf::from("runs").join(format!("{prefix}-{stamp}"))
}
