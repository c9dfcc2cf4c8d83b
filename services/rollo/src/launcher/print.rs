//! The report printed for a person: each latency against the period.

use super::report::Report;
use rollo_runtime::counts::ControllerCounts;
use rollo_runtime::histogram::Percentiles;
use rollo_runtime::process::Process;

/// Prints the report for a person: each latency against the period.
pub fn print_report(r: &Report) {
    let mode = if r.lockstep { "lockstep" } else { "real time" };
    println!(
        "rollo up: {} ({mode}), {} s, {} cycles, period {} µs, prefix {}",
        r.scenario, r.duration_s, r.cycles, r.period_us, r.prefix
    );
    if let Some(sig) = &r.interrupted {
        println!(
            "  INTERRUPTED by {sig} after {:.2} s of {} s: what follows is of that part",
            r.ran_s, r.duration_s
        );
    }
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
    row("IMU hop", &r.latency_us.imu_hop);
    row("estimator stage", &r.latency_us.estimator_stage);
    row("controller wake-up", &r.latency_us.wake);
    row("cycle", &r.latency_us.cycle);
    row("wrench hop", &r.latency_us.wrench_hop);
    row("allocator stage", &r.latency_us.allocator_stage);
    row("terrain in cycle", &r.latency_us.terrain_query);
    row("terrain turnaround", &r.latency_us.terrain_turnaround);
    row("end to end", &r.latency_us.end_to_end);
    println!("  deadline misses: {}", r.deadline_misses);
    // The controller's holds (τ = 0, the allocator's safe output), by why.
    let controller = r
        .processes
        .iter()
        .find(|p| p.name == Process::Controller.name());
    let controller = controller.map(|c| c.counts::<ControllerCounts>());
    if let Some(c) = &controller {
        let why = [
            ("no estimate", c.holds_no_estimate),
            ("stale estimate", c.holds_stale_estimate),
            ("invalid estimate", c.holds_invalid_estimate),
            ("no terrain", c.holds_no_terrain),
            ("too concave", c.holds_too_concave),
        ];
        let total: u64 = why.iter().map(|w| w.1).sum();
        if total > 0 {
            let parts = listed(why.iter().filter(|w| w.1 > 0).map(|&(k, n)| (k, n)));
            println!("  holds: {total} of {} cycles ({parts})", r.cycles);
        }
    }
    if r.without.contains(&Process::Estimator)
        && controller.is_some_and(|c| c.active_estimator_id == 0)
    {
        println!("  no estimator took the estimator's place: the controller held every cycle");
    }
    if let Some(rec) = &r.recording {
        let more = match rec.parts.len() {
            0 | 1 => String::new(),
            n => format!(" and {} parts beside it", n - 1),
        };
        println!(
            "  recording: {} messages, {} missed → {}{more}",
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
    match &r.tracking {
        Some(t) => println!(
            "  tracking ({}): rms |e| {:.4e}, max |e| after settling {}, final {:.3e}",
            t.source,
            t.rms_error,
            t.max_error_after_settle
                .map_or("(never settled)".to_string(), |e| format!("{e:.4e}")),
            t.final_error,
        ),
        None => {
            println!("  tracking: nothing recorded (no plant, and no control cycle ran the law)")
        }
    }
    if let Some(c) = &r.contact {
        println!(
            "  contact (plant, 10 ms records): lift-off {} of {} ({} episodes), slip {} ({} episodes), min normal force {:.3} N, max friction needed {:.3}, saturated {:.2} s, psi final {:.4} rad (max |psi| {:.4})",
            c.lift_off_samples,
            c.checks,
            c.lift_off_episodes,
            c.slip_samples,
            c.slip_episodes,
            c.min_normal_force_n,
            c.max_required_friction,
            c.saturated_time_s,
            c.psi_final_rad,
            c.psi_max_abs_rad
        );
    }
    if let Some(g) = &r.path {
        let [p50, p99, max] = g.cost_ns_p50_p99_max;
        println!(
            "  governor: transition until {:.2} s; path error rms {:.4} max {:.4} [{}]; path rate mean {:.3} final {:.3}; speed {:.3} against the paper's {:.3}; cost p50 {p50} ns p99 {p99} ns max {max} ns",
            g.transition_end_s,
            g.path_error_rms,
            g.path_error_max,
            g.path_error_unit,
            g.path_rate_mean,
            g.path_rate_final,
            g.speed_along_path,
            g.reference_speed
        );
    }
    println!("  PM QoS: {}", r.pm_qos.summary());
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
    println!(
        "  cpu: chain ({}) {:.2} % of a core, the whole set {:.2} %",
        super::report::CHAIN.map(Process::name).join(" + "),
        r.chain_cpu_percent,
        r.set_cpu_percent
    );
    if !r.without.is_empty() {
        println!("  left out: {}", Process::names(&r.without));
    }
    if r.inputs_rejected_total > 0 {
        println!(
            "  inputs refused: {} ({})",
            r.inputs_rejected_total,
            listed(r.inputs_rejected.iter().map(|(k, &v)| (k, v)))
        );
    }
    if !r.record_rows_dropped.is_empty() {
        println!(
            "  RECORD ROWS DROPPED (the disk fell behind the cycle): {}",
            listed(r.record_rows_dropped.iter().map(|(k, &v)| (k, v)))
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

/// Counts as `name n, name n, …`.
fn listed<K: std::fmt::Display>(counts: impl Iterator<Item = (K, u64)>) -> String {
    let parts: Vec<String> = counts.map(|(k, n)| format!("{k} {n}")).collect();
    parts.join(", ")
}
