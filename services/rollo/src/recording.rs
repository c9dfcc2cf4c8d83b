//! Recordings of the set's traffic as MCAP (`rollo record`, `rollo up
//! --record`), their replay (`rollo replay`), and what can be read out of
//! them.
//!
//! **File.** One channel per pub-sub service (`{prefix}/{topic}`), its
//! schema the OMG IDL generated from the message's definition
//! ([`rollo_interfaces::schema`]), messages CDR-encoded — the struct's own
//! bytes behind a 4-byte header, so every f64 round-trips exactly. Log and
//! publish times are the messages' `header.publish_ns` (CLOCK_MONOTONIC).
//! Metadata `rollo.run` holds the run file; `rollo.recorder` what was
//! received and missed per channel. Terrain answers, request–response on
//! the wire, are recorded from the server's `terrain/answers` log.
//!
//! **Recorder.** Low priority (SCHED_OTHER, nice 10) on the deployment's
//! `processes.recorder` core (core 0, off the chain, by default). It wakes
//! every 5 ms on an absolute deadline and takes what the services hold;
//! a gap in a publisher's sequence numbers is counted as missed, never
//! waited for — the chain does not know it is being recorded.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use mcap::records::{MessageHeader, Metadata};
use rollo_interfaces::schema::{Message, from_cdr};
use rollo_interfaces::service_name;
use rollo_interfaces::topic_types::{self, OBSERVED};
use rollo_interfaces::with_topic_type;
use rollo_runtime::clock::{FixedRate, now_ns};
use rollo_runtime::counts::RecorderCounts;
use rollo_runtime::ipc::SetNode;
use rollo_runtime::lifecycle::{ready_and_wait_for_start, terminating};
use rollo_runtime::observe::{Rate, Tap};
use rollo_runtime::process::Process;
use rollo_runtime::results::ServiceResult;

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
    /// The MCAP file.
    pub file: PathBuf,
    /// Stop after this long (s); default until SIGTERM/SIGINT.
    pub duration_s: Option<f64>,
    /// The run file's text, kept in the recording.
    pub run_toml: Option<String>,
    /// Where to write `recorder.json` (the launcher's run folder).
    pub results_dir: Option<PathBuf>,
    /// Pinning and priority.
    pub plan: rollo_runtime::rt::RealtimePlan,
}

