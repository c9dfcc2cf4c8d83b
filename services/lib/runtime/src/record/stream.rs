//! A record written while the run goes, in bounded memory.
//!
//! A process's cycle pushes rows into a batch it owns; a full batch goes
//! to a writer thread, which prints it to the file and hands the emptied
//! batch back. The batches are allocated once, at the start, and reused:
//! the cycle never allocates, frees or writes a file, and wakes the writer
//! once per batch ([`BATCH_ROWS`] rows, 2.56 s of 10 ms rows), not once per
//! row. The memory is the same for a minute as for a day.
//!
//! When the writer falls [`BATCHES`]` − 1` batches behind, a real-time
//! stream drops the newest rows and counts them ([`Overflow::Drop`]): the
//! cycle is never held by a disk. A lockstep run waits instead
//! ([`Overflow::Block`]): it is not real time, and its record is compared
//! row for row.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, sync_channel};
use std::thread::JoinHandle;

use super::{CsvRow, write_header};
use crate::error::FileError;

/// Rows per batch handed to the writer.
pub const BATCH_ROWS: usize = 256;

/// Batches in all: the one being filled and those the writer may hold.
pub const BATCHES: usize = 4;

/// The writer thread's stack (bytes).
const WRITER_STACK_BYTES: usize = 256 * 1024;

/// What a stream does with a row when every batch is with the writer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Overflow {
    /// Wait for the writer (lockstep: the record is complete).
    Block,
    /// Drop the row and count it (real time: the cycle never waits).
    Drop,
}

impl Overflow {
    /// The rule for a run: [`Overflow::Block`] in lockstep, else
    /// [`Overflow::Drop`].
    pub fn for_run(lockstep: bool) -> Self {
        if lockstep { Self::Block } else { Self::Drop }
    }
}

/// What a stream wrote and dropped (rows).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamCounts {
    /// Rows in the file.
    pub written: u64,
    /// Rows dropped because the writer was behind (or had failed).
    pub dropped: u64,
}

/// What the writer thread returns: rows written, or the failure.
type WriterResult = Result<u64, std::io::Error>;

/// A CSV record of `R` rows written by a thread of its own. Finish it with
/// [`RecordStream::finish`] to learn what was written; dropped unfinished
/// (an error path), it still writes what it holds.
pub struct RecordStream<R: CsvRow> {
    path: PathBuf,
    overflow: Overflow,
    /// The batch being filled (capacity [`BATCH_ROWS`]).
    batch: Vec<R>,
    /// Full batches to the writer; `None` once finished.
    full: Option<SyncSender<Vec<R>>>,
    /// Emptied batches back from it.
    empty: Receiver<Vec<R>>,
    writer: Option<JoinHandle<WriterResult>>,
    dropped: u64,
}

impl<R: CsvRow> RecordStream<R> {
    /// Creates (truncates) `path`, writes its header, and starts the
    /// writer thread, on the normal scheduler whatever the caller's.
    ///
    /// # Errors
    /// A [`FileError`] naming `path` when it cannot be created or the
    /// thread cannot start.
    pub fn create(path: &Path, overflow: Overflow) -> Result<Self, FileError> {
        let file = std::fs::File::create(path).map_err(FileError::io("creating", path))?;
        Self::with_writer(path, overflow, file)
    }

    /// As [`RecordStream::create`], into any writer (`path` names it in
    /// errors).
    ///
    /// # Errors
    /// A [`FileError`] naming `path` when the thread cannot start.
    pub fn with_writer(
        path: &Path,
        overflow: Overflow,
        out: impl Write + Send + 'static,
    ) -> Result<Self, FileError> {
        let (full_tx, full_rx) = sync_channel::<Vec<R>>(BATCHES);
        let (empty_tx, empty_rx) = sync_channel::<Vec<R>>(BATCHES);
        for _ in 1..BATCHES {
            empty_tx
                .try_send(Vec::with_capacity(BATCH_ROWS))
                .expect("the channel holds every batch");
        }
        let name = path
            .file_name()
            .map_or_else(|| "record".into(), |n| n.to_string_lossy().into_owned());
        let writer = std::thread::Builder::new()
            .name(format!("record {name}"))
            // Formatting rows needs little stack, and under mlockall every
            // byte of it is resident.
            .stack_size(WRITER_STACK_BYTES)
            .spawn(move || write_batches(out, &full_rx, &empty_tx))
            .map_err(FileError::io("starting the writer of", path))?;
        Ok(Self {
            path: path.to_path_buf(),
            overflow,
            batch: Vec::with_capacity(BATCH_ROWS),
            full: Some(full_tx),
            empty: empty_rx,
            writer: Some(writer),
            dropped: 0,
        })
    }

