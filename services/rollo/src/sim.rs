//! `rollo sim`: the paper's experiment, model-in-the-loop in one process.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use rollo_model::control::Law;
use rollo_model::governor::Governor;
use rollo_model::simulation::{
    ClosedLoop, ControlMode, Sample, Scenario, Summary, saturated_time, tracked_norm,
};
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
    /// The contact as the plant checked it at every control instant.
    pub contact: ContactReport,
    /// ψ at the end and its largest |ψ| (rad): the spin about the normal.
    pub psi_final_rad: f64,
    /// max |ψ| over the run (rad).
    pub psi_max_abs_rad: f64,
    /// The governed reference's figures, if the scenario has a governor.
    pub governor: Option<GovernorReport>,
    /// What the online identification found, if the scenario identifies.
    pub identification: Option<IdentificationReport>,
}

/// The online identification's estimates against the plant's truth, both
/// relative to the model, the truth as motion can tell it (the rotors'
/// mean gain 1: mass and drag over it).
#[derive(Debug, Clone, Serialize)]
pub struct IdentificationReport {
    /// The estimates at the end: mass, inertia and drag scale
    /// (dimensionless).
    pub final_scales: [f64; 3],
    /// The rotors' gains at the end (dimensionless; mean 1).
    pub final_rotor_gains: [f64; 6],
    /// The truth: mass, inertia and drag scale.
    pub true_scales: [f64; 3],
    /// The truth: the rotors' gains.
    pub true_rotor_gains: [f64; 6],
    /// From when on the mass scale stays within 3 % of the truth (s);
    /// `None`: it does not by the end.
    pub mass_within_3_percent_from_s: Option<f64>,
    /// Updates made, and observations that excited nothing (counts).
    pub updates: u64,
    /// Observations that excited no parameter (count).
    pub not_excited: u64,
}

/// The identification's report, and its estimates over time into
/// `identified.csv` (t, mass and drag scale, six gains).
fn identification_report(
    scenario: &Scenario,
    sim: &ClosedLoop,
    out: &Path,
) -> Result<Option<IdentificationReport>> {
    let Some(last) = sim.parameters() else {
        return Ok(None);
    };
    let model = &scenario.body;
    let truth = scenario.plant_body.unwrap_or(*model);
    let gains = scenario.plant_rotors.map_or([1.0; 6], |r| r.gains);
    let mean = gains.iter().sum::<f64>() / 6.0;
    let coefficient = |b: &rollo_model::dynamics::Body| b.drag.map_or(0.0, |d| d.coefficient);
    let true_mass = truth.mass / model.mass / mean;
    let true_inertia = truth.inertia_body[(0, 0)] / model.inertia_body[(0, 0)] / mean;
    let true_drag = match coefficient(model) {
        0.0 => 1.0,
        c => coefficient(&truth) / c / mean,
    };
    let mut csv = String::from(
        "t,mass_scale,inertia_scale,drag_scale,gain_1,gain_2,gain_3,gain_4,gain_5,gain_6\n",
    );
    let mut from = None;
    for i in &sim.identified {
        let p = i.parameters;
        csv.push_str(&format!(
            "{},{},{},{}",
            i.t, p.mass_scale, p.inertia_scale, p.drag_scale
        ));
        for k in p.rotor_gains {
            csv.push_str(&format!(",{k}"));
        }
        csv.push('\n');
        let within = (p.mass_scale / true_mass - 1.0).abs() <= 0.03;
        from = match (within, from) {
            (true, None) => Some(i.t),
            (true, f) => f,
            (false, _) => None,
        };
    }
    let path = out.join("identified.csv");
    std::fs::write(&path, csv).with_context(|| format!("writing {}", path.display()))?;
    let counts = sim.identification_counts().unwrap_or_default();
    Ok(Some(IdentificationReport {
        final_scales: [last.mass_scale, last.inertia_scale, last.drag_scale],
        final_rotor_gains: last.rotor_gains,
        true_scales: [true_mass, true_inertia, true_drag],
        true_rotor_gains: gains.map(|k| k / mean),
        mass_within_3_percent_from_s: from,
        updates: counts.updated,
        not_excited: counts.not_excited,
    }))
}

