//! `rollo-bench gateway-cost`: the chain's latency without the gateway, with it
//! and a far client reading, and with the far client stalled (the link cut
//! as TCP sees it: the receiver stops reading, the sender's window fills;
//! the gateway then sends the most it can, 100 per second per service),
//! alternated `rounds` times in one run; with the telemetry latency across
//! the link (published in the set → received by the far client, both on
//! this machine's CLOCK_MONOTONIC) and the gateway's CPU and drops.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use anyhow::{Context, Result};
use rollo::launcher::UpOptions;
use rollo_runtime::clock::now_ns;
use rollo_runtime::counts::GatewayCounts;
use rollo_runtime::histogram::{Latency, Percentiles as Summary};
use rollo_runtime::results::ServiceResult;
use serde::Serialize;
use zenoh::Wait;

/// What `rollo-bench gateway-cost` is to do.
#[derive(Debug, Clone)]
pub struct GatewayBenchOptions {
    /// Seconds per run.
    pub duration: f64,
    /// Rounds of the three runs.
    pub rounds: u32,
    /// Scenario.
    pub scenario: String,
    /// Output folder.
    pub out: PathBuf,
}

/// One run.
#[derive(Debug, Clone, Serialize)]
pub struct GatewayRow {
    /// `without`, `with client` or `link cut`.
    pub what: String,
    /// Round (1-based).
    pub round: u32,
    /// The chain's end to end (µs).
    pub end_to_end: Summary,
    /// The controller's cycle (µs).
    pub cycle: Summary,
    /// Deadline misses (count).
    pub deadline_misses: u64,
    /// The gateway's CPU (% of one core).
    pub gateway_cpu_percent: Option<f64>,
    /// Messages the gateway dropped in its queue (count).
    pub gateway_queue_dropped: Option<u64>,
    /// Telemetry latency across the link: estimate published → received (µs).
    pub telemetry: Option<Summary>,
    /// Estimates the far client received (count).
    pub received: u64,
}

/// What the far client received: the latency histogram and the count.
type Seen = (Latency, u64);

/// The far client: a Zenoh client session on `endpoint` subscribed to the
/// robot's estimates, calling `on_estimate` with each one's latency
/// (published in the set → received, ns, both on this machine's
/// CLOCK_MONOTONIC) from Zenoh's callback thread.
pub(crate) fn far_client(
    endpoint: &str,
    on_estimate: impl Fn(u64) + Send + Sync + 'static,
) -> Result<zenoh::Session> {
    let json = rollo_relay::zenoh_config(&rollo_relay::SessionSettings {
        mode: "client".into(),
        connect: vec![endpoint.to_string()],
        ..Default::default()
    });
    let config = zenoh::Config::from_json5(&json).map_err(|e| anyhow::anyhow!("{e}"))?;
    let t0 = now_ns();
    let session = loop {
        match zenoh::open(config.clone()).wait() {
            Ok(s) => break s,
            Err(_) if now_ns() - t0 < 20_000_000_000 => {
                std::thread::sleep(std::time::Duration::from_millis(100))
            }
            Err(e) => anyhow::bail!("the far client could not connect to {endpoint}: {e}"),
        }
    };
    session
        .declare_subscriber("rollo/rollo/state/estimate")
        .callback(move |sample| {
            let now = now_ns();
            let b = sample.payload().to_bytes();
            if let Some(h) = rollo_interfaces::schema::header_of(&b) {
                on_estimate(now.saturating_sub(h.publish_ns));
            }
        })
        .background()
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(session)
}

