//! The recorder: the set's traffic into MCAP parts of bounded length.
//!
//! A part is a whole MCAP file (it opens on its own in Foxglove). It ends
//! after `split_s` of wall time, at a look: the writer's summary and chunk
//! index are written and dropped, so the recorder's memory is one part's
//! index, however long the run. Every part carries the run's `rollo.run`
//! metadata (its run id and its number) and its own `rollo.recorder` counts;
//! [`super::Recording::read`] reads the parts of one run as one recording.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, anyhow};
use mcap::records::{MessageHeader, Metadata};
use rollo_interfaces::service_name;
use rollo_interfaces::topic_types::{self, OBSERVED};
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::counts::RecorderCounts;
use rollo_runtime::ipc::SetNode;
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::observe::{Rate, Tap};
use rollo_runtime::process::Process;
use rollo_runtime::results::ServiceResult;

use super::{META_RECORDER, META_RUN, continued_path};

type McapWriter = mcap::Writer<BufWriter<File>>;

/// What the recorder is to do.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    /// The set's prefix.
    pub prefix: String,
    /// How often it takes what the services hold (ms): 5 in real time; a
    /// lockstep set runs ten times faster than real time and more, and
    /// the terrain answers (four a step) would fill the 256-sample buffers
    /// between two looks, so 1 there.
    pub look_every_ms: u64,
    /// The MCAP file (the first part; the others are `STEM.N.mcap` beside it).
    pub file: PathBuf,
    /// Wall time after which a part ends and the next begins (s); 0: one
    /// file for the whole run.
    pub split_s: f64,
    /// Stop after this long (s); default until SIGTERM/SIGINT.
    pub duration_s: Option<f64>,
    /// The run file's text, kept in the recording.
    pub run_toml: Option<String>,
    /// Where to write `recorder.json` (the launcher's run folder).
    pub results_dir: Option<PathBuf>,
    /// Pinning and priority.
    pub plan: rollo_runtime::rt::RealtimePlan,
}

/// One part being written.
struct Part {
    w: McapWriter,
    path: PathBuf,
    /// Each observed topic's channel, in `OBSERVED`'s order.
    channels: Vec<u16>,
    opened_ns: u64,
    /// The tap's (received, missed) per topic when the part began.
    counts_at_open: Vec<(u64, u64)>,
}

/// The tap's (received, missed) per topic, in its order.
fn tap_counts(tap: &Tap) -> Vec<(u64, u64)> {
    tap.counts().map(|(_, c)| (c.received, c.missed)).collect()
}

impl Part {
    /// Creates `path` with a schema and a channel per observed topic.
    fn create(path: &Path, prefix: &str, tap: &Tap) -> Result<Self> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut w = mcap::Writer::new(BufWriter::new(file))
            .map_err(|e| anyhow!("{}: {e}", path.display()))?;
        let mut channels = Vec::new();
        for topic in OBSERVED {
            let (name, text) = topic_types::schema(topic).expect("a topic of the table");
            let schema = w
                .add_schema(&name, "omgidl", text.as_bytes())
                .map_err(|e| anyhow!("{}: adding a schema: {e}", path.display()))?;
            let ty = topic_types::type_name(topic).expect("a topic of the table");
            let meta = BTreeMap::from([("iceoryx2_type".to_string(), ty.to_string())]);
            channels.push(
                w.add_channel(schema, &service_name(prefix, topic), "cdr", &meta)
                    .map_err(|e| anyhow!("{}: adding a channel: {e}", path.display()))?,
            );
        }
        Ok(Self {
            w,
            path: path.to_path_buf(),
            channels,
            opened_ns: now_ns(),
            counts_at_open: tap_counts(tap),
        })
    }

    /// Writes the run's metadata: prefix, run file, run id, part number.
    fn run_metadata(&mut self, o: &RecorderOptions, run_id: &str, part: u32) -> Result<()> {
        let mut meta = BTreeMap::from([
            ("prefix".to_string(), o.prefix.clone()),
            ("run_id".to_string(), run_id.to_string()),
            ("part".to_string(), part.to_string()),
        ]);
        if let Some(t) = &o.run_toml {
            meta.insert("run.toml".into(), t.clone());
        }
        self.w
            .write_metadata(&Metadata {
                name: META_RUN.into(),
                metadata: meta,
            })
            .map_err(|e| anyhow!("{}: writing metadata: {e}", self.path.display()))
    }

    /// Writes what this part received and missed, its summary, and closes it.
    fn finish(mut self, tap: &Tap) -> Result<PathBuf> {
        let mut meta = BTreeMap::new();
        let (mut messages, mut missed) = (0, 0);
        for ((topic, c), (r0, m0)) in tap.counts().zip(&self.counts_at_open) {
            let (r, m) = (c.received - r0, c.missed - m0);
            meta.insert(format!("{topic}.received"), r.to_string());
            meta.insert(format!("{topic}.missed"), m.to_string());
            messages += r;
            missed += m;
        }
        meta.insert("messages".into(), messages.to_string());
        meta.insert("missed".into(), missed.to_string());
        let at = self.path.display().to_string();
        self.w
            .write_metadata(&Metadata {
                name: META_RECORDER.into(),
                metadata: meta,
            })
            .map_err(|e| anyhow!("{at}: writing metadata: {e}"))?;
        self.w
            .finish()
            .map_err(|e| anyhow!("{at}: finishing the recording: {e}"))?;
        Ok(self.path)
    }
}

