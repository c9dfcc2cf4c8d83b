//! System tests of recording, replay and looking inside: `rollo up
//! --record`, the MCAP file read back by the `mcap` library, the bit-for-bit
//! controller replay, `rollo plot`, `rollo top` and `rollo echo`.

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::Duration;

mod common;
use common::{ROLLO, ok, rollo};

/// The two tests run one after the other: a lockstep recording must miss
/// nothing, and a real-time set beside it on two cores would starve the
/// recorder (nice 10) of the time it needs.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn prefix(test: &str) -> String {
    format!("r{}{test}", std::process::id())
}

/// A 3 s lockstep run recorded to `run.mcap`, its output in `up/`, both in
/// the returned folder, and its report, which says nothing was missed.
fn lockstep_recording(tag: &str) -> (tempfile::TempDir, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("run.mcap");
    let out = dir.path().join("up");
    ok(&rollo(&[
        "up",
        "--lockstep",
        "--duration",
        "3",
        "--prefix",
        &prefix(tag),
        "--record",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    let report: serde_json::Value = common::run::report(&out);
    assert_eq!(report["recording"]["missed"], 0, "{}", report["recording"]);
    (dir, report)
}

/// A lockstep recording opens with the `mcap` library: an OMG IDL schema
/// and a CDR channel per service, every message there (none missed), the
/// counts the recorder reports; replaying its estimates, rotor commands and
/// terrain answers into a fresh controller reproduces every recorded wrench
/// request bit for bit; and `rollo plot` draws it.
#[test]
fn a_recording_opens_replays_bit_for_bit_and_plots() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (dir, report) = lockstep_recording("rec");
    let file = dir.path().join("run.mcap");
    let p = prefix("rec");

    let buf = std::fs::read(&file).unwrap();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut schemas = BTreeMap::new();
    for m in mcap::MessageStream::new(&buf).unwrap() {
        let m = m.unwrap();
        assert_eq!(m.channel.message_encoding, "cdr");
        let s = m.channel.schema.as_ref().expect("a schema");
        assert_eq!(s.encoding, "omgidl");
        schemas.insert(s.name.clone(), String::from_utf8(s.data.to_vec()).unwrap());
        *counts.entry(m.channel.topic.clone()).or_default() += 1;
    }
    assert_eq!(counts.len(), 9, "{counts:?}");
    assert_eq!(schemas.len(), 9, "{:?}", schemas.keys());
    assert!(schemas["rollo::StateEstimate"].contains("double covariance[25];"));
    let steps = 3001;
    for topic in [
        "sensors/imu",
        "state/estimate",
        "control/wrench",
        "actuators/rotors",
    ] {
        // The allocator's last command, when it stops, is the safe output:
        // the recorder, stopped after the set, has it too.
        let last = u64::from(topic == "actuators/rotors");
        assert_eq!(counts[&format!("{p}/{topic}")], steps + last, "{topic}");
    }
    let total: u64 = counts.values().sum();
    assert_eq!(report["recording"]["messages"], total);

    let check = ok(&rollo(&[
        "replay",
        file.to_str().unwrap(),
        "--check-controller",
        "--prefix",
        &prefix("chk"),
    ]));
    assert!(
        check.contains(&format!(
            "{steps} wrench requests recorded, {steps} replayed, {steps} identical"
        )),
        "{check}"
    );

    let pics = dir.path().join("plot");
    ok(&rollo(&[
        "plot",
        file.to_str().unwrap(),
        "--out",
        pics.to_str().unwrap(),
    ]));
    for f in ["terrain.svg", "errors.svg", "latency.svg", "trajectory.csv"] {
        assert!(pics.join(f).is_file(), "{f}");
    }
}

/// A lockstep recording opens with the libraries Foxglove itself reads
/// files with (`tests/foxglove/read_mcap.mjs`: @mcap/core's indexed and
/// stream readers, @foxglove/omgidl-parser, @foxglove/omgidl-serialization):
/// every schema parses, every message of every channel decodes, the counts
/// match the recorder's, the decoded true states, estimates and rotor
/// commands are exactly what rollo's own decoder reads from the same bytes,
/// and the true states and estimates are the run's `truth.csv` and
/// `estimates.csv` rows exactly (the times to 1e-9 s: the files count
/// them in 10 ms records, the messages in steps).
#[test]
fn a_recording_opens_in_foxglove_s_own_readers() {
    // One at a time from here: installing the packages is a load too.
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let Some(npm) = common::node::foxglove_packages() else {
        return;
    };
    let (dir, report) = lockstep_recording("fox");
    let (file, out) = (dir.path().join("run.mcap"), dir.path().join("up"));
    let o = Command::new("node")
        .arg(npm.join("read_mcap.mjs"))
        .arg(&file)
        .output()
        .expect("running node");
    assert!(
        o.status.success(),
        "Foxglove's readers refused the recording:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let read: serde_json::Value = serde_json::from_slice(&o.stdout).expect("the script's JSON");
    let topics = read["topics"].as_object().unwrap();
    assert_eq!(topics.len(), 9, "{:?}", topics.keys());
    let mut total = 0;
    for (topic, t) in topics {
        assert_eq!(t["schema_encoding"], "omgidl", "{topic}");
        assert_eq!(t["message_encoding"], "cdr", "{topic}");
        assert!(t["messages"].as_u64().unwrap() > 0, "{topic}: no messages");
        assert_eq!(t["decoded"], t["messages"], "{topic}: not all decoded");
        total += t["messages"].as_u64().unwrap();
    }
    assert_eq!(report["recording"]["messages"], total);
    assert_eq!(read["summary_message_count"], total);
    assert_eq!(read["stream_reader_messages"], total);
    assert_eq!(read["stream_reader_done"], true);

    // Decoded values against the run's own files, bit for bit.
    let csv = |name: &str| -> Vec<Vec<f64>> {
        std::fs::read_to_string(out.join(name))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
            .collect()
    };
    for (topic, file) in [
        ("truth/state", "truth.csv"),
        ("state/estimate", "estimates.csv"),
    ] {
        let decoded: Vec<Vec<f64>> = read["values"][topic]
            .as_array()
            .unwrap_or_else(|| panic!("no {topic} values"))
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect()
            })
            .collect();
        let rows = csv(file);
        assert!(rows.len() > 250, "{file}: {} rows", rows.len());
        for row in &rows {
            let m = decoded
                .iter()
                .find(|m| (m[0] - row[0]).abs() < 1e-9)
                .unwrap_or_else(|| panic!("{topic}: no message at t = {}", row[0]));
            assert_eq!(
                m[1..],
                row[1..],
                "{topic} at t = {}: Foxglove decoded {m:?}, {file} has {row:?}",
                row[0]
            );
        }
    }
    // Exactly what rollo's own decoder reads from the same bytes (JSON
    // carries shortest round-trip decimals; only a zero's sign is lost).
    let buf = std::fs::read(&file).unwrap();
    let flat = |t: f64, parts: &[&[f64]]| -> Vec<f64> {
        std::iter::once(t)
            .chain(parts.iter().flat_map(|p| p.iter().copied()))
            .collect()
    };
    for topic in ["truth/state", "state/estimate"] {
        let ours: Vec<Vec<f64>> = mcap::MessageStream::new(&buf)
            .unwrap()
            .map(|m| m.unwrap())
            .filter(|m| m.channel.topic.ends_with(&format!("/{topic}")))
            .map(|m| {
                if topic == "truth/state" {
                    let s: rollo_interfaces::TrueState =
                        rollo_interfaces::schema::from_cdr(&m.data).unwrap();
                    flat(
                        s.sample_time_s,
                        &[&s.centre, &s.orientation, &s.omega, &s.contact_velocity],
                    )
                } else {
                    let s: rollo_interfaces::StateEstimate =
                        rollo_interfaces::schema::from_cdr(&m.data).unwrap();
                    flat(
                        s.sample_time_s,
                        &[&s.centre, &s.orientation, &s.omega, &s.contact_velocity],
                    )
                }
            })
            .collect();
        let theirs: Vec<Vec<f64>> = read["values"][topic]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| {
                r.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect()
            })
            .collect();
        assert_eq!(theirs, ours, "{topic}");
    }
    let ours: Vec<(f64, [f64; 6])> = mcap::MessageStream::new(&buf)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic.ends_with("/actuators/rotors"))
        .map(|m| {
            let c: rollo_interfaces::RotorCommand =
                rollo_interfaces::schema::from_cdr(&m.data).expect("a rotor command");
            (c.header.seq as f64, c.thrust)
        })
        .collect();
    let theirs = read["values"]["actuators/rotors"].as_array().unwrap();
    assert_eq!(theirs.len(), ours.len());
    for (t, (seq, thrust)) in theirs.iter().zip(&ours) {
        let t: Vec<f64> = t
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(t[0], *seq);
        assert_eq!(t[1..], thrust[..]);
    }
}

