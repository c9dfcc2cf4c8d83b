//! `rollo replay FILE --check-controller`: a fresh controller fed the
//! recorded state estimates, rotor commands and terrain answers of a
//! lockstep recording must publish the recorded wrench requests, bit for
//! bit in every field but `header.publish_ns` (a clock reading). This is how
//! a controller change is checked against yesterday's run.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use rollo_interfaces::schema::{from_cdr, to_cdr};
use rollo_interfaces::{
    RotorCommand, StateEstimate, TerrainAnswer, TerrainQuery, WrenchRequest, terrain_status, topics,
};
use rollo_runtime::clock::now_ns;
use rollo_runtime::ipc::{SetNode, wait_event_until};

use crate::recording::{Recording, replay_run_file};

/// What the check found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ControllerCheck {
    /// Wrench requests recorded.
    pub recorded: usize,
    /// Wrench requests the fresh controller published.
    pub replayed: usize,
    /// Of those, identical to the recorded one (all but `header.publish_ns`).
    pub identical: usize,
    /// Index of the first that differs, if any.
    pub first_difference: Option<usize>,
    /// Terrain queries answered from the recording.
    pub terrain_answered: u64,
    /// Terrain queries at a point the recording has no answer for.
    pub terrain_unknown: u64,
}

/// Bytes of the CDR encoding that hold `header.publish_ns`.
const PUBLISH_NS: std::ops::Range<usize> = 12..20;

fn same_but_clock(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len()
        && a[..PUBLISH_NS.start] == b[..PUBLISH_NS.start]
        && a[PUBLISH_NS.end..] == b[PUBLISH_NS.end..]
}

/// The terrain server of the check: recorded answers by query point.
fn serve(
    prefix: String,
    answers: HashMap<(u64, u64), TerrainAnswer>,
    stop: Arc<AtomicBool>,
    ready: std::sync::mpsc::Sender<()>,
) -> Result<(u64, u64)> {
    let node = SetNode::new(&prefix, "replay-terrain")?;
    let service = node.request_response::<TerrainQuery, TerrainAnswer>(topics::TERRAIN_JET)?;
    let server = service
        .server_builder()
        .create()
        .map_err(|e| anyhow!("creating the replay terrain server: {e:?}"))?;
    let requests = node.listener(topics::TERRAIN_REQUEST_EVENT)?;
    let answered = node.notifier(topics::TERRAIN_ANSWER_EVENT)?;
    let _ = ready.send(());
    let (mut known, mut unknown) = (0, 0);
    while !stop.load(Ordering::Relaxed) {
        // A thread stopped by a flag: it looks again every 50 ms (a tool, not the set).
        wait_event_until(&requests, now_ns() + 50_000_000);
        let mut any = false;
        while let Some(req) = server.receive().context("receiving a terrain query")? {
            let q = *req.payload();
            let mut a = match answers.get(&(q.x.to_bits(), q.y.to_bits())) {
                Some(a) => {
                    known += 1;
                    *a
                }
                None => {
                    unknown += 1;
                    TerrainAnswer {
                        x: q.x,
                        y: q.y,
                        status: terrain_status::OUTSIDE_MAP,
                        ..TerrainAnswer::default()
                    }
                }
            };
            a.query_sequence = q.header.seq;
            a.header.origin_ns = q.header.origin_ns;
            a.header.publish_ns = now_ns();
            req.send_copy(a).context("answering")?;
            any = true;
        }
        if any {
            answered.notify().context("notifying the answer")?;
        }
    }
    Ok((known, unknown))
}

