//! What every rollo process shares: iceoryx2 node set-up under a prefix
//! ([`ipc`]), the fixed-rate loop on absolute deadlines ([`clock`]), core
//! pinning, SCHED_FIFO and mlockall ([`rt`]), latency histograms
//! ([`histogram`]), configuration with unknown keys rejected ([`config`],
//! [`scenario`]), start and stop ([`lifecycle`]) and run records ([`record`]).

pub mod clock;
pub mod config;
pub mod faults;
pub mod histogram;
pub mod ipc;
pub mod lifecycle;
pub mod record;
pub mod results;
pub mod rt;
pub mod scenario;

/// Validity checks shared by the receivers of the set.
pub mod validate {
    /// True when every value is finite.
    pub fn finite(values: &[f64]) -> bool {
        values.iter().all(|v| v.is_finite())
    }

    /// True when `q` ([w, x, y, z]) is finite and of unit norm within 1e-6.
    pub fn unit_quaternion(q: &[f64; 4]) -> bool {
        finite(q) && (q.iter().map(|v| v * v).sum::<f64>().sqrt() - 1.0).abs() < 1e-6
    }
}