/// `rollo top` shows a running set's services with their publishers and
/// rates; `rollo echo` prints its estimates as they come.
#[test]
fn top_and_echo_look_inside_a_running_set() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let p = prefix("top");
    let set = Command::new(ROLLO)
        .args(["up", "--duration", "6", "--prefix", &p, "--out"])
        .arg(dir.path().join("up"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    let top = ok(&rollo(&["top", "--prefix", &p, "--frames", "1"]));
    let echo = ok(&rollo(&[
        "echo",
        "state/estimate",
        "--prefix",
        &p,
        "--count",
        "3",
    ]));
    let o = set.wait_with_output().unwrap();
    assert!(o.status.success());
    let imu = top
        .lines()
        .find(|l| l.trim_start().starts_with("sensors/imu"))
        .unwrap_or_else(|| panic!("{top}"));
    let cols: Vec<f64> = imu
        .split_whitespace()
        .skip(1)
        .take(3)
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(cols[0] >= 1.0, "an IMU publisher: {imu}");
    assert!(cols[2] > 500.0, "about 1 kHz: {imu}");
    assert!(top.contains("controller"), "{top}");
    assert_eq!(
        echo.lines()
            .filter(|l| l.starts_with("StateEstimate"))
            .count(),
        3,
        "{echo}"
    );
}

/// The per-10-ms records are written while a real-time set runs: before
/// the stop each file holds whole batches of whole rows, and after it every
/// row of the run, none dropped.
#[test]
fn the_run_records_are_written_while_the_set_runs() {
    use rollo_runtime::record::{BATCH_ROWS, read_csv, read_poses};
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("up");
    let mut set = Command::new(ROLLO)
        .args(["up", "--duration", "8", "--prefix", &prefix("stream")])
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let (trajectory, control) = (out.join("trajectory.csv"), out.join("control.csv"));
    let (truth, estimates) = (out.join("truth.csv"), out.join("estimates.csv"));
    // The first batch is 2.56 s of sample time: wait for it in every file.
    let t0 = std::time::Instant::now();
    let rows_now = || {
        [
            read_csv(&trajectory).map_or(0, |r| r.len()),
            read_csv(&control).map_or(0, |r| r.len()),
            read_poses(&truth).map_or(0, |r| r.len()),
            read_poses(&estimates).map_or(0, |r| r.len()),
        ]
    };
    let mut rows = rows_now();
    while rows.contains(&0) {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "no batch in {rows:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
        rows = rows_now();
    }
    assert!(
        set.try_wait().unwrap().is_none(),
        "the set had stopped: the records came at the stop"
    );
    for n in rows {
        assert_eq!(n % BATCH_ROWS, 0, "whole batches: {rows:?}");
    }
    let o = set.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // 8 s: the rows at 0, 10 ms, …, 8 s, in the plant's records.
    assert_eq!(read_csv(&trajectory).unwrap().len(), 801);
    assert_eq!(read_poses(&truth).unwrap().len(), 801);
    let report: serde_json::Value = common::run::report(&out);
    assert_eq!(
        report["record_rows_dropped"],
        serde_json::json!({}),
        "{report}"
    );
}

/// A real-time recording split every second: the parts are the report's
/// files, named `run.mcap`, `run.1.mcap`, …; each opens on its own, in
/// Foxglove's readers too, with every channel and one second of messages
/// at most; across the parts each channel's message numbers run 1, 2, … n
/// without a gap or a repeat (nothing lost or written twice at a split);
/// and read from `run.mcap` the parts are the one recording of all the
/// messages the recorder received.
#[test]
fn a_recording_split_every_second_loses_nothing_at_a_split() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let (file, out) = (dir.path().join("run.mcap"), dir.path().join("up"));
    ok(&rollo(&[
        "up",
        "--duration",
        "3.5",
        "--prefix",
        &prefix("split"),
        "--set",
        "recorder.split_s=1",
        "--record",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]));
    let report: serde_json::Value = common::run::report(&out);
    let parts: Vec<std::path::PathBuf> = report["recording"]["parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_str().unwrap().into())
        .collect();
    assert!(parts.len() >= 3, "3.5 s in parts of 1 s: {parts:?}");
    for (n, p) in parts.iter().enumerate() {
        let name = match n {
            0 => "run.mcap".to_string(),
            n => format!("run.{n}.mcap"),
        };
        assert_eq!(p, &dir.path().join(name));
    }
    let mut next: BTreeMap<String, u32> = BTreeMap::new();
    let mut total = 0u64;
    for p in &parts {
        let buf = std::fs::read(p).unwrap();
        let summary = mcap::Summary::read(&buf).unwrap().expect("a whole file");
        assert_eq!(summary.channels.len(), 9, "{}: every channel", p.display());
        let (mut first, mut last) = (u64::MAX, 0);
        for m in mcap::MessageStream::new(&buf).unwrap() {
            let m = m.unwrap();
            let n = next.entry(m.channel.topic.clone()).or_insert(1);
            assert_eq!(m.sequence, *n, "{} in {}", m.channel.topic, p.display());
            *n += 1;
            first = first.min(m.log_time);
            last = last.max(m.log_time);
            total += 1;
        }
        let span_s = (last - first) as f64 / 1e9;
        // A part ends at the first look (5 ms) after its second; what that
        // look takes may have been published up to a buffer's time earlier.
        assert!(span_s < 1.3, "{}: {span_s} s of messages", p.display());
    }
    assert_eq!(report["recording"]["messages"], total);
    let whole = rollo::recording::Recording::read(&file).unwrap();
    assert_eq!(whole.parts.len(), parts.len());
    assert_eq!(whole.messages.len() as u64, total);
    assert!(
        whole
            .messages
            .windows(2)
            .all(|w| w[0].log_time <= w[1].log_time)
    );
    let counts = &whole.metadata["rollo.recorder"];
    assert_eq!(
        counts["messages"],
        total.to_string(),
        "the parts' counts, summed"
    );
    assert_eq!(report["recording"]["missed"].to_string(), counts["missed"]);
    if let Some(npm) = common::node::foxglove_packages() {
        for p in &parts {
            let o = Command::new("node")
                .arg(npm.join("read_mcap.mjs"))
                .arg(p)
                .output()
                .expect("running node");
            assert!(
                o.status.success(),
                "Foxglove's readers refused {}:\n{}",
                p.display(),
                String::from_utf8_lossy(&o.stderr)
            );
            let read: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
            assert_eq!(read["stream_reader_done"], true, "{}", p.display());
        }
    }
}
