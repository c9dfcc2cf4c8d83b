//! Recordings of the set's traffic as MCAP (`rollo record`, `rollo up
//! --record`), their replay (`rollo replay`), and what can be read out of
//! them.
//!
//! **File.** One channel per pub-sub service (`{prefix}/{topic}`), its
//! schema the OMG IDL generated from the message's definition
//! ([`rollo_interfaces::schema`]), messages CDR-encoded — the struct's own
//! bytes behind a 4-byte header, so every f64 round-trips exactly. Log and
//! publish times are the messages' `header.publish_ns` (CLOCK_MONOTONIC).
//! Metadata `rollo.run` holds the run file, the run's id and the part's
//! number; `rollo.recorder` what the part received and missed per channel.
//! Terrain answers, request–response on the wire, are recorded from the
//! server's `terrain/answers` log.
//!
//! **Parts.** A recording is `FILE` and, beside it, `STEM.N.mcap` for
//! N = 1, 2, …: the parts after each `recorder.split_s` of wall time, and
//! what a restarted recorder records on in. Each is a whole MCAP file;
//! [`Recording::read`] reads the parts of `FILE`'s run as one recording.
//!
//! **Recorder.** Low priority (SCHED_OTHER, nice 10) on the deployment's
//! `processes.recorder` core (core 0, off the chain, by default). It wakes
//! every 5 ms on an absolute deadline and takes what the services hold;
//! a gap in a publisher's sequence numbers is counted as missed, never
//! waited for — the chain does not know it is being recorded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use rollo_interfaces::schema::{Message, from_cdr};

mod recorder;
mod replay;

pub use recorder::{RecorderOptions, record};
pub use replay::{ReplayOptions, replay, replay_run_file, summary};

/// The metadata record of the run: prefix, run file, run id, part number.
const META_RUN: &str = "rollo.run";
/// The metadata record of what a part received and missed.
const META_RECORDER: &str = "rollo.recorder";

/// Part `n` of the recording `file` (`STEM.n.mcap` beside it; 0 is `file`).
pub fn part_path(file: &Path, n: u32) -> PathBuf {
    if n == 0 {
        return file.to_path_buf();
    }
    let stem = file.file_stem().unwrap_or_default().to_string_lossy();
    let ext = file
        .extension()
        .map_or(String::new(), |e| format!(".{}", e.to_string_lossy()));
    file.with_file_name(format!("{stem}.{n}{ext}"))
}

/// Where a recorder writes next: `file`, or when `file` exists and is
/// kept (a restarted recorder's predecessor wrote it, or a part ended),
/// the first free part beside it, so that nothing is overwritten.
pub fn continued_path(file: &Path, keep: bool) -> PathBuf {
    if !keep || !file.exists() {
        return file.to_path_buf();
    }
    (1u32..)
        .map(|n| part_path(file, n))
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

/// One file of a recording.
#[derive(Debug, Clone, Default)]
pub struct Part {
    /// The file.
    pub path: PathBuf,
    /// Messages read from it.
    pub messages: usize,
    /// Why the file ended before its end (its recorder killed before it
    /// finished): the messages before are kept. `None` for a whole file.
    pub cut_short: Option<String>,
}

/// A recording read into memory.
#[derive(Debug, Clone, Default)]
pub struct Recording {
    /// The recorded set's prefix.
    pub prefix: String,
    /// Messages in log-time order, every part's.
    pub messages: Vec<Recorded>,
    /// Metadata records by name: the first part's, with `rollo.recorder`'s
    /// counts summed over the parts.
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// The files read, the first first.
    pub parts: Vec<Part>,
    /// Files named as parts beside the first that another run wrote: not read.
    pub other_runs: Vec<PathBuf>,
}

/// One file read: its metadata and messages (topics with the prefix).
struct File {
    metadata: BTreeMap<String, BTreeMap<String, String>>,
    messages: Vec<Recorded>,
    cut_short: Option<String>,
}

impl File {
    fn run(&self, key: &str) -> Option<&str> {
        self.metadata
            .get(META_RUN)
            .and_then(|m| m.get(key))
            .map(String::as_str)
    }

    /// Reads `path`; errors name the file.
    fn read(path: &Path) -> Result<Self> {
        let buf = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        // MCAP starts with its magic, 0x89 "MCAP0" CR LF (the MCAP spec).
        if !buf.starts_with(b"\x89MCAP0\r\n") {
            bail!(
                "{}: not an MCAP file (a recording of `rollo up --record` or `rollo record`)",
                path.display()
            );
        }
        let mut f = File {
            metadata: BTreeMap::new(),
            messages: Vec::new(),
            cut_short: None,
        };
        // A file that ends early (its recorder killed before it finished,
        // a copy cut short) is read up to where it ends: the records
        // before are kept, and `cut_short` says where and why.
        for rec in
            mcap::read::LinearReader::new(&buf).map_err(|e| anyhow!("{}: {e}", path.display()))?
        {
            match rec {
                Ok(mcap::records::Record::Metadata(m)) => {
                    f.metadata.insert(m.name, m.metadata);
                }
                Ok(_) => {}
                Err(e) => {
                    f.cut_short = Some(e.to_string());
                    break;
                }
            }
        }
        let strip = format!("{}/", f.run("prefix").unwrap_or_default());
        for m in mcap::MessageStream::new(&buf).map_err(|e| anyhow!("{}: {e}", path.display()))? {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    f.cut_short.get_or_insert_with(|| e.to_string());
                    break;
                }
            };
            let topic = m
                .channel
                .topic
                .strip_prefix(&strip)
                .unwrap_or(&m.channel.topic);
            f.messages.push(Recorded {
                topic: topic.to_string(),
                log_time: m.log_time,
                data: m.data.into_owned(),
            });
        }
        Ok(f)
    }
}