/// Lift-off and slip as the plant saw them.
#[derive(Debug, Clone, Serialize)]
pub struct ContactReport {
    /// Control instants checked.
    pub checks: u64,
    /// Instants with λ·n < 0 (the sphere would leave the ground).
    pub lift_off_instants: u64,
    /// Lift-off episodes.
    pub lift_off_episodes: u64,
    /// First lift-off (s).
    pub first_lift_off_s: Option<f64>,
    /// Instants with |λ_t| > μ λ·n (the sphere would slip).
    pub slip_instants: u64,
    /// Slip episodes.
    pub slip_episodes: u64,
    /// First slip (s).
    pub first_slip_s: Option<f64>,
    /// μ of the check.
    pub friction: f64,
}

/// What the governor made of the reference (after its transition).
#[derive(Debug, Clone, Serialize)]
pub struct GovernorReport {
    /// When the transition from the robot's state ended (s).
    pub transition_end_s: f64,
    /// For a path: RMS distance from the contact point to the path after the
    /// transition (m); for an angular-velocity profile: RMS distance from ω
    /// to the profile (rad/s).
    pub path_error_rms: f64,
    /// The largest such distance after the transition (m, or rad/s).
    pub path_error_max: f64,
    /// "m" or "rad/s".
    pub path_error_unit: String,
    /// For a path: `path_error_rms` in m (`None` for a profile).
    pub path_error_rms_m: Option<f64>,
    /// For a path: `path_error_max` in m.
    pub path_error_max_m: Option<f64>,
    /// For an angular-velocity profile: `path_error_rms` in rad/s.
    pub profile_error_rms_radps: Option<f64>,
    /// For an angular-velocity profile: `path_error_max` in rad/s.
    pub profile_error_max_radps: Option<f64>,
    /// Mean path rate σ after the transition (1 = the paper's timing).
    pub path_rate_mean: f64,
    /// σ at the end.
    pub path_rate_final: f64,
    /// Mean speed along the path after the transition (m/s; rad/s² of the
    /// profile's ω̇ for an angular-velocity profile).
    pub speed_along_path: f64,
    /// The same at the paper's timing (σ = 1).
    pub reference_speed: f64,
    /// The governor's cost per control cycle (ns): median, 99th, max.
    pub cost_ns_p50_p99_max: [u64; 3],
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
    let log = sim.contact;
    let contact = ContactReport {
        checks: log.checks,
        lift_off_instants: log.lost,
        lift_off_episodes: log.lost_episodes,
        first_lift_off_s: log.first_lost,
        slip_instants: log.slipping,
        slip_episodes: log.slip_episodes,
        first_slip_s: log.first_slip,
        friction: scenario.friction,
    };
    let governor = sim.governor.as_ref().and_then(|g| {
        let mut cost: Vec<u32> = sim.governor_ns.clone();
        cost.sort_unstable();
        let pct = |p: f64| -> u64 {
            cost.get(((cost.len().max(1) - 1) as f64 * p).round() as usize)
                .map_or(0, |&c| u64::from(c))
        };
        let end = g.progress()?.transition_end;
        Some(governor_report(
            g,
            end,
            &samples,
            [pct(0.5), pct(0.99), pct(1.0)],
        ))
    });
    // Time with τ not produced on the axes the allocator serves first.
    let saturated_time = saturated_time(&samples, scenario.primary_axes(), 1e-6);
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
        saturated_time_s: saturated_time,
        peak_unallocated: summary.peak_unallocated,
        samples: samples.len(),
        stopped_early: stopped_early.clone(),
        contact,
        psi_final_rad: samples.last().map_or(0.0, |s| s.psi),
        psi_max_abs_rad: samples.iter().map(|s| s.psi.abs()).fold(0.0, f64::max),
        governor,
        identification: identification_report(scenario, &sim, out)?,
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

/// The governor's figures from a run's samples, whose path times it set,
/// after its transition ended at `transition_end` (s); `cost_ns`: its cost
/// per cycle (median, 99th, max).
pub fn governor_report(
    g: &Governor,
    transition_end: f64,
    samples: &[Sample],
    cost_ns: [u64; 3],
) -> GovernorReport {
    let after: Vec<&Sample> = samples
        .iter()
        .filter(|s| s.t >= transition_end && s.path_time.is_finite())
        .collect();
    let trajectory = g.follows_path();
    let dist: Vec<f64> = after
        .iter()
        .filter_map(|s| {
            if trajectory {
                g.distance_to_path(s.contact.xy(), s.path_time, 0.5)
            } else {
                g.distance_to_profile(&s.omega, s.path_time, 0.5)
            }
        })
        .collect();
    let mean = |v: &mut dyn Iterator<Item = f64>| {
        let (n, sum) = v.fold((0usize, 0.0), |(n, a), x| (n + 1, a + x));
        if n == 0 { f64::NAN } else { sum / n as f64 }
    };
    let rms = (dist.iter().map(|d| d * d).sum::<f64>() / dist.len().max(1) as f64).sqrt();
    let max = dist.iter().copied().fold(0.0, f64::max);
    GovernorReport {
        transition_end_s: transition_end,
        path_error_rms: rms,
        path_error_max: max,
        path_error_unit: if trajectory { "m" } else { "rad/s" }.into(),
        path_error_rms_m: trajectory.then_some(rms),
        path_error_max_m: trajectory.then_some(max),
        profile_error_rms_radps: (!trajectory).then_some(rms),
        profile_error_max_radps: (!trajectory).then_some(max),
        path_rate_mean: mean(&mut after.iter().map(|s| s.path_rate)),
        path_rate_final: after.last().map_or(f64::NAN, |s| s.path_rate),
        speed_along_path: mean(
            &mut after
                .iter()
                .map(|s| s.path_rate * g.nominal_speed(s.path_time)),
        ),
        reference_speed: mean(&mut after.iter().map(|s| g.nominal_speed(s.path_time))),
        cost_ns_p50_p99_max: cost_ns,
    }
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
        _ if r.initial_error == 0.0 => {
            println!("  settle time     - (no initial error: |e(0)| = 0, nothing to settle)")
        }
        Some(t) => println!(
            "  settle time     {t:.2} s (|e| within {:.0}% of |e(0)| from then on)",
            r.settle_fraction * 100.0
        ),
        None => println!(
            "  settle time     never (|e| ends outside {:.0}% of |e(0)|)",
            r.settle_fraction * 100.0
        ),
    }
    println!(
        "  peak |tau|      {:.4} {}",
        r.peak_generalized_force,
        if r.error_unit == "rad/s" {
            "[N·m]"
        } else {
            // θ_t = [x_C, y_C, ψ]: τ_1, τ_2 in N, τ_3 in N·m.
            "[the norm of tau_1, tau_2 (N) and tau_3 (N·m), in the law's coordinates x_C, y_C, psi]"
        }
    );
    println!(
        "  min normal force {:.4} N   max friction needed {:.4}",
        r.min_normal_force_n, r.max_required_friction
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
    let c = &r.contact;
    println!(
        "  contact         lift-off at {} of {} control instants ({} episodes{}), slip (mu {}) at {} ({} episodes{})",
        c.lift_off_instants,
        c.checks,
        c.lift_off_episodes,
        c.first_lift_off_s
            .map_or(String::new(), |t| format!(", first at {t:.3} s")),
        c.friction,
        c.slip_instants,
        c.slip_episodes,
        c.first_slip_s
            .map_or(String::new(), |t| format!(", first at {t:.3} s")),
    );
    println!(
        "  psi             final {:.4} rad, max |psi| {:.4} rad",
        r.psi_final_rad, r.psi_max_abs_rad
    );
    if let Some(g) = &r.governor {
        println!(
            "  governor        transition until {:.2} s; after it path error rms {:.4} max {:.4} [{}]",
            g.transition_end_s, g.path_error_rms, g.path_error_max, g.path_error_unit
        );
        println!(
            "                  path rate mean {:.3} final {:.3} (1 = the paper's timing): speed {:.3} against the paper's {:.3} [{}]",
            g.path_rate_mean,
            g.path_rate_final,
            g.speed_along_path,
            g.reference_speed,
            if g.path_error_unit == "m" {
                "m/s"
            } else {
                "rad/s2"
            }
        );
        let [p50, p99, max] = g.cost_ns_p50_p99_max;
        println!("                  cost per cycle p50 {p50} ns, p99 {p99} ns, max {max} ns");
    }
    if let Some(i) = &r.identification {
        let within = i
            .mass_within_3_percent_from_s
            .map_or("never".to_string(), |t| format!("from {t:.2} s"));
        println!(
            "  identification  mass, inertia, drag {:.3?} (true {:.3?}); mass within 3 % {within}; {} updates",
            i.final_scales, i.true_scales, i.updates
        );
        println!(
            "                  gains {:.3?} (true {:.3?})",
            i.final_rotor_gains, i.true_rotor_gains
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