/// Records the set under `o.prefix` into `o.file` (and its parts) until
/// terminated (or `duration_s`); returns (messages, missed).
pub fn record(o: &RecorderOptions) -> Result<(u64, u64)> {
    let started = now_ns();
    let realtime = rollo_runtime::rt::apply(&o.plan);
    // Below the chain even when it runs without real-time priority.
    // Nice 10: the recorder gives way to everything else on its core.
    let _ = rustix::process::setpriority_process(None, 10);
    let first = continued_path(&o.file, rollo_runtime::lifecycle::restarted());
    if first != o.file {
        eprintln!(
            "rollo record: restarted: {} is kept, recording on in {}",
            o.file.display(),
            first.display()
        );
    }
    let node = SetNode::new(&o.prefix, Process::Recorder.name())?;
    let mut tap = Tap::new();
    for topic in OBSERVED {
        tap.subscribe(&node, topic, Rate::Every)?;
    }
    // Created before READY, so that a file that cannot be written stops
    // the set's start rather than the run.
    let mut part = Part::create(&first, &node.prefix, &tap)?;
    let epoch = ready_and_wait_for_start(Process::Recorder.name())?;
    // The set's epoch is the run's (a restarted recorder gets the same).
    let run_id = format!("{}@{epoch}", o.prefix);
    let mut number = 0;
    part.run_metadata(o, &run_id, number)?;
    // Each channel's own message numbers, on across parts.
    let mut sequences = vec![0u32; OBSERVED.len()];
    let mut written = Vec::new();
    let split_ns = (o.split_s * 1e9) as u64;
    let end = o.duration_s.map(|d| epoch.max(now_ns()) + (d * 1e9) as u64);
    let mut clock = FixedRate::new(
        epoch.max(now_ns()),
        o.look_every_ms.max(1) * 1_000_000,
        0,
        0,
    );
    let drain = |tap: &mut Tap, part: &mut Part, sequences: &mut [u32]| {
        tap.drain::<anyhow::Error>(0, |m| {
            let sequence = &mut sequences[m.index];
            *sequence = sequence.wrapping_add(1);
            part.w
                .write_to_known_channel(
                    &MessageHeader {
                        channel_id: part.channels[m.index],
                        sequence: *sequence,
                        log_time: m.header.publish_ns,
                        publish_time: m.header.publish_ns,
                    },
                    m.cdr,
                )
                .map_err(|e| anyhow!("{}: writing the recording: {e}", part.path.display()))
        })
    };
    while !terminating() && end.is_none_or(|e| now_ns() < e) {
        if clock.wait().is_none() {
            break;
        }
        drain(&mut tap, &mut part, &mut sequences)?;
        if split_ns > 0 && now_ns() >= part.opened_ns + split_ns {
            let next = continued_path(&o.file, true);
            let mut new = Part::create(&next, &node.prefix, &tap)?;
            number += 1;
            new.run_metadata(o, &run_id, number)?;
            written.push(std::mem::replace(&mut part, new).finish(&tap)?);
        }
    }
    std::thread::sleep(Duration::from_millis(10));
    drain(&mut tap, &mut part, &mut sequences)?;
    written.push(part.finish(&tap)?);
    let messages: u64 = tap.counts().map(|(_, c)| c.received).sum();
    let missed: u64 = tap.counts().map(|(_, c)| c.missed).sum();
    if let Some(dir) = &o.results_dir {
        let mut r = ServiceResult::new(Process::Recorder.name(), realtime);
        r.set_counts(&RecorderCounts {
            messages,
            missed,
            per_topic: tap
                .counts()
                .map(|(topic, c)| (format!("{}.missed", topic.replace('/', "_")), c.missed))
                .collect(),
        });
        r.notes
            .extend(written.iter().map(|p| p.display().to_string()));
        r.write(dir, started)?;
    }
    Ok((messages, missed))
}
