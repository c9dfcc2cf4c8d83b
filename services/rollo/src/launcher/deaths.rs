//! The deaths the launcher saw, and what followed each: detection, the
//! safe output, the restart, control resumed.

use serde::Serialize;

/// One death of a process, and what followed.
#[derive(Debug, Clone, Default, Serialize)]
pub struct FaultRecord {
    /// Process name.
    pub process: String,
    /// Its PID.
    pub pid: u32,
    /// How it ended (`signal: 9 (SIGKILL)`, `exit status: 1`, …).
    pub status: String,
    /// When the launcher sent SIGKILL (ns, CLOCK_MONOTONIC), if it injected the death.
    pub killed_ns: Option<u64>,
    /// When the launcher saw it dead (ns).
    pub detected_ns: u64,
    /// Detection delay (µs) after the kill; `None` for a death the launcher did not cause.
    pub detection_us: Option<f64>,
    /// Detection delay in control periods (count, rounded up).
    pub detection_cycles: Option<u64>,
    /// Dead iceoryx2 nodes whose resources were removed (count).
    pub dead_nodes_cleaned: usize,
    /// The first rotor command with the safe output after the death: its
    /// delay (µs) after the death (kill, or detection if not injected).
    pub safe_output_after_us: Option<f64>,
    /// Rotor commands with the safe output until control resumed (count).
    pub safe_outputs: u64,
    /// Whether it was restarted.
    pub restarted: bool,
    /// The new PID.
    pub new_pid: Option<u32>,
    /// Death to the new process's READY (µs).
    pub restart_us: Option<f64>,
    /// Death to the first rotor command without the safe output published
    /// after the restart (µs): control resumed.
    pub control_resumed_after_us: Option<f64>,
    /// The same in control periods (count, rounded up).
    pub control_resumed_after_cycles: Option<u64>,
    /// When the new process said READY (ns, CLOCK_MONOTONIC).
    pub ready_ns: Option<u64>,
}

impl FaultRecord {
    /// The death's time: the kill, or its detection if not injected (ns).
    pub fn origin_ns(&self) -> u64 {
        self.killed_ns.unwrap_or(self.detected_ns)
    }
}

/// A rotor command published at `at` (ns), with the safe output or not,
/// as evidence for the open faults: the first safe output after a death,
/// and the first command without it after the restarted process was ready.
pub(crate) fn attribute(faults: &mut [FaultRecord], at: u64, safe: bool, period_ns: u64) {
    for f in faults
        .iter_mut()
        .filter(|f| f.control_resumed_after_us.is_none())
    {
        if at < f.origin_ns() {
            continue;
        }
        if safe {
            f.safe_outputs += 1;
            f.safe_output_after_us
                .get_or_insert((at - f.origin_ns()) as f64 / 1e3);
        } else if f.ready_ns.is_some_and(|r| at > r) {
            f.control_resumed_after_us = Some((at - f.origin_ns()) as f64 / 1e3);
            f.control_resumed_after_cycles = Some((at - f.origin_ns()).div_ceil(period_ns));
        }
    }
}
