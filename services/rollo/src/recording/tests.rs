//! Unit tests of reading recordings and naming their parts.

use std::fs::File as StdFile;
use std::io::BufWriter;

use mcap::records::{MessageHeader, Metadata};

use super::*;

/// Writes a recording file of prefix `p`: `run` as its run id (none: a
/// recording from before ids), its `rollo.recorder` counts, and one
/// `state/imu` message (or `topic`) per (log time, byte).
fn write_part(path: &Path, run: Option<&str>, messages: &[(&str, u64, u8)], counts: (u64, u64)) {
    let mut w = mcap::Writer::new(BufWriter::new(StdFile::create(path).unwrap())).unwrap();
    let mut meta = BTreeMap::from([("prefix".to_string(), "p".to_string())]);
    if let Some(id) = run {
        meta.insert("run_id".into(), id.into());
    }
    w.write_metadata(&Metadata {
        name: META_RUN.into(),
        metadata: meta,
    })
    .unwrap();
    let mut channels = BTreeMap::new();
    for (i, &(topic, t, byte)) in messages.iter().enumerate() {
        let ch = *channels.entry(topic).or_insert_with(|| {
            w.add_channel(0, &format!("p/{topic}"), "cdr", &BTreeMap::new())
                .unwrap()
        });
        w.write_to_known_channel(
            &MessageHeader {
                channel_id: ch,
                sequence: i as u32,
                log_time: t,
                publish_time: t,
            },
            &[byte; 8],
        )
        .unwrap();
    }
    w.write_metadata(&Metadata {
        name: META_RECORDER.into(),
        metadata: BTreeMap::from([
            ("messages".to_string(), counts.0.to_string()),
            ("missed".to_string(), counts.1.to_string()),
        ]),
    })
    .unwrap();
    w.finish().unwrap();
}

/// (topic, log time) of each message read.
fn read_back(r: &Recording) -> Vec<(&str, u64, u8)> {
    r.messages
        .iter()
        .map(|m| (m.topic.as_str(), m.log_time, m.data[0]))
        .collect()
}

#[test]
fn the_parts_of_one_run_are_read_as_one_recording_and_another_run_s_are_not() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("run.mcap");
    let imu = "state/imu";
    write_part(&f, Some("p@1"), &[(imu, 0, 0), (imu, 10, 1)], (2, 1));
    write_part(&part_path(&f, 1), Some("p@1"), &[(imu, 20, 2)], (1, 0));
    // A file of an earlier run left beside it, then this run's next part
    // (the first free name).
    write_part(&part_path(&f, 2), Some("p@0"), &[(imu, 5, 9)], (1, 0));
    write_part(&part_path(&f, 3), Some("p@1"), &[(imu, 30, 3)], (1, 2));
    let r = Recording::read(&f).unwrap();
    assert_eq!(r.prefix, "p");
    assert_eq!(
        read_back(&r),
        [(imu, 0, 0), (imu, 10, 1), (imu, 20, 2), (imu, 30, 3)]
    );
    let parts: Vec<_> = r
        .parts
        .iter()
        .map(|p| (p.path.clone(), p.messages))
        .collect();
    assert_eq!(
        parts,
        [(f.clone(), 2), (part_path(&f, 1), 1), (part_path(&f, 3), 1)]
    );
    assert_eq!(r.other_runs, [part_path(&f, 2)]);
    // The counts of the parts, summed.
    let counts = &r.metadata[META_RECORDER];
    assert_eq!((&*counts["messages"], &*counts["missed"]), ("4", "3"));
    let s = summary(&f).unwrap();
    assert!(s.contains("3 parts") && s.contains("of another run"), "{s}");

    // A recording from before run ids is its one file.
    write_part(&f, None, &[(imu, 0, 0)], (1, 0));
    let r = Recording::read(&f).unwrap();
    assert_eq!((r.parts.len(), r.messages.len()), (1, 1));
    // A part given by its own name is read from there on.
    let r = Recording::read(&part_path(&f, 1)).unwrap();
    assert_eq!(read_back(&r), [(imu, 20, 2)]);
}

#[test]
fn a_sample_handed_again_to_a_restarted_recorder_is_read_once() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("run.mcap");
    let (imu, est) = ("state/imu", "state/estimate");
    write_part(
        &f,
        Some("p@1"),
        &[(imu, 10, 1), (est, 10, 1), (imu, 20, 2)],
        (3, 0),
    );
    // The restarted recorder's subscribers are handed each publisher's last
    // sample again (history 1): the same topic, time and bytes.
    write_part(
        &part_path(&f, 1),
        Some("p@1"),
        &[
            (imu, 20, 2),
            (est, 10, 1),
            (imu, 20, 7),
            (est, 20, 2),
            (imu, 30, 3),
        ],
        (5, 0),
    );
    let r = Recording::read(&f).unwrap();
    assert_eq!(
        read_back(&r),
        [
            (imu, 10, 1),
            (est, 10, 1),
            (imu, 20, 2),
            // Another message at the same time (other bytes), and another
            // topic's: kept.
            (imu, 20, 7),
            (est, 20, 2),
            (imu, 30, 3),
        ]
    );
}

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
    let mut w = mcap::Writer::new(BufWriter::new(StdFile::create(&f).unwrap())).unwrap();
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
    assert_eq!((whole.messages.len(), whole.cut_short().count()), (2000, 0));
    let bytes = std::fs::read(&f).unwrap();
    std::fs::write(&f, &bytes[..bytes.len() * 3 / 4]).unwrap();
    let cut = Recording::read(&f).unwrap();
    assert_eq!(cut.cut_short().count(), 1, "the cut is said");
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
