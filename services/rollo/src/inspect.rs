//! Looking inside: `rollo top` (the services of a running set, live),
//! `rollo echo` (one service's samples as they come) and `rollo plot` (the
//! pictures of `rollo up` from a recording).

use std::io::Write;
use std::path::Path;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use iceoryx2::prelude::ZeroCopySend;
use nalgebra::Vector3;
use rollo_interfaces::schema::Message;
use rollo_interfaces::{
    ControlReference, Diagnostics, RotorCommand, StateEstimate, TrueState, WrenchRequest, topics,
};
use rollo_model::dynamics::ContactForce;
use rollo_model::simulation::Sample;
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::histogram::Latency;
use rollo_runtime::ipc::{SetNode, Sub};
use rollo_runtime::lifecycle::terminating;

use crate::recording::Recording;
use rollo_interfaces::topic_types::OBSERVED;
use rollo_interfaces::with_topic_type;

/// A watched service.
trait Watch {
    /// Takes what arrived: (samples, newest publish time in ns).
    fn poll(&mut self) -> Result<(u64, Option<u64>)>;
    /// The newest sample, printed.
    fn last(&self) -> Option<String>;
    /// The newest diagnostics sample, if this is the diagnostics service.
    fn diagnostics(&self) -> Vec<Diagnostics> {
        Vec::new()
    }
}

struct Typed<T: Message + ZeroCopySend + std::fmt::Debug> {
    sub: Sub<T>,
    last: Option<T>,
    by_process: Vec<Diagnostics>,
}

impl<T: Message + ZeroCopySend + std::fmt::Debug> Watch for Typed<T> {
    fn poll(&mut self) -> Result<(u64, Option<u64>)> {
        let mut n = 0;
        let mut newest = None;
        while let Some(s) = self.sub.receive().context("receiving")? {
            let m = *s;
            n += 1;
            let data = rollo_interfaces::schema::to_cdr(&m).unwrap_or_default();
            newest = rollo_interfaces::schema::header_of(&data).map(|h| h.publish_ns);
            if let Some(d) = (&m as &dyn std::any::Any).downcast_ref::<Diagnostics>() {
                self.by_process.retain(|o| o.process != d.process);
                self.by_process.push(*d);
            }
            self.last = Some(m);
        }
        Ok((n, newest))
    }
    fn last(&self) -> Option<String> {
        self.last.map(|m| format!("{m:?}"))
    }
    fn diagnostics(&self) -> Vec<Diagnostics> {
        self.by_process.clone()
    }
}

fn watch(node: &SetNode, topic: &str) -> Result<Box<dyn Watch>> {
    macro_rules! make {
        ($t:ty) => {
            Ok(Box::new(Typed::<$t> {
                sub: node.recording_subscriber::<$t>(topic)?,
                last: None,
                by_process: Vec::new(),
            }) as Box<dyn Watch>)
        };
    }
    with_topic_type!(
        topic,
        make,
        bail!(
            "`{topic}`: no such service (known: {})",
            OBSERVED.join(", ")
        )
    )
}

fn ports(node: &SetNode, topic: &str) -> (usize, usize) {
    macro_rules! count {
        ($t:ty) => {
            node.port_counts::<$t>(topic).unwrap_or((0, 0))
        };
    }
    with_topic_type!(topic, count, (0, 0))
}

fn name(d: &Diagnostics) -> String {
    String::from_utf8_lossy(&d.process)
        .trim_end_matches('\0')
        .to_string()
}

/// `rollo top`: every service of `prefix` with its publishers, subscribers
/// (this one included), rate and the age of its newest sample, and the
/// controller's and allocator's latency percentiles, every `interval`;
/// `frames` frames (0: until Ctrl-C).
pub fn top(prefix: &str, interval: Duration, frames: u64) -> Result<()> {
    let node = SetNode::new(prefix, "top")?;
    let mut watches: Vec<(&str, Box<dyn Watch>)> = OBSERVED
        .iter()
        .map(|&t| watch(&node, t).map(|w| (t, w)))
        .collect::<Result<_>>()?;
    // Look every 10 ms (so no buffer overflows between looks), show a frame
    // every `interval` with the rates over the time since the last one.
    let mut clock = FixedRate::new(now_ns(), 10_000_000, 0, 0);
    let mut counts = vec![0u64; watches.len()];
    let mut newest: Vec<Option<u64>> = vec![None; watches.len()];
    let mut frame_start = now_ns();
    let mut shown = 0;
    while !terminating() && (frames == 0 || shown < frames) {
        if clock.wait().is_none() {
            break;
        }
        for (k, (_, w)) in watches.iter_mut().enumerate() {
            let (n, t) = w.poll()?;
            counts[k] += n;
            newest[k] = t.or(newest[k]);
        }
        let now = now_ns();
        let elapsed = (now - frame_start) as f64 * 1e-9;
        if elapsed < interval.as_secs_f64() {
            continue;
        }
        frame_start = now;
        let mut s = String::new();
        if frames != 1 {
            s.push_str("\x1b[2J\x1b[H");
        }
        s.push_str(&format!(
            "rollo top — prefix {prefix}, every {:.1} s\n\n  {:<20} {:>4} {:>4} {:>10} {:>12}\n",
            interval.as_secs_f64(),
            "service",
            "pub",
            "sub",
            "rate (Hz)",
            "age (ms)"
        ));
        let mut diag = Vec::new();
        for (k, (topic, w)) in watches.iter().enumerate() {
            let (p, sb) = ports(&node, topic);
            let age = newest[k].map_or("-".to_string(), |t| {
                format!("{:.1}", now.saturating_sub(t) as f64 / 1e6)
            });
            s.push_str(&format!(
                "  {:<20} {:>4} {:>4} {:>10.1} {:>12}\n",
                topic,
                p,
                sb,
                counts[k] as f64 / elapsed,
                age
            ));
            counts[k] = 0;
            diag.extend(w.diagnostics());
        }
        s.push_str(
            "\n  process        handled  rejected     stale  deadline misses   p50 / p99 / p99.9 / max (µs)\n",
        );
        diag.sort_by_key(name);
        for d in &diag {
            let l = d.latency_us;
            s.push_str(&format!(
                "  {:<12} {:>9} {:>9} {:>9} {:>16}   {:.1} / {:.1} / {:.1} / {:.1}\n",
                name(d),
                d.handled,
                d.rejected,
                d.stale,
                d.deadline_misses,
                l[0],
                l[1],
                l[2],
                l[4]
            ));
        }
        print_flush(&s);
        shown += 1;
    }
    Ok(())
}

