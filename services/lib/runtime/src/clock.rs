//! Monotonic time and the fixed-rate loop on absolute deadlines.
//!
//! [`sleep_until`] is `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`: the
//! deadline does not drift with the time spent in the cycle. An optional
//! spin margin (off by default) sleeps to `deadline − margin` and spins the
//! rest, trading CPU for wake-up jitter; production configs leave it at 0.
//!
//! ```
//! use rollo_runtime::clock::{FixedRate, now_ns};
//! let mut rate = FixedRate::new(now_ns(), 1_000_000, 0, 0);
//! let tick = rate.wait().unwrap();
//! assert!(tick.woke_ns >= tick.deadline_ns);
//! ```

use std::sync::atomic::Ordering;

/// CLOCK_MONOTONIC now (ns).
pub fn now_ns() -> u64 {
    let ts = rustix::time::clock_gettime(rustix::time::ClockId::Monotonic);
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns` even while the
/// process stops (a termination signal does not end it): for the timed
/// steps of a stop itself, such as a driver's repeated safe output.
pub fn pause_until(deadline_ns: u64) {
    let ts = rustix::time::Timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as i64,
        tv_nsec: (deadline_ns % 1_000_000_000) as i64,
    };
    while let Err(rustix::io::Errno::INTR) =
        rustix::thread::clock_nanosleep_absolute(rustix::thread::ClockId::Monotonic, &ts)
    {}
}

/// Sleeps until CLOCK_MONOTONIC reaches `deadline_ns`. Returns `false` if a
/// termination signal arrived (see [`crate::lifecycle`]).
pub fn sleep_until(deadline_ns: u64) -> bool {
    let ts = rustix::time::Timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as i64,
        tv_nsec: (deadline_ns % 1_000_000_000) as i64,
    };
    loop {
        if crate::lifecycle::TERMINATE.load(Ordering::Relaxed) {
            return false;
        }
        match rustix::thread::clock_nanosleep_absolute(rustix::thread::ClockId::Monotonic, &ts) {
            Ok(()) => return true,
            Err(rustix::io::Errno::INTR) => continue,
            Err(_) => return now_ns() >= deadline_ns,
        }
    }
}

/// One tick of a [`FixedRate`] loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Cycle index (count), including skipped cycles.
    pub index: u64,
    /// The absolute deadline of this cycle (ns).
    pub deadline_ns: u64,
    /// When the thread actually woke (ns).
    pub woke_ns: u64,
    /// Cycles skipped because the previous one overran by more than a period.
    pub skipped: u64,
}

impl Tick {
    /// Wake-up lateness (ns).
    pub fn lateness_ns(&self) -> u64 {
        self.woke_ns.saturating_sub(self.deadline_ns)
    }
}

/// A loop at a fixed period on absolute deadlines: cycle k wakes at
/// `epoch + phase + k·period`.
#[derive(Debug, Clone)]
pub struct FixedRate {
    epoch_ns: u64,
    period_ns: u64,
    phase_ns: u64,
    spin_margin_ns: u64,
    next: u64,
}

impl FixedRate {
    /// A loop of `period_ns` starting at `epoch_ns + phase_ns`, with an
    /// optional spin margin (ns; 0 = pure sleep).
    pub fn new(epoch_ns: u64, period_ns: u64, phase_ns: u64, spin_margin_ns: u64) -> Self {
        Self {
            epoch_ns,
            period_ns,
            phase_ns,
            spin_margin_ns,
            next: 0,
        }
    }

    /// The period (ns).
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline of cycle `k` (ns).
    pub fn deadline_of(&self, k: u64) -> u64 {
        self.epoch_ns + self.phase_ns + k * self.period_ns
    }

    /// Sleeps to the next deadline. If the loop has fallen more than a period
    /// behind, the missed cycles are skipped (and counted in the tick), never
    /// run back to back. `None` on termination.
    pub fn wait(&mut self) -> Option<Tick> {
        let now = now_ns();
        let mut skipped = 0;
        while self.deadline_of(self.next) + self.period_ns <= now {
            self.next += 1;
            skipped += 1;
        }
        let deadline = self.deadline_of(self.next);
        let sleep_to = deadline.saturating_sub(self.spin_margin_ns);
        if !sleep_until(sleep_to) {
            return None;
        }
        if self.spin_margin_ns > 0 {
            while now_ns() < deadline {
                std::hint::spin_loop();
            }
        }
        let tick = Tick {
            index: self.next,
            deadline_ns: deadline,
            woke_ns: now_ns(),
            skipped,
        };
        self.next += 1;
        Some(tick)
    }
}