/// Records the set under `o.prefix` into `o.file` until terminated (or
/// `duration_s`); returns (messages, missed).
pub fn record(o: &RecorderOptions) -> Result<(u64, u64)> {
    let started = now_ns();
    let realtime = rollo_runtime::rt::apply(&o.plan);
    // Below the chain even when it runs without real-time priority.
    // Nice 10: the recorder gives way to everything else on its core.
    let _ = rustix::process::setpriority_process(None, 10);
    let path = continued_path(&o.file, rollo_runtime::lifecycle::restarted());
    if path != o.file {
        eprintln!(
            "rollo record: restarted: {} is kept, recording on in {}",
            o.file.display(),
            path.display()
        );
    }
    let file = File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    let mut w =
        mcap::Writer::new(BufWriter::new(file)).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let node = SetNode::new(&o.prefix, Process::Recorder.name())?;
    let mut tap = Tap::new();
    let mut channels = Vec::new();
    for topic in OBSERVED {
        let (name, text) = topic_types::schema(topic).expect("a topic of the table");
        let schema = w
            .add_schema(&name, "omgidl", text.as_bytes())
            .map_err(|e| anyhow!("adding a schema: {e}"))?;
        let ty = topic_types::type_name(topic).expect("a topic of the table");
        let meta = BTreeMap::from([("iceoryx2_type".to_string(), ty.to_string())]);
        let channel = w
            .add_channel(schema, &service_name(&node.prefix, topic), "cdr", &meta)
            .map_err(|e| anyhow!("adding a channel: {e}"))?;
        // Each channel's own message numbers.
        channels.push((channel, 0u32));
        tap.subscribe(&node, topic, Rate::Every)?;
    }
    let mut drain = |tap: &mut Tap, w: &mut McapWriter| {
        tap.drain::<anyhow::Error>(0, |o| {
            let (channel_id, sequence) = &mut channels[o.index];
            *sequence = sequence.wrapping_add(1);
            w.write_to_known_channel(
                &MessageHeader {
                    channel_id: *channel_id,
                    sequence: *sequence,
                    log_time: o.header.publish_ns,
                    publish_time: o.header.publish_ns,
                },
                o.cdr,
            )
            .map_err(|e| anyhow!("writing the recording: {e}"))
        })
    };
    let mut run_meta = BTreeMap::from([("prefix".to_string(), o.prefix.clone())]);
    if let Some(t) = &o.run_toml {
        run_meta.insert("run.toml".into(), t.clone());
    }
    w.write_metadata(&Metadata {
        name: "rollo.run".into(),
        metadata: run_meta,
    })
    .map_err(|e| anyhow!("writing metadata: {e}"))?;
    let epoch = ready_and_wait_for_start(Process::Recorder.name())?;
    let end = o.duration_s.map(|d| epoch.max(now_ns()) + (d * 1e9) as u64);
    let mut clock = FixedRate::new(
        epoch.max(now_ns()),
        o.look_every_ms.max(1) * 1_000_000,
        0,
        0,
    );
    while !terminating() && end.is_none_or(|e| now_ns() < e) {
        if clock.wait().is_none() {
            break;
        }
        drain(&mut tap, &mut w)?;
    }
    std::thread::sleep(Duration::from_millis(10));
    drain(&mut tap, &mut w)?;
    let mut meta = BTreeMap::new();
    for (topic, c) in tap.counts() {
        meta.insert(format!("{topic}.received"), c.received.to_string());
        meta.insert(format!("{topic}.missed"), c.missed.to_string());
    }
    let messages: u64 = tap.counts().map(|(_, c)| c.received).sum();
    let missed: u64 = tap.counts().map(|(_, c)| c.missed).sum();
    meta.insert("messages".into(), messages.to_string());
    meta.insert("missed".into(), missed.to_string());
    w.write_metadata(&Metadata {
        name: "rollo.recorder".into(),
        metadata: meta,
    })
    .map_err(|e| anyhow!("writing metadata: {e}"))?;
    w.finish()
        .map_err(|e| anyhow!("finishing the recording: {e}"))?;
    drop(w);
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
        r.notes.push(path.display().to_string());
        r.write(dir, started)?;
    }
    Ok((messages, missed))
}

/// Where a recorder writes: `file`, or for a restarted recorder whose
/// `file` exists (what its dead predecessor recorded), the first free
/// `STEM.N.mcap` beside it, so that a restart loses nothing.
pub fn continued_path(file: &Path, restarted: bool) -> PathBuf {
    if !restarted || !file.exists() {
        return file.to_path_buf();
    }
    let stem = file.file_stem().unwrap_or_default().to_string_lossy();
    let ext = file
        .extension()
        .map_or(String::new(), |e| format!(".{}", e.to_string_lossy()));
    (1u32..)
        .map(|n| file.with_file_name(format!("{stem}.{n}{ext}")))
        .find(|p| !p.exists())
        .expect("a free name")
}

/// One message read back from a recording.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// The topic (the service name without the prefix).
    pub topic: String,
    /// Log time (ns).
    pub log_time: u64,
    /// CDR bytes.
    pub data: Vec<u8>,
}

/// A recording read into memory.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The recorded set's prefix.
    pub prefix: String,
    /// Messages in log-time order.
    pub messages: Vec<Recorded>,
    /// Metadata records by name.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// Why the file ended before its end (a recorder killed before it
    /// finished): the messages before are kept. `None` for a whole file.
    pub cut_short: Option<String>,
}

