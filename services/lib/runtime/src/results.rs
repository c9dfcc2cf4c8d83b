//! What each process leaves in the run folder when it stops:
//! `<name>.json` with its real-time set-up, CPU time, counters and
//! histograms. The launcher reads them into the run report.

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::FileError;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::counts::Counts;

use crate::histogram::Latency;
use crate::rt::RealtimeReport;

/// A process's results.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct ServiceResult {
    /// Process name.
    pub name: String,
    /// Its PID.
    pub pid: u32,
    /// What real-time set-up was applied or refused.
    pub realtime: RealtimeReport,
    /// CPU time used (user + system, µs).
    pub cpu_time_us: u64,
    /// Wall time from start to stop (µs).
    pub wall_time_us: u64,
    /// Counters by name.
    pub counters: BTreeMap<String, u64>,
    /// Histograms by name, as (value ns, count) pairs.
    pub histograms: BTreeMap<String, Vec<(u64, u64)>>,
    /// Moments of the run by name (CLOCK_MONOTONIC ns): `stop_requested`
    /// (the termination signal, when there was one) and `results_written`
    /// for every process, and what a process marks itself (the allocator's
    /// `final_safe_output`).
    #[serde(default)]
    pub marks_ns: BTreeMap<String, u64>,
    /// Anything worth reading.
    pub notes: Vec<String>,
}

impl ServiceResult {
    /// A result for process `name` with its real-time report.
    pub fn new(name: &str, realtime: RealtimeReport) -> Self {
        Self {
            name: name.into(),
            pid: std::process::id(),
            realtime,
            ..Self::default()
        }
    }

    /// Stores a histogram.
    pub fn histogram(&mut self, name: &str, h: &Latency) {
        self.histograms.insert(name.into(), h.to_pairs());
    }

    /// Stores the process's typed counters ([`crate::counts`]) as the flat
    /// map of the file, replacing what was there.
    pub fn set_counts<C: Serialize>(&mut self, counts: &C) {
        self.counters = crate::counts::to_map(counts);
    }

    /// The process's typed counters ([`crate::counts`]); a counter the file
    /// lacks is 0 (or `None`).
    pub fn counts<C: DeserializeOwned>(&self) -> C {
        crate::counts::from_map(&self.counters)
    }

    /// Reads `<dir>/<process>.json`'s typed counters.
    pub fn read_counts<C: Counts>(dir: &Path) -> Result<C, FileError> {
        Ok(Self::read(dir, C::PROCESS.name())?.counts())
    }

    /// Stores a moment of the run (CLOCK_MONOTONIC ns).
    pub fn mark(&mut self, name: &str, ns: u64) {
        self.marks_ns.insert(name.into(), ns);
    }

    /// Writes `<dir>/<name>.json`, stamping CPU time, when the stop was
    /// requested and when the results were written.
    pub fn write(mut self, dir: &Path, started_ns: u64) -> Result<(), FileError> {
        self.cpu_time_us = crate::rt::process_cpu_time_us();
        let now = crate::clock::now_ns();
        self.wall_time_us = (now.saturating_sub(started_ns)) / 1000;
        if let Some(t) = crate::lifecycle::termination_requested_ns() {
            self.mark("stop_requested", t);
        }
        self.mark("results_written", now);
        let path = dir.join(format!("{}.json", self.name));
        let text = serde_json::to_string_pretty(&self)
            .map_err(|e| FileError::format(&path, None, format!("encoding: {e}")))?;
        std::fs::write(&path, text).map_err(FileError::io("writing", &path))
    }

    /// Reads `<dir>/<name>.json`.
    pub fn read(dir: &Path, name: &str) -> Result<Self, FileError> {
        let path = dir.join(format!("{name}.json"));
        let text = std::fs::read_to_string(&path).map_err(FileError::io("reading", &path))?;
        serde_json::from_str(&text).map_err(|e| FileError::format(&path, Some(e.line()), e))
    }

    /// CPU time over wall time (% of one core).
    pub fn cpu_percent_of_one_core(&self) -> f64 {
        100.0 * self.cpu_time_us as f64 / self.wall_time_us.max(1) as f64
    }

    /// A stored histogram (empty if absent).
    pub fn latency(&self, name: &str) -> Latency {
        self.histograms
            .get(name)
            .map(|p| Latency::from_pairs(p))
            .unwrap_or_default()
    }
}
