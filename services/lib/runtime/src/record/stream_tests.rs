use std::io::Write;
use std::sync::mpsc::{Receiver, channel};

use super::*;
use crate::record::{PoseRow, read_poses, write_poses};

fn row(i: usize) -> PoseRow {
    let x = i as f64;
    PoseRow {
        t: x * 0.01,
        centre: [x.sin(), x.cos(), 0.2 + 1e-3 * x],
        q: [1.0, 0.0, 0.0, 0.0],
        omega: [x / 7.0, -x / 3.0, 1.0 / (1.0 + x)],
        contact_velocity: [0.5, -0.25],
    }
}

/// A writer that writes nothing until its gate opens (one message).
struct Gated {
    gate: Option<Receiver<()>>,
    out: Vec<u8>,
}

impl Gated {
    /// The writer, and the sender that opens its gate.
    fn new() -> (std::sync::mpsc::Sender<()>, Self) {
        let (open, gate) = channel();
        let out = Self {
            gate: Some(gate),
            out: Vec::new(),
        };
        (open, out)
    }
}

impl Write for Gated {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if let Some(g) = self.gate.take() {
            let _ = g.recv();
        }
        self.out.extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// A writer like a full disk.
struct Full;

impl Write for Full {
    fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
        Err(std::io::Error::from_raw_os_error(libc::ENOSPC))
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn a_streamed_file_is_the_file_written_at_once() {
    let dir = tempfile::tempdir().unwrap();
    // Not a whole number of batches: the last one goes at the finish.
    let rows: Vec<PoseRow> = (0..3 * BATCH_ROWS + 17).map(row).collect();
    for overflow in [Overflow::Block, Overflow::Drop] {
        let streamed = dir.path().join(format!("{overflow:?}.csv"));
        let mut s = RecordStream::create(&streamed, overflow).unwrap();
        for r in &rows {
            s.push(*r);
        }
        let counts = s.finish().unwrap();
        assert_eq!(
            counts,
            StreamCounts {
                written: rows.len() as u64,
                dropped: 0
            }
        );
        let whole = dir.path().join("whole.csv");
        write_poses(&whole, &rows).unwrap();
        assert_eq!(
            std::fs::read(&streamed).unwrap(),
            std::fs::read(&whole).unwrap()
        );
        assert_eq!(read_poses(&streamed).unwrap(), rows);
    }
}

#[test]
fn an_empty_stream_is_a_header() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("e.csv");
    let s = RecordStream::<PoseRow>::create(&path, Overflow::Drop).unwrap();
    assert_eq!(s.finish().unwrap(), StreamCounts::default());
    assert_eq!(read_poses(&path).unwrap(), vec![]);
}

#[test]
fn a_real_time_stream_drops_and_counts_what_a_stuck_writer_cannot_take() {
    let (open, out) = Gated::new();
    let path = Path::new("stuck.csv");
    let mut s = RecordStream::with_writer(path, Overflow::Drop, out).unwrap();
    // The writer is stuck on its header: every batch fills, then rows drop.
    // Returning at all is the property: the cycle never waits for a disk.
    let n = BATCHES * BATCH_ROWS + 100;
    for i in 0..n {
        s.push(row(i));
    }
    assert_eq!(s.dropped(), 100);
    open.send(()).unwrap();
    let c = s.finish().unwrap();
    assert_eq!(c.dropped, 100);
    assert_eq!(c.written, (BATCHES * BATCH_ROWS) as u64);
}

#[test]
fn a_lockstep_stream_waits_for_a_stuck_writer_and_keeps_every_row() {
    let (open, out) = Gated::new();
    let opened = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = opened.clone();
    let n = BATCHES * BATCH_ROWS + 100;
    let pusher = std::thread::spawn(move || {
        let mut s = RecordStream::with_writer(Path::new("l.csv"), Overflow::Block, out).unwrap();
        for i in 0..n {
            s.push(row(i));
        }
        // More rows than the batches hold: pushing them all needed the
        // writer, which could not write before the gate opened.
        assert!(flag.load(std::sync::atomic::Ordering::SeqCst));
        s.finish().unwrap()
    });
    std::thread::sleep(std::time::Duration::from_millis(50));
    opened.store(true, std::sync::atomic::Ordering::SeqCst);
    open.send(()).unwrap();
    let c = pusher.join().unwrap();
    assert_eq!(
        c,
        StreamCounts {
            written: n as u64,
            dropped: 0
        }
    );
}

#[test]
fn a_failing_disk_is_an_error_naming_the_file_and_never_holds_the_cycle() {
    for overflow in [Overflow::Drop, Overflow::Block] {
        let path = Path::new("/run/rollo/trajectory.csv");
        let mut s = RecordStream::with_writer(path, overflow, Full).unwrap();
        for i in 0..(2 * BATCHES * BATCH_ROWS) {
            s.push(row(i));
        }
        let e = s.finish().unwrap_err().to_string();
        assert!(e.contains("/run/rollo/trajectory.csv"), "{e}");
        assert!(e.contains("writing"), "{e}");
    }
}

#[test]
fn a_file_that_cannot_be_created_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no such folder").join("t.csv");
    let e = RecordStream::<PoseRow>::create(&path, Overflow::Drop)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        e.contains("creating") && e.contains("no such folder"),
        "{e}"
    );
}
