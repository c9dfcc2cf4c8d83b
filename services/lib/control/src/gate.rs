//! The one admission path of the controller: each received estimate is
//! checked by the contract, admitted (sequence gaps per publisher), handed
//! to the [`EstimatorLock`]; at each wake-up the gate decides whether the
//! cycle runs the law on an estimate or holds, and why; and it counts the
//! cycles, the holds for want of an estimate, and the deadline misses, by
//! one rule whatever woke the controller ([`Trigger`]).
//!
//! The controller process receives the messages and publishes; the gate
//! only sees estimates and nanoseconds.

use rollo_interfaces::validate::{self as contract, Inbox, Now};
use rollo_interfaces::{StateEstimate, estimate_flags};

use crate::{Admission, EstimatorLock, Hold};

/// What wakes the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trigger {
    /// Lockstep: every admitted estimate is a cycle of its own, at once;
    /// no message is refused for its wall-clock age and no cycle misses a
    /// deadline (the step is the set's time).
    Lockstep,
    /// Sensor-synchronous: woken by each estimate, the newest of a wake-up
    /// is the cycle's (an older one is skipped, counted). With none by the
    /// watchdog deadline — the last estimate's sample + one period +
    /// `allowance_ns` — the cycle holds, and the next deadline is one
    /// period on.
    Estimate {
        /// The control period (ns).
        period_ns: u64,
        /// How late after its sample's next tick an estimate may come (ns).
        allowance_ns: u64,
    },
    /// Fixed rate: a cycle every tick of the controller's clock on the
    /// newest estimate, the last one again if none is fresh (counted).
    FixedRate {
        /// The control period (ns).
        period_ns: u64,
    },
}

/// What a cycle does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// Run the law on this admitted estimate.
    Control(StateEstimate),
    /// Hold (τ = 0) for this reason, on the newest estimate if there is one.
    Hold(Hold, Option<StateEstimate>),
}

/// What the gate counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GateCounts {
    /// Cycles decided (each publishes one wrench request).
    pub cycles: u64,
    /// Estimates skipped for a newer one in the same wake-up (sensor-
    /// synchronous) and ticks the fixed-rate clock skipped.
    pub skipped_cycles: u64,
    /// Fixed-rate cycles that ran on the same estimate as the one before.
    pub repeated_estimates: u64,
    /// Holds because no estimate came by the watchdog deadline, for a
    /// sample within the run (after its last sample: [`Hold::RunEnded`],
    /// not counted here).
    pub estimate_deadline_holds: u64,
    /// Cycles published after the plant's tick that follows the one they
    /// answer, and cycles that never ran (estimates skipped for a newer
    /// one, ticks the clock skipped): the plant stepped without them.
    pub deadline_misses: u64,
}

/// The controller's estimate admission and cycle decisions.
#[derive(Debug, Clone)]
pub struct EstimateGate {
    trigger: Trigger,
    lock: EstimatorLock,
    admission: Admission,
    inbox: Inbox,
    /// Taken since the last decision.
    fresh: Option<StateEstimate>,
    /// The newest estimate a cycle was decided on.
    latest: Option<StateEstimate>,
    /// The sensor-synchronous watchdog deadline (ns).
    deadline_ns: u64,
    /// When the last decided cycle must be published by (ns), if it can miss.
    due_ns: Option<u64>,
    /// The run's last sample (ns, CLOCK_MONOTONIC; `u64::MAX`: none).
    last_sample_ns: u64,
    counts: GateCounts,
}

/// The sample time an estimate is for (ns), as the estimator lock counts
/// samples (a checked estimate's time is finite and not negative).
pub fn sample_ns(e: &StateEstimate) -> u64 {
    (e.sample_time_s * 1e9).round() as u64
}

impl EstimateGate {
    /// A gate for `trigger` whose first expected estimate is one period
    /// after the run's `epoch_ns`.
    pub fn new(trigger: Trigger, lock: EstimatorLock, admission: Admission, epoch_ns: u64) -> Self {
        let deadline_ns = match trigger {
            Trigger::Estimate {
                period_ns,
                allowance_ns,
            } => epoch_ns + period_ns + allowance_ns,
            _ => u64::MAX,
        };
        Self {
            trigger,
            lock,
            admission,
            inbox: Inbox::default(),
            fresh: None,
            latest: None,
            deadline_ns,
            due_ns: None,
            last_sample_ns: u64::MAX,
            counts: GateCounts::default(),
        }
    }

    /// The run's last sample is at `last_sample_ns` (CLOCK_MONOTONIC): a
    /// deadline (sensor-synchronous) or a tick (fixed rate) for a later
    /// sample holds as [`Hold::RunEnded`], the set stopping, not as a
    /// missing, repeated or stale estimate.
    pub fn with_last_sample(mut self, last_sample_ns: u64) -> Self {
        self.last_sample_ns = last_sample_ns;
        self
    }

    /// Whether the sample due at `tick_ns` comes after the run's last one,
    /// with half a period of slack: a driver's samples are not on the tick.
    fn after_run(&self, tick_ns: u64, period_ns: u64) -> bool {
        tick_ns > self.last_sample_ns.saturating_add(period_ns / 2)
    }

    /// Whether each taken estimate is decided at once (lockstep) rather
    /// than the newest of a wake-up.
    pub fn per_estimate(&self) -> bool {
        self.trigger == Trigger::Lockstep
    }

    /// The latest a controller woken by events may sleep to (ns): the
    /// watchdog deadline, or never for lockstep and the fixed rate.
    pub fn wake_by_ns(&self) -> u64 {
        self.deadline_ns
    }

