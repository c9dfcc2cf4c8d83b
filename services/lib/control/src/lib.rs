//! What the controller decides each cycle, apart from its messages: which
//! estimate a cycle runs on or why it holds, whatever woke it
//! ([`EstimateGate`], [`Trigger`]), which
//! estimator it listens to and when another takes over
//! ([`EstimatorLock`]), whether an estimate may drive the law
//! ([`Admission`]), which terrain jet the cycle uses ([`TerrainChoice`]),
//! why a cycle holds ([`Hold`], [`HoldCounts`]), and the integral term that
//! does not wind up while the rotors are saturated ([`Integrator`]), and
//! when a commanded path replaces the reference ([`PathSwitch`]). Plain
//! types on plain values (ids, nanoseconds, nalgebra vectors); the
//! controller process turns its messages into these calls.

use nalgebra::Vector3;

pub mod gate;
pub use gate::{Decision, EstimateGate, GateCounts, Trigger};
use rollo_model::control::{AngularVelocityReference, Law, TrajectoryReference};
use rollo_model::terrain::{Jet, JetUnavailable};

/// Why a cycle held (τ = 0, flag `HOLD`, the allocator's safe output).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hold {
    /// No estimate has been admitted yet.
    NoEstimate,
    /// The newest estimate is older than the staleness bound.
    StaleEstimate,
    /// The estimate is non-finite, not a unit quaternion, or flagged invalid.
    InvalidEstimate,
    /// No terrain jet: the query failed and no good answer is near.
    NoTerrain,
    /// The terrain is too concave for the sphere at the contact.
    TooConcave,
    /// No estimate came because the run's last sample has passed: the set
    /// is stopping (counted apart, not a fault of the run).
    RunEnded,
}

/// Holds counted by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HoldCounts {
    /// [`Hold::NoEstimate`] (count).
    pub no_estimate: u64,
    /// [`Hold::StaleEstimate`] (count).
    pub stale_estimate: u64,
    /// [`Hold::InvalidEstimate`] (count).
    pub invalid_estimate: u64,
    /// [`Hold::NoTerrain`] (count).
    pub no_terrain: u64,
    /// [`Hold::TooConcave`] (count).
    pub too_concave: u64,
    /// [`Hold::RunEnded`] (count).
    pub run_ended: u64,
}

impl HoldCounts {
    /// Counts one hold.
    pub fn record(&mut self, h: Hold) {
        *match h {
            Hold::NoEstimate => &mut self.no_estimate,
            Hold::StaleEstimate => &mut self.stale_estimate,
            Hold::InvalidEstimate => &mut self.invalid_estimate,
            Hold::NoTerrain => &mut self.no_terrain,
            Hold::TooConcave => &mut self.too_concave,
            Hold::RunEnded => &mut self.run_ended,
        } += 1;
    }
}

/// Whether an estimate may drive the law this cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Admission {
    /// Older than this (ns, sample time to now) is stale.
    pub stale_ns: u64,
    /// Lockstep: the chain waits for every stage, so age means nothing.
    pub lockstep: bool,
}

impl Admission {
    /// `valid`: the estimate passed the contract's value checks and carries
    /// every validity flag; `origin_ns`: its IMU sample's time; `now_ns`:
    /// the cycle's time.
    ///
    /// ```
    /// use rollo_control::{Admission, Hold};
    /// let a = Admission { stale_ns: 20_000_000, lockstep: false };
    /// assert_eq!(a.check(true, 1_000, 5_000_000), Ok(()));
    /// assert_eq!(a.check(true, 1_000, 30_000_000), Err(Hold::StaleEstimate));
    /// assert_eq!(a.check(false, 1_000, 5_000_000), Err(Hold::InvalidEstimate));
    /// ```
    pub fn check(&self, valid: bool, origin_ns: u64, now_ns: u64) -> Result<(), Hold> {
        if !valid {
            return Err(Hold::InvalidEstimate);
        }
        if !self.lockstep && now_ns.saturating_sub(origin_ns) > self.stale_ns {
            return Err(Hold::StaleEstimate);
        }
        Ok(())
    }
}

/// What the estimator lock and hand-over counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LockCounts {
    /// Hand-overs to another estimator (count).
    pub switches: u64,
    /// Estimates of another estimator while the current one was fresh (count).
    pub conflicting: u64,
    /// The silence before the last hand-over (control periods).
    pub last_gap_cycles: u64,
    /// The longest such silence (control periods).
    pub max_gap_cycles: u64,
    /// The longest time from a new estimator's first estimate to control
    /// on its estimates (control periods, as the controller ran them: a
    /// new estimator that falls behind while it starts lengthens it).
    pub max_recovery_cycles: u64,
    /// The same in the estimates' own sample times: the sample time of the
    /// estimate control resumed on minus that of the new estimator's first
    /// (periods). `stale_cycles` − 1 when it answered consecutive samples.
    pub max_recovery_samples: u64,
}