/// `rollo echo`: the samples of `topic` under `prefix` as they come
/// (checked every 10 ms), `count` of them (0: until Ctrl-C).
pub fn echo(prefix: &str, topic: &str, count: u64) -> Result<()> {
    let node = SetNode::new(prefix, "echo")?;
    let mut w = watch(&node, topic)?;
    let mut clock = FixedRate::new(now_ns(), 10_000_000, 0, 0);
    let mut printed = 0;
    while !terminating() && (count == 0 || printed < count) {
        if clock.wait().is_none() {
            break;
        }
        // One at a time, so none is skipped between two looks.
        while count == 0 || printed < count {
            let (n, _) = w.poll()?;
            if n == 0 {
                break;
            }
            if let Some(l) = w.last() {
                print_flush(&format!("{l}\n"));
                printed += 1;
            }
        }
    }
    Ok(())
}

/// `rollo plot`: trajectory, errors and latency percentiles of a recording.
pub fn plot(file: &Path, out: &Path) -> Result<()> {
    let rec = Recording::read(file)?;
    let run: rollo_runtime::config::RunConfig =
        toml::from_str(rec.run_toml().context("the recording holds no run file")?)
            .context("the recorded run file")?;
    let scenario = run.scenario()?;
    std::fs::create_dir_all(out)?;
    let truth: Vec<TrueState> = rec.decoded(topics::TRUTH);
    let refs: Vec<ControlReference> = rec.decoded(topics::REFERENCE);
    let mut samples: Vec<Sample> = Vec::with_capacity(truth.len());
    let mut r = 0;
    for s in &truth {
        while r + 1 < refs.len() && refs[r].sample_time_s < s.sample_time_s - 1e-9 {
            r += 1;
        }
        let error = refs
            .get(r)
            .filter(|c| (c.sample_time_s - s.sample_time_s).abs() < 1e-9)
            .map_or(Vector3::zeros(), |c| {
                let v = Vector3::from(c.value);
                if c.mode == 0 {
                    v - Vector3::from(s.omega)
                } else {
                    v - Vector3::new(s.contact[0], s.contact[1], s.psi)
                }
            });
        samples.push(Sample {
            t: s.sample_time_s,
            contact: s.contact.into(),
            centre: s.centre.into(),
            omega: s.omega.into(),
            psi: s.psi,
            generalized_force: Vector3::zeros(),
            error,
            contact_force: ContactForce {
                lambda: Vector3::zeros(),
                normal: s.normal_force,
                tangential: s.tangential_force,
            },
            thrusts: nalgebra::Vector6::zeros(),
            max_curvature: 0.0,
            unallocated: Vector3::zeros(),
            path_time: f64::NAN,
            path_rate: f64::NAN,
            events: 0,
        });
    }
    if samples.is_empty() {
        bail!("{}: no true-state samples to plot", file.display());
    }
    crate::plot::terrain_with_path(&out.join("terrain.svg"), &scenario, &samples)?;
    crate::plot::errors(&out.join("errors.svg"), &scenario, &samples)?;
    let latency = |ns: Vec<(u64, u64)>| {
        let mut l = Latency::new();
        for (p, o) in ns {
            if p > o {
                l.record_ns(p - o);
            }
        }
        l
    };
    let estimate = latency(
        rec.decoded::<StateEstimate>(topics::ESTIMATE)
            .iter()
            .map(|m| (m.header.publish_ns, m.header.origin_ns))
            .collect(),
    );
    let wrench = latency(
        rec.decoded::<WrenchRequest>(topics::WRENCH)
            .iter()
            .map(|m| (m.header.publish_ns, m.header.origin_ns))
            .collect(),
    );
    let rotors = latency(
        rec.decoded::<RotorCommand>(topics::ROTORS)
            .iter()
            .map(|m| (m.header.publish_ns, m.header.origin_ns))
            .collect(),
    );
    crate::plot::latency_percentiles(
        &out.join("latency.svg"),
        &format!("{} (recorded): sample → publish", run.scenario_name),
        &[
            ("estimate", &estimate),
            ("wrench request", &wrench),
            ("rotor command (end to end)", &rotors),
        ],
        run.deployment.period_us as f64,
    )?;
    rollo_runtime::record::write_csv(&out.join("trajectory.csv"), &samples)?;
    println!(
        "rollo plot: {} true-state samples from {} → {}/{{terrain.svg, errors.svg, latency.svg, trajectory.csv}}",
        samples.len(),
        file.display(),
        out.display()
    );
    Ok(())
}

/// Writes `s` to stdout and flushes (for `rollo top`'s frames).
pub fn print_flush(s: &str) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(s.as_bytes());
    let _ = out.flush();
}