impl Recording {
    /// Reads `path`; errors name the file.
    pub fn read(path: &Path) -> Result<Self> {
        let buf = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        // MCAP starts with its magic, 0x89 "MCAP0" CR LF (the MCAP spec).
        if !buf.starts_with(b"\x89MCAP0\r\n") {
            bail!(
                "{}: not an MCAP file (a recording of `rollo up --record` or `rollo record`)",
                path.display()
            );
        }
        let mut r = Recording::default();
        // A file that ends early (its recorder killed before it finished,
        // a copy cut short) is read up to where it ends: the records
        // before are kept, and `cut_short` says where and why.
        for rec in
            mcap::read::LinearReader::new(&buf).map_err(|e| anyhow!("{}: {e}", path.display()))?
        {
            match rec {
                Ok(mcap::records::Record::Metadata(m)) => {
                    r.metadata.insert(m.name, m.metadata);
                }
                Ok(_) => {}
                Err(e) => {
                    r.cut_short = Some(e.to_string());
                    break;
                }
            }
        }
        r.prefix = r
            .metadata
            .get("rollo.run")
            .and_then(|m| m.get("prefix"))
            .cloned()
            .unwrap_or_default();
        let strip = format!("{}/", r.prefix);
        for m in mcap::MessageStream::new(&buf).map_err(|e| anyhow!("{}: {e}", path.display()))? {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    r.cut_short.get_or_insert_with(|| e.to_string());
                    break;
                }
            };
            let topic = m
                .channel
                .topic
                .strip_prefix(&strip)
                .unwrap_or(&m.channel.topic)
                .to_string();
            r.messages.push(Recorded {
                topic,
                log_time: m.log_time,
                data: m.data.into_owned(),
            });
        }
        r.messages.sort_by_key(|m| m.log_time);
        Ok(r)
    }

    /// The messages of `topic` decoded as `T`.
    pub fn decoded<T: Message>(&self, topic: &str) -> Vec<T> {
        self.messages
            .iter()
            .filter(|m| m.topic == topic)
            .filter_map(|m| from_cdr::<T>(&m.data))
            .collect()
    }

    /// The recorded run file.
    pub fn run_toml(&self) -> Option<&str> {
        self.metadata
            .get("rollo.run")
            .and_then(|m| m.get("run.toml"))
            .map(String::as_str)
    }
}

/// Publishes one recorded message (CDR bytes) on its service.
type Republish = Box<dyn FnMut(&[u8]) -> Result<()>>;

/// `rollo replay`'s options.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The recording.
    pub file: PathBuf,
    /// The prefix to publish on.
    pub prefix: String,
    /// Topics to republish (default all but truth).
    pub services: Vec<String>,
    /// Keep the recorded pace (else as fast as possible).
    pub recorded_pace: bool,
}

/// Republishes a recording's services on a prefix; returns messages sent.
pub fn replay(o: &ReplayOptions) -> Result<u64> {
    let rec = Recording::read(&o.file)?;
    let node = SetNode::new(&o.prefix, "replay")?;
    let chosen: Vec<&str> = if o.services.is_empty() {
        OBSERVED.to_vec()
    } else {
        for s in &o.services {
            if !OBSERVED.contains(&s.as_str()) {
                bail!(
                    "--services: `{s}` is not recorded (known: {})",
                    OBSERVED.join(", ")
                );
            }
        }
        OBSERVED
            .iter()
            .copied()
            .filter(|t| o.services.iter().any(|s| s == t))
            .collect()
    };
    let mut pubs: HashMap<&str, Republish> = HashMap::new();
    for &topic in &chosen {
        macro_rules! publisher {
            ($t:ty) => {{
                let p = node.publisher::<$t>(topic)?;
                let n = node.notifier(topic)?;
                let f: Republish = Box::new(move |d: &[u8]| {
                    let m: $t = from_cdr(d).context("a recorded message of another layout")?;
                    p.send_copy(m).context("publishing")?;
                    n.notify().context("notifying")?;
                    Ok(())
                });
                pubs.insert(topic, f);
            }};
        }
        with_topic_type!(topic, publisher, ());
    }
    let t0 = now_ns();
    let first = rec.messages.first().map_or(0, |m| m.log_time);
    let mut sent = 0;
    for m in &rec.messages {
        if terminating() {
            break;
        }
        let Some(p) = pubs.get_mut(m.topic.as_str()) else {
            continue;
        };
        if o.recorded_pace {
            let due = t0 + (m.log_time - first);
            let now = now_ns();
            if due > now {
                std::thread::sleep(Duration::from_nanos(due - now));
            }
        }
        p(&m.data)?;
        sent += 1;
    }
    Ok(sent)
}