/// The controller listens to one estimator at a time. Another estimator's
/// estimates are refused and counted while the current one is fresh (two
/// estimators publishing at once are reported, never mixed). Another takes
/// over only when the current one has been silent for the staleness bound
/// *and* the other has published that many estimates in a row since — so a
/// stall that delays both, then delivers them out of turn, never flips the
/// controller. The gap is recorded in cycles, and the recovery from the new
/// estimator's first estimate to resumed control both in cycles and in the
/// estimates' sample time (the staleness bound − 1 periods when the new one
/// answers every sample).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EstimatorLock {
    stale_cycles: u64,
    period_ns: u64,
    locked: Option<u32>,
    last_locked_ns: u64,
    /// The cycle and sample time (ns) of the new estimator's first estimate,
    /// until control resumes.
    switched_at: Option<(u64, u64)>,
    /// Estimates in a row from another estimator, and the cycle and sample
    /// time of the first.
    foreign_run: u64,
    first_foreign: Option<(u64, u64)>,
    counts: LockCounts,
}

impl EstimatorLock {
    /// A lock with a staleness bound of `stale_cycles` periods of `period_ns`.
    pub fn new(stale_cycles: u64, period_ns: u64) -> Self {
        Self {
            stale_cycles,
            period_ns,
            locked: None,
            last_locked_ns: 0,
            switched_at: None,
            foreign_run: 0,
            first_foreign: None,
            counts: LockCounts::default(),
        }
    }

    /// Whether to take an estimate of `estimator_id` for sample time
    /// `sample_ns` (ns), arriving at `now_ns` in control cycle `cycle`.
    pub fn accept(&mut self, estimator_id: u32, sample_ns: u64, now_ns: u64, cycle: u64) -> bool {
        let stale_ns = self.stale_cycles * self.period_ns;
        match self.locked {
            Some(id) if id == estimator_id => {
                self.foreign_run = 0;
                self.first_foreign = None;
            }
            Some(_) => {
                self.foreign_run += 1;
                self.first_foreign.get_or_insert((cycle, sample_ns));
                let silent = now_ns.saturating_sub(self.last_locked_ns) > stale_ns;
                if !silent {
                    self.counts.conflicting += 1;
                    return false;
                }
                if self.foreign_run < self.stale_cycles {
                    return false;
                }
                let gap = now_ns.saturating_sub(self.last_locked_ns) / self.period_ns;
                self.counts.switches += 1;
                self.counts.last_gap_cycles = gap;
                self.counts.max_gap_cycles = self.counts.max_gap_cycles.max(gap);
                self.switched_at = self.first_foreign.take();
                self.foreign_run = 0;
            }
            None => {}
        }
        self.locked = Some(estimator_id);
        self.last_locked_ns = now_ns;
        true
    }

    /// Control ran in cycle `cycle` on the estimate for sample time
    /// `sample_ns` (ns): closes a hand-over's recovery, if one is open.
    pub fn controlled(&mut self, cycle: u64, sample_ns: u64) {
        if let Some((c0, o0)) = self.switched_at.take() {
            let c = &mut self.counts;
            c.max_recovery_cycles = c.max_recovery_cycles.max(cycle - c0);
            let samples = (sample_ns.saturating_sub(o0) + self.period_ns / 2) / self.period_ns;
            c.max_recovery_samples = c.max_recovery_samples.max(samples);
        }
    }

    /// The estimator listened to, if any.
    pub fn active(&self) -> Option<u32> {
        self.locked
    }

    /// What the lock counted.
    pub fn counts(&self) -> LockCounts {
        self.counts
    }
}

/// The terrain jet a cycle uses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TerrainChoice {
    /// An answer for this cycle (or its Taylor expansion within reach).
    Fresh(Jet),
    /// The query failed: the last good answer, expanded to the contact.
    Fallback(Jet),
    /// Neither: the cycle holds.
    None,
}

impl TerrainChoice {
    /// The choice from a query's outcome and, if it failed, the fallback.
    pub fn of(query: Result<Jet, JetUnavailable>, fallback: impl FnOnce() -> Option<Jet>) -> Self {
        match query {
            Ok(j) => TerrainChoice::Fresh(j),
            Err(_) => fallback().map_or(TerrainChoice::None, TerrainChoice::Fallback),
        }
    }
}