/// Runs the check with a controller under `prefix`, its files in `dir`.
pub fn check_controller(file: &Path, prefix: &str, dir: &Path) -> Result<ControllerCheck> {
    let rec = Recording::read(file)?;
    let run_path = replay_run_file(&rec, prefix, dir)?;
    let run = rollo_runtime::config::RunConfig::load(&run_path)?;
    if !run.lockstep {
        bail!(
            "{}: a real-time recording: the controller's holds and terrain timing depend on the clock; record with `rollo up --lockstep --record`",
            file.display()
        );
    }
    let answers: HashMap<(u64, u64), TerrainAnswer> = rec
        .decoded::<TerrainAnswer>(topics::TERRAIN_ANSWERS)
        .into_iter()
        .filter(|a| a.status == terrain_status::OK || a.status == terrain_status::TOO_CONCAVE)
        .map(|a| ((a.x.to_bits(), a.y.to_bits()), a))
        .collect();
    let recorded: Vec<&[u8]> = rec
        .messages
        .iter()
        .filter(|m| m.topic == topics::WRENCH)
        .map(|m| m.data.as_slice())
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let (tx, rx) = std::sync::mpsc::channel();
    let server = {
        let (p, s) = (prefix.to_string(), stop.clone());
        std::thread::spawn(move || serve(p, answers, s, tx))
    };
    rx.recv_timeout(Duration::from_secs(10))
        .context("the replay terrain server did not start")?;
    let log = std::fs::File::create(dir.join("controller.log"))?;
    let mut controller = Command::new(std::env::current_exe()?)
        .args(["service", "controller", "--run"])
        .arg(&run_path)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::from(log))
        .spawn()
        .context("starting the controller")?;
    let mut lines = BufReader::new(controller.stdout.take().expect("piped")).lines();
    match lines.next() {
        Some(Ok(l)) if l.starts_with("READY") => {}
        other => bail!(
            "the controller did not start: {other:?} (see {}/controller.log)",
            dir.display()
        ),
    }
    let node = SetNode::new(prefix, "replay")?;
    let est_pub = node.publisher::<StateEstimate>(topics::ESTIMATE)?;
    let est_notify = node.notifier(topics::ESTIMATE)?;
    let rotor_pub = node.publisher::<RotorCommand>(topics::ROTORS)?;
    let wrench_sub = node.subscriber::<WrenchRequest>(topics::WRENCH)?;
    let wrench_events = node.listener(topics::WRENCH)?;
    let mut stdin = controller.stdin.take().expect("piped");
    writeln!(stdin, "START {}", now_ns() + 10_000_000)?;
    stdin.flush()?;
    let mut out = ControllerCheck {
        recorded: recorded.len(),
        ..ControllerCheck::default()
    };
    let result = (|| -> Result<()> {
        for m in &rec.messages {
            if m.topic == topics::ROTORS {
                let mut r: RotorCommand = from_cdr(&m.data).context("a recorded rotor command")?;
                // Published now: a recorded stamp is from the far past to the controller.
                r.header.publish_ns = now_ns();
                rotor_pub
                    .send_copy(r)
                    .context("publishing a rotor command")?;
            } else if m.topic == topics::ESTIMATE {
                let mut e: StateEstimate = from_cdr(&m.data).context("a recorded estimate")?;
                e.header.publish_ns = now_ns();
                est_pub.send_copy(e).context("publishing an estimate")?;
                est_notify.notify().context("notifying")?;
                // Lockstep: one wrench request per estimate.
                let deadline = now_ns() + 5_000_000_000;
                let w = loop {
                    if let Some(w) = wrench_sub.receive().context("receiving a wrench")? {
                        break *w;
                    }
                    if now_ns() > deadline {
                        bail!(
                            "the controller published no wrench for estimate {}",
                            e.header.seq
                        );
                    }
                    wait_event_until(&wrench_events, deadline);
                };
                let bytes = to_cdr(&w).context("encoding")?;
                let k = out.replayed;
                out.replayed += 1;
                if recorded.get(k).is_some_and(|r| same_but_clock(r, &bytes)) {
                    out.identical += 1;
                } else if out.first_difference.is_none() {
                    out.first_difference = Some(k);
                }
            }
        }
        Ok(())
    })();
    let _ = rustix::process::kill_process(
        rustix::process::Pid::from_child(&controller),
        rustix::process::Signal::TERM,
    );
    let _ = controller.wait();
    stop.store(true, Ordering::Relaxed);
    let (known, unknown) = server
        .join()
        .map_err(|_| anyhow!("the replay terrain server panicked"))??;
    out.terrain_answered = known;
    out.terrain_unknown = unknown;
    result?;
    Ok(out)
}
