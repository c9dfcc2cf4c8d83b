//! Replaying a recording onto a prefix, and looking inside one.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use rollo_interfaces::schema::from_cdr;
use rollo_interfaces::topic_types::OBSERVED;
use rollo_interfaces::with_topic_type;
use rollo_runtime::clock::now_ns;
use rollo_runtime::ipc::SetNode;
use rollo_runtime::lifecycle::terminating;

use super::{META_RECORDER, Recording};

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
    if rec.parts.len() > 1 {
        s.push_str(&format!("  {} parts:\n", rec.parts.len()));
        for p in &rec.parts {
            s.push_str(&format!(
                "    {} ({} messages)\n",
                p.path.display(),
                p.messages
            ));
        }
    }
    for p in &rec.other_runs {
        s.push_str(&format!("  {} is of another run: not read\n", p.display()));
    }
    for (t, n) in counts {
        s.push_str(&format!("  {t:<22} {n:>8} messages\n"));
    }
    if let Some(m) = rec.metadata.get(META_RECORDER) {
        s.push_str(&format!(
            "  recorder: {} messages, {} missed\n",
            m.get("messages").map_or("?", String::as_str),
            m.get("missed").map_or("?", String::as_str)
        ));
    }
    for p in rec.cut_short() {
        s.push_str(&format!(
            "  {} cut short ({}): its recorder did not finish it; the messages above are what it holds\n",
            p.path.display(),
            p.cut_short.as_deref().unwrap_or_default()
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