impl Recording {
    /// Reads `path` and the parts beside it of the same run (a recording
    /// made before runs had ids is its one file); errors name the file.
    pub fn read(path: &Path) -> Result<Self> {
        let first = File::read(path)?;
        let mut r = Recording {
            prefix: first.run("prefix").unwrap_or_default().to_string(),
            ..Default::default()
        };
        let run_id = first.run("run_id").map(str::to_string);
        r.add(path, first);
        if let Some(id) = run_id {
            for p in (1..).map(|n| part_path(path, n)).take_while(|p| p.exists()) {
                let f = File::read(&p)?;
                if f.run("run_id") == Some(id.as_str()) {
                    r.add(&p, f);
                } else {
                    r.other_runs.push(p);
                }
            }
        }
        // Stable: in one log time, the order the parts were written in.
        r.messages.sort_by_key(|m| m.log_time);
        if r.parts.len() > 1 {
            r.drop_repeats();
        }
        Ok(r)
    }

    /// Takes in one part: its messages, its metadata (counts summed).
    fn add(&mut self, path: &Path, f: File) {
        self.parts.push(Part {
            path: path.to_path_buf(),
            messages: f.messages.len(),
            cut_short: f.cut_short,
        });
        for (name, meta) in f.metadata {
            match self.metadata.get_mut(&name) {
                None => {
                    self.metadata.insert(name, meta);
                }
                Some(held) if name == META_RECORDER => {
                    for (k, v) in meta {
                        let count = |s: Option<&String>| s.and_then(|s| s.parse::<u64>().ok());
                        let sum = count(held.get(&k)).unwrap_or(0) + count(Some(&v)).unwrap_or(0);
                        held.insert(k, sum.to_string());
                    }
                }
                // The run's, the same in every part but for its number.
                Some(_) => {}
            }
        }
        self.messages.extend(f.messages);
    }

    /// Drops a message read twice: a restarted recorder's subscriber is
    /// handed each publisher's last sample again (history 1), which its
    /// predecessor may have written. The same topic, log time and bytes
    /// is the same message (its header holds the publisher's sequence).
    fn drop_repeats(&mut self) {
        let mut kept = 0;
        // Where the current log time's messages begin among those kept.
        let mut group = 0;
        for i in 0..self.messages.len() {
            let t = self.messages[i].log_time;
            if kept == 0 || self.messages[kept - 1].log_time != t {
                group = kept;
            }
            let (before, rest) = self.messages.split_at_mut(i);
            let m = &rest[0];
            if before[group..kept]
                .iter()
                .any(|k| k.topic == m.topic && k.data == m.data)
            {
                continue;
            }
            self.messages.swap(kept, i);
            kept += 1;
        }
        self.messages.truncate(kept);
    }

    /// The parts that ended before their end (see [`Part::cut_short`]).
    pub fn cut_short(&self) -> impl Iterator<Item = &Part> {
        self.parts.iter().filter(|p| p.cut_short.is_some())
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
            .get(META_RUN)
            .and_then(|m| m.get("run.toml"))
            .map(String::as_str)
    }
}

#[cfg(test)]
mod tests;
