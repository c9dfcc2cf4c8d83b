//! The benchmark's printed table: each run's percentiles, each hop's
//! wake-up, the ratios of the same run and the targets' verdicts.

use super::*;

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