/// Prints a recording's channels and counts (a look inside without tools).
pub fn summary(path: &Path) -> Result<String> {
    let rec = Recording::read(path)?;
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for m in &rec.messages {
        *counts.entry(m.topic.as_str()).or_default() += 1;
    }
    let mut s = format!("{}: prefix {}\n", path.display(), rec.prefix);
    for (t, n) in counts {
        s.push_str(&format!("  {t:<22} {n:>8} messages\n"));
    }
    if let Some(m) = rec.metadata.get("rollo.recorder") {
        s.push_str(&format!(
            "  recorder: {} messages, {} missed\n",
            m.get("messages").map_or("?", String::as_str),
            m.get("missed").map_or("?", String::as_str)
        ));
    }
    if let Some(why) = &rec.cut_short {
        s.push_str(&format!(
            "  cut short ({why}): its recorder did not finish it; the messages above are what it holds\n"
        ));
    }
    Ok(s)
}

/// Writes a run file for a controller fed from a recording: the recorded
/// run under `prefix`, lockstep, results in `dir`.
pub fn replay_run_file(rec: &Recording, prefix: &str, dir: &Path) -> Result<PathBuf> {
    let text = rec.run_toml().context("the recording holds no run file")?;
    let mut run: rollo_runtime::config::RunConfig =
        toml::from_str(text).context("the recorded run file")?;
    run.prefix = prefix.to_string();
    run.out_dir = dir.to_path_buf();
    let path = dir.join("run.toml");
    run.save(&path)?;
    Ok(path)
}

/// Writes `s` to stdout and flushes (for `rollo top`'s frames).
pub fn print_flush(s: &str) {
    let mut out = std::io::stdout().lock();
    let _ = out.write_all(s.as_bytes());
    let _ = out.flush();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_restarted_recorder_keeps_what_its_predecessor_wrote() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("run.mcap");
        assert_eq!(continued_path(&f, true), f, "nothing to keep yet");
        std::fs::write(&f, b"first").unwrap();
        assert_eq!(continued_path(&f, false), f, "a new run overwrites");
        let next = continued_path(&f, true);
        assert_eq!(next, dir.path().join("run.1.mcap"));
        std::fs::write(&next, b"second").unwrap();
        assert_eq!(continued_path(&f, true), dir.path().join("run.2.mcap"));
    }

    #[test]
    fn a_recording_cut_short_is_read_up_to_where_it_ends() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("cut.mcap");
        let mut w = mcap::Writer::new(BufWriter::new(File::create(&f).unwrap())).unwrap();
        let ch = w
            .add_channel(0, "p/state/imu", "cdr", &BTreeMap::new())
            .unwrap();
        w.write_metadata(&Metadata {
            name: "rollo.run".into(),
            metadata: BTreeMap::from([("prefix".to_string(), "p".to_string())]),
        })
        .unwrap();
        // Incompressible bytes, so that the chunks, not the summary, make the file.
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut noise = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x.to_le_bytes()
        };
        for i in 0..2000u32 {
            let data: Vec<u8> = (0..8).flat_map(|_| noise()).collect();
            w.write_to_known_channel(
                &MessageHeader {
                    channel_id: ch,
                    sequence: i,
                    log_time: u64::from(i),
                    publish_time: u64::from(i),
                },
                &data,
            )
            .unwrap();
            if i == 999 {
                // A chunk boundary: what a recorder killed later has on disk.
                w.flush().unwrap();
            }
        }
        w.finish().unwrap();
        drop(w);
        let whole = Recording::read(&f).unwrap();
        assert_eq!(
            (whole.messages.len(), whole.cut_short.as_deref()),
            (2000, None)
        );
        let bytes = std::fs::read(&f).unwrap();
        std::fs::write(&f, &bytes[..bytes.len() * 3 / 4]).unwrap();
        let cut = Recording::read(&f).unwrap();
        assert!(cut.cut_short.is_some(), "the cut is said");
        assert_eq!(cut.prefix, "p");
        assert!(
            (1000..2000).contains(&cut.messages.len()),
            "the messages before the cut are kept: {}",
            cut.messages.len()
        );
        assert!(
            cut.messages
                .iter()
                .enumerate()
                .all(|(i, m)| m.log_time == i as u64),
            "in order, none invented"
        );
        assert!(summary(&f).unwrap().contains("cut short"));
    }
}