    /// Adds a row. Allocates nothing; hands a full batch to the writer.
    /// With every batch at the writer, [`Overflow::Drop`] drops the row
    /// and [`Overflow::Block`] waits for one.
    pub fn push(&mut self, row: R) {
        if self.batch.len() == BATCH_ROWS && !self.hand_over() {
            self.dropped += 1;
            return;
        }
        self.batch.push(row);
        if self.batch.len() == BATCH_ROWS {
            self.hand_over();
        }
    }

    /// Rows dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Swaps the full batch for an empty one and sends it; false when none
    /// is free (and, blocking, the writer has failed).
    fn hand_over(&mut self) -> bool {
        let next = match self.empty.try_recv() {
            Ok(b) => b,
            Err(TryRecvError::Empty) if self.overflow == Overflow::Block => {
                match self.empty.recv() {
                    Ok(b) => b,
                    Err(_) => return false,
                }
            }
            Err(_) => return false,
        };
        let full = std::mem::replace(&mut self.batch, next);
        if let Some(tx) = &self.full {
            // The channel holds every batch, so it is never full; a writer
            // that has stopped (failed) loses the batch, counted.
            if tx.try_send(full).is_err() {
                self.dropped += BATCH_ROWS as u64;
            }
        }
        true
    }

    /// Sends the last rows, waits for the writer, and says what the file
    /// holds.
    ///
    /// # Errors
    /// A [`FileError`] naming the file when writing it failed.
    pub fn finish(mut self) -> Result<StreamCounts, FileError> {
        let written = self.close()?;
        Ok(StreamCounts {
            written,
            dropped: self.dropped,
        })
    }

    fn close(&mut self) -> Result<u64, FileError> {
        let rest = std::mem::take(&mut self.batch);
        let rows = rest.len() as u64;
        // The sender goes with this statement, so the writer ends.
        if let Some(tx) = self.full.take()
            && rows > 0
            && tx.send(rest).is_err()
        {
            self.dropped += rows;
        }
        let Some(writer) = self.writer.take() else {
            return Ok(0);
        };
        match writer.join() {
            Ok(Ok(n)) => Ok(n),
            Ok(Err(e)) => Err(FileError::io("writing", &self.path)(e)),
            Err(_) => Err(FileError::format(&self.path, None, "its writer panicked")),
        }
    }
}

impl<R: CsvRow> Drop for RecordStream<R> {
    fn drop(&mut self) {
        if self.writer.is_some() {
            let _ = self.close();
        }
    }
}

/// The writer thread: header, then every batch as it comes, printed whole
/// and written with one `write_all`, so that the file (read while the run
/// goes, or left by a killed process) holds whole batches of whole rows.
fn write_batches<R: CsvRow>(
    mut out: impl Write,
    full: &Receiver<Vec<R>>,
    empty: &SyncSender<Vec<R>>,
) -> WriterResult {
    // The thread inherits a SCHED_FIFO caller's priority and must not
    // compete with its cycle. Refused, it only competes as before.
    let _ = crate::rt::normal_scheduler_for_this_thread();
    let mut text = Vec::new();
    write_header::<R>(&mut text)?;
    out.write_all(&text)?;
    out.flush()?;
    let mut written = 0u64;
    while let Ok(mut batch) = full.recv() {
        text.clear();
        for r in &batch {
            r.write_row(&mut text)?;
        }
        out.write_all(&text)?;
        out.flush()?;
        written += batch.len() as u64;
        batch.clear();
        // Back to the cycle; gone only when the stream is finishing.
        let _ = empty.try_send(batch);
    }
    Ok(written)
}

#[cfg(test)]
#[path = "stream_tests.rs"]
mod tests;