/// The law's integral term, frozen while the rotors report saturation (no
/// wind-up: the error a saturated actuator cannot remove is not integrated).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Integrator {
    value: Vector3<f64>,
    saturated: bool,
}

impl Integrator {
    /// The integral so far.
    pub fn value(&self) -> Vector3<f64> {
        self.value
    }

    /// The newest rotor command's saturation flag.
    pub fn set_saturated(&mut self, saturated: bool) {
        self.saturated = saturated;
    }

    /// Integrates `rate` over `dt` (s), unless saturated.
    pub fn advance(&mut self, rate: &Vector3<f64>, dt: f64) {
        if !self.saturated {
            self.value += rate * dt;
        }
    }
}

/// A path to follow from a start time on: what a path command asks.
#[derive(Debug, Clone, PartialEq)]
pub struct NewPath {
    /// Scenario time at which the path starts (s); its own time is t − this.
    pub start_time_s: f64,
    /// The sender's number for it.
    pub id: u32,
    /// The reference, in the path's own time.
    pub reference: NewReference,
}

/// The reference of a [`NewPath`]: one for each law.
#[derive(Debug, Clone, PartialEq)]
pub enum NewReference {
    /// For the trajectory law (eq 28).
    Trajectory(TrajectoryReference),
    /// For the angular-velocity law (eq 18).
    AngularVelocity(AngularVelocityReference),
}

/// Why a path was not taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PathRefused {
    /// Its reference is for the other law.
    WrongLaw,
    /// It starts before the path being followed started, or before the
    /// last cycle: it cannot be taken at a cycle boundary any more.
    InThePast,
}

/// Path commands, taken at a cycle boundary: a path offered is held until
/// the first cycle at or after its start time, then it replaces the law's
/// reference and its own time starts (the target is the reference at
/// t − start). One path waits at a time: a newer offer replaces it.
#[derive(Debug, Clone, Default)]
pub struct PathSwitch {
    pending: Option<NewPath>,
    /// Scenario time the current path's own time starts at (s).
    origin_s: f64,
    /// The last cycle's time (s).
    now_s: f64,
    /// The id of the path being followed (0: the scenario's).
    active: u32,
    /// Paths taken (count).
    pub taken: u64,
    /// Offers refused: for the other law (count).
    pub wrong_law: u64,
    /// Offers refused: starting in the past (count).
    pub in_the_past: u64,
    /// Offers replaced by a newer one before they started (count).
    pub superseded: u64,
}

impl PathSwitch {
    /// Offers `path` for `law`; a refusal is counted.
    pub fn offer(&mut self, path: NewPath, law: &Law) -> Result<(), PathRefused> {
        let fits = matches!(
            (&path.reference, law),
            (NewReference::Trajectory(_), Law::Trajectory { .. })
                | (
                    NewReference::AngularVelocity(_),
                    Law::AngularVelocity { .. }
                )
        );
        if !fits {
            self.wrong_law += 1;
            return Err(PathRefused::WrongLaw);
        }
        if path.start_time_s < self.now_s || path.start_time_s < self.origin_s {
            self.in_the_past += 1;
            return Err(PathRefused::InThePast);
        }
        if self.pending.replace(path).is_some() {
            self.superseded += 1;
        }
        Ok(())
    }

    /// At the start of the cycle at time `t` (s): takes the waiting path if
    /// it has started, replacing `law`'s reference. True when it did (the
    /// caller resets what belonged to the old path, e.g. the integral).
    pub fn at_cycle(&mut self, t: f64, law: &mut Law) -> bool {
        self.now_s = t;
        let due = self.pending.as_ref().is_some_and(|p| t >= p.start_time_s);
        if !due {
            return false;
        }
        let Some(p) = self.pending.take() else {
            return false;
        };
        match (p.reference, law) {
            (NewReference::Trajectory(r), Law::Trajectory { reference, .. }) => *reference = r,
            (NewReference::AngularVelocity(r), Law::AngularVelocity { reference, .. }) => {
                *reference = r
            }
            // Checked by `offer`.
            _ => return false,
        }
        self.origin_s = p.start_time_s;
        self.active = p.id;
        self.taken += 1;
        true
    }

    /// The reference's own time at scenario time `t` (s).
    pub fn path_time(&self, t: f64) -> f64 {
        t - self.origin_s
    }

    /// The id of the path being followed (0: the scenario's own).
    pub fn active(&self) -> u32 {
        self.active
    }

    /// The start time of the path being followed (s; 0 for the scenario's).
    pub fn origin_s(&self) -> f64 {
        self.origin_s
    }
}

#[cfg(test)]
mod tests;