    /// An estimate from `publisher`, received at `now_ns`: checked by the
    /// contract, admitted, offered to the lock. Returns whether it was
    /// taken for the next decision.
    pub fn offer(&mut self, publisher: u128, e: &StateEstimate, now_ns: u64) -> bool {
        let now = match self.trigger {
            Trigger::Lockstep => Now::lockstep(now_ns),
            _ => Now::wall(now_ns),
        };
        if !self
            .inbox
            .admit(publisher, e.header.seq, contract::estimate(e, now))
        {
            return false;
        }
        if !self
            .lock
            .accept(e.estimator_id, sample_ns(e), now_ns, self.counts.cycles)
        {
            return false;
        }
        if self.fresh.replace(*e).is_some() && matches!(self.trigger, Trigger::Estimate { .. }) {
            // The older sample's answer was due at the plant's next tick,
            // which stepped without it: a cycle that did not run, a miss.
            self.counts.skipped_cycles += 1;
            self.counts.deadline_misses += 1;
        }
        true
    }

    /// The clock skipped `ticks` ticks (fixed rate): each is a cycle that
    /// did not run, a miss.
    pub fn ticks_skipped(&mut self, ticks: u64) {
        self.counts.skipped_cycles += ticks;
        self.counts.deadline_misses += ticks;
    }

    /// The cycle of a wake-up at `woke_ns`, or `None` when there is none
    /// to run: no estimate taken and, sensor-synchronous, the deadline not
    /// passed. `plant_tick_ns` is the plant's tick the fixed-rate cycle
    /// answers (the clock's tick less the controller's phase).
    pub fn decide(&mut self, woke_ns: u64, plant_tick_ns: Option<u64>) -> Option<Decision> {
        let fresh = self.fresh.take();
        match self.trigger {
            Trigger::Lockstep => {
                let e = fresh?;
                self.latest = Some(e);
                self.due_ns = None;
            }
            Trigger::Estimate {
                period_ns,
                allowance_ns,
            } => match fresh {
                Some(e) => {
                    self.latest = Some(e);
                    self.due_ns = Some(e.header.origin_ns + period_ns);
                    // Never earlier than half a period from now: an
                    // estimate of an old sample must not start a burst of
                    // holds (at most one hold per period).
                    self.deadline_ns = (e.header.origin_ns + period_ns + allowance_ns)
                        .max(woke_ns + period_ns / 2);
                }
                None if woke_ns >= self.deadline_ns => {
                    // The sample whose estimate did not come is the tick
                    // the deadline follows by its allowance.
                    let ended =
                        self.after_run(self.deadline_ns.saturating_sub(allowance_ns), period_ns);
                    if !ended {
                        self.counts.estimate_deadline_holds += 1;
                    }
                    self.counts.cycles += 1;
                    self.due_ns = None;
                    self.deadline_ns = (self.deadline_ns + period_ns).max(woke_ns + period_ns / 2);
                    // Never one yet (an estimator left out and not yet
                    // replaced) is not a stale one.
                    let why = match self.latest {
                        _ if ended => Hold::RunEnded,
                        Some(_) => Hold::StaleEstimate,
                        None => Hold::NoEstimate,
                    };
                    return Some(Decision::Hold(why, self.latest));
                }
                None => return None,
            },
            Trigger::FixedRate { period_ns } => {
                // A tick after the run's last sample has no estimate due:
                // the set is stopping.
                let ended =
                    fresh.is_none() && plant_tick_ns.is_some_and(|t| self.after_run(t, period_ns));
                if ended {
                    self.counts.cycles += 1;
                    self.due_ns = None;
                    return Some(Decision::Hold(Hold::RunEnded, self.latest));
                }
                match fresh {
                    Some(e) => self.latest = Some(e),
                    None if self.latest.is_some() => self.counts.repeated_estimates += 1,
                    None => {}
                }
                self.due_ns = plant_tick_ns.map(|t| t + period_ns);
            }
        }
        self.counts.cycles += 1;
        let Some(e) = self.latest else {
            return Some(Decision::Hold(Hold::NoEstimate, None));
        };
        // The contract checked the values (finite, a unit quaternion) when
        // the estimate was offered; what is left is the estimator's own
        // verdict and the estimate's age at this cycle.
        let valid = e.flags & estimate_flags::ALL_VALID == estimate_flags::ALL_VALID;
        Some(
            match self.admission.check(valid, e.header.origin_ns, woke_ns) {
                Ok(()) => Decision::Control(e),
                Err(why) => Decision::Hold(why, Some(e)),
            },
        )
    }

    /// The decided cycle's request was published at `published_ns`: a miss
    /// if that is after it was due.
    pub fn published(&mut self, published_ns: u64) {
        if let Some(due) = self.due_ns.take()
            && published_ns > due
        {
            self.counts.deadline_misses += 1;
        }
    }

    /// The law ran on `e` in the last decided cycle (closes a hand-over's
    /// recovery in the lock).
    pub fn controlled(&mut self, e: &StateEstimate) {
        self.lock.controlled(self.counts.cycles, sample_ns(e));
    }

    /// What the gate counted.
    pub fn counts(&self) -> GateCounts {
        self.counts
    }

    /// The estimator lock (its counts, the estimator in control).
    pub fn lock(&self) -> &EstimatorLock {
        &self.lock
    }

    /// The estimates' refusals and gaps, by reason.
    pub fn inbox(&self) -> &Inbox {
        &self.inbox
    }
}

#[cfg(test)]
#[path = "gate_tests.rs"]
mod tests;
