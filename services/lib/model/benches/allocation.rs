//! Solve time of the bounded allocator over recorded runs: both paper
//! scenarios with MODEL.md's thrust limits at 1 kHz, every allocation problem
//! recorded, then solved again in order (warm-started, as in the allocator
//! process) and timed one by one. Baseline in the same run: the ideal
//! minimum-norm allocation of the same problems.
//!
//! `cargo bench -p rollo-model --bench allocation`

use std::hint::black_box;
use std::time::Instant;

use hdrhistogram::Histogram;
use rollo_model::allocation::bounded::Allocator;
use rollo_model::simulation::{Actuation, ClosedLoop, ControlMode, Scenario};

fn main() {
    println!(
        "{:<24} {:>8} {:>9} {:>9} {:>9} {:>9}  {:>9} {:>9} {:>9}",
        "scenario",
        "solves",
        "p50 ns",
        "p99 ns",
        "p99.99 ns",
        "max ns",
        "iter p50",
        "iter p99",
        "iter max"
    );
    for mut scn in [
        Scenario::paper_angular_velocity(),
        Scenario::paper_trajectory(),
    ] {
        let settings = rollo_model::allocation::bounded::AllocatorSettings::default();
        scn.actuation = Actuation::Bounded(settings);
        let mut sim =
            ClosedLoop::new(&scn, ControlMode::ZeroOrderHold { rate_hz: 1000.0 }).unwrap();
        let mut problems = Vec::new();
        for k in 1..=(scn.duration * 1000.0) as usize {
            if sim.run(k as f64 * 1e-3, 10.0, |_| {}).is_err() {
                break; // the angular-velocity run ends in the crater's bottom
            }
            if let Some(p) = sim.last_problem {
                problems.push(p);
            }
        }
        let mut times = Histogram::<u64>::new_with_bounds(1, 10_000_000, 3).unwrap();
        let mut ideal = Histogram::<u64>::new_with_bounds(1, 10_000_000, 3).unwrap();
        let mut iters = Histogram::<u64>::new_with_bounds(1, 10_000, 3).unwrap();
        for _round in 0..5 {
            let mut alloc = Allocator::new(scn.rotors, settings);
            for p in &problems {
                let t0 = Instant::now();
                let r = alloc.solve(black_box(&p.g), &p.q, black_box(&p.tau), Some(&p.contact));
                times.saturating_record(t0.elapsed().as_nanos() as u64);
                iters.saturating_record(u64::from(r.iterations.max(1)));
                black_box(r);
                let t0 = Instant::now();
                black_box(
                    scn.rotors
                        .allocate_ideal(black_box(&p.g), &p.q, black_box(&p.tau)),
                );
                ideal.saturating_record(t0.elapsed().as_nanos() as u64);
            }
        }
        let row = |name: &str, h: &Histogram<u64>, it: Option<&Histogram<u64>>| {
            let its = it.map_or(String::from("        -         -         -"), |i| {
                format!(
                    "{:>9} {:>9} {:>9}",
                    i.value_at_quantile(0.5),
                    i.value_at_quantile(0.99),
                    i.max()
                )
            });
            println!(
                "{name:<24} {:>8} {:>9} {:>9} {:>9} {:>9}  {its}",
                h.len(),
                h.value_at_quantile(0.5),
                h.value_at_quantile(0.99),
                h.value_at_quantile(0.9999),
                h.max()
            );
        };
        row(&format!("{} bounded", &scn.name[6..]), &times, Some(&iters));
        row(&format!("{} ideal", &scn.name[6..]), &ideal, None);
        println!(
            "{:<24} bounded/ideal at p50: {:.1}x",
            "",
            times.value_at_quantile(0.5) as f64 / ideal.value_at_quantile(0.5).max(1) as f64
        );
    }
}