/// The bench's far client: it counts what it receives; with `stall`, its
/// callback stops after the first sample until the run ends (the receiver
/// no longer reads the link).
fn bench_client(
    endpoint: &str,
    stall: bool,
    done: Arc<AtomicBool>,
) -> Result<(zenoh::Session, Arc<Mutex<Seen>>)> {
    let seen = Arc::new(Mutex::new((Latency::new(), 0u64)));
    let s2 = seen.clone();
    let session = far_client(endpoint, move |latency_ns| {
        {
            let mut g = s2.lock().unwrap_or_else(|e| e.into_inner());
            g.0.record_ns(latency_ns);
            g.1 += 1;
        }
        if stall {
            // The bench's stand-in for a dead link: this receiver stops.
            while !done.load(Ordering::Relaxed) {
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
        }
    })?;
    Ok((session, seen))
}

fn run_one(o: &GatewayBenchOptions, what: &str, round: u32, out: &Path) -> Result<GatewayRow> {
    let mut opts = UpOptions::new(&o.scenario);
    opts.duration = Some(o.duration);
    opts.out = Some(out.to_path_buf());
    opts.quiet = true;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let with_gateway = what != "without";
    if with_gateway {
        opts.gateway = true;
        opts.set = vec![format!("gateway.listen=[\"{endpoint}\"]")];
        if what == "link cut" {
            // The most it sends: every look (100 Hz per service).
            opts.set.push("gateway.out_rate_hz=100".into());
        }
    }
    let up = std::thread::spawn(move || rollo::launcher::up(&opts));
    let done = Arc::new(AtomicBool::new(false));
    let client = if with_gateway {
        Some(bench_client(&endpoint, what == "link cut", done.clone())?)
    } else {
        None
    };
    let report = up
        .join()
        .map_err(|_| anyhow::anyhow!("the set's thread panicked"))??;
    done.store(true, Ordering::Relaxed);
    let (telemetry, received) = match &client {
        Some((_, seen)) => {
            let g = seen.lock().unwrap_or_else(|e| e.into_inner());
            (Some(g.0.summary()), g.1)
        }
        None => (None, 0),
    };
    if let Some((s, _)) = client {
        let _ = s.close().wait();
    }
    let gw = with_gateway
        .then(|| ServiceResult::read(out, "gateway").ok())
        .flatten();
    Ok(GatewayRow {
        what: what.into(),
        round,
        end_to_end: report.latency_us.end_to_end,
        cycle: report.latency_us.cycle,
        deadline_misses: report.deadline_misses,
        gateway_cpu_percent: gw.as_ref().map(ServiceResult::cpu_percent_of_one_core),
        gateway_queue_dropped: gw
            .as_ref()
            .map(|g| g.counts::<GatewayCounts>().queue_dropped),
        telemetry,
        received,
    })
}

/// Runs the comparison and writes `gateway.json` in `o.out`.
pub fn gateway_bench(o: &GatewayBenchOptions) -> Result<Vec<GatewayRow>> {
    rollo::launcher::gateway_executable()?;
    std::fs::create_dir_all(&o.out).with_context(|| format!("creating {}", o.out.display()))?;
    let mut rows = Vec::new();
    for round in 1..=o.rounds {
        for what in ["without", "with client", "link cut"] {
            let dir = o.out.join(format!("{}-{round}", what.replace(' ', "-")));
            eprintln!(
                "rollo-bench gateway-cost: {what}, round {round} ({} s)",
                o.duration
            );
            rows.push(run_one(o, what, round, &dir)?);
        }
    }
    std::fs::write(
        o.out.join("gateway.json"),
        serde_json::to_string_pretty(&rows)? + "\n",
    )?;
    Ok(rows)
}

/// Prints the rows as a table, with each run's end-to-end p50 and p99 as a
/// ratio of the same round's run without the gateway.
pub fn print(rows: &[GatewayRow]) {
    println!(
        "{:<12} {:>5} {:>9} {:>9} {:>9} {:>7} {:>7} {:>7} {:>6} {:>8} {:>8} {:>9} {:>9}",
        "run",
        "round",
        "e2e p50",
        "e2e p99",
        "e2e p99.9",
        "×p50",
        "×p99",
        "cyc p50",
        "miss",
        "gw cpu %",
        "dropped",
        "tel p50",
        "tel p99"
    );
    for r in rows {
        let base = rows
            .iter()
            .find(|b| b.round == r.round && b.what == "without")
            .map(|b| &b.end_to_end);
        let ratio = |f: fn(&Summary) -> f64| base.map_or(f64::NAN, |b| f(&r.end_to_end) / f(b));
        println!(
            "{:<12} {:>5} {:>9.1} {:>9.1} {:>9.1} {:>7.3} {:>7.3} {:>7.1} {:>6} {:>8} {:>8} {:>9} {:>9}",
            r.what,
            r.round,
            r.end_to_end.p50_us,
            r.end_to_end.p99_us,
            r.end_to_end.p999_us,
            ratio(|s| s.p50_us),
            ratio(|s| s.p99_us),
            r.cycle.p50_us,
            r.deadline_misses,
            r.gateway_cpu_percent
                .map_or("-".into(), |c| format!("{c:.2}")),
            r.gateway_queue_dropped
                .map_or("-".into(), |c| c.to_string()),
            r.telemetry
                .map_or("-".into(), |t| format!("{:.0}", t.p50_us)),
            r.telemetry
                .map_or("-".into(), |t| format!("{:.0}", t.p99_us)),
        );
    }
}
