//! What every receiver of the set checks before it uses a message: values
//! finite and inside the physical ranges of [`limits`], quaternions of unit
//! norm, time stamps neither from the future nor from the far past, and
//! each publisher's sequence numbers increasing ([`Sequences`]). A failed
//! check names its [`Reject`] reason; receivers count them per reason
//! ([`Rejections`]) and publish the total in their [`crate::Diagnostics`].
//!
//! Pure functions of the message and the receiver's clock: no IPC, so the
//! same code is fuzzed (`fuzz/`) and unit-tested.
//!
//! ```
//! use rollo_interfaces::validate::{self, Reject};
//! use rollo_interfaces::{Header, ImuSample};
//! let now = 10_000_000_000;
//! let mut imu = ImuSample { header: Header::new(1, now, now), ..ImuSample::default() };
//! assert_eq!(validate::imu(&imu, now), Ok(()));
//! imu.gyro[0] = f64::NAN;
//! assert_eq!(validate::imu(&imu, now), Err(Reject::NonFinite));
//! ```

use crate::Header;

mod fuzz;
mod inbox;
mod messages;
#[doc(hidden)]
pub use fuzz::exercise;
pub use inbox::{Inbox, Rejections, Sequences};
pub use messages::{
    estimate, fix, imu, map_update, path_command, rotor, terrain_answer, terrain_query, wrench,
};

/// The physical ranges of the contract. A value outside is not a
/// measurement or a command of a spherical robot of MODEL.md's class.
pub mod limits {
    /// Largest angular rate a gyro reports (rad/s): ±2000 °/s, the full
    /// scale of BMI088/ICM-42688-class parts.
    pub const GYRO_RADPS: f64 = 34.91;
    /// Largest specific force an accelerometer reports (m/s²): ±24 g.
    pub const ACCEL_MPS2: f64 = 235.4;
    /// Largest coordinate of a position (m, inertial): 100 km from the origin.
    pub const POSITION_M: f64 = 1.0e5;
    /// Largest angular velocity of the shell (rad/s, inertial).
    pub const OMEGA_RADPS: f64 = 200.0;
    /// Largest contact-point speed component (m/s).
    pub const SPEED_MPS: f64 = 100.0;
    /// Largest component of a generalized force (N or N·m).
    pub const FORCE_N: f64 = 1.0e5;
    /// Largest entry of Gᵀ (m, dimensionless).
    pub const G_ENTRY: f64 = 1.0e3;
    /// Largest rotor thrust magnitude with ideal (unbounded) actuators (N).
    pub const THRUST_N: f64 = 1.0e4;
    /// Largest scenario time (s): about 116 days.
    pub const SAMPLE_TIME_S: f64 = 1.0e7;
    /// Largest size of a map file sent to the set (bytes): a 4000 × 4000
    /// cell map.
    pub const MAP_BYTES: u64 = 1 << 30;
    /// Largest sphere radius of a terrain query (m).
    pub const RADIUS_M: f64 = 100.0;
    /// Tolerance of the unit-norm check of a quaternion.
    pub const QUATERNION_NORM: f64 = 1.0e-6;
    /// A time stamp later than the receiver's clock by more than this is
    /// from the future (ns): every process reads the same CLOCK_MONOTONIC,
    /// so anything beyond scheduling jitter is a fault.
    pub const FUTURE_NS: u64 = 1_000_000;
    /// A message published longer ago than this is from the far past (ns):
    /// the history of a dead publisher, a replay, a stuck driver.
    pub const MAX_AGE_NS: u64 = 1_000_000_000;
}

/// Why a message was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Reject {
    /// A NaN or an infinity.
    NonFinite,
    /// A value outside [`limits`].
    OutOfRange,
    /// A quaternion off unit norm.
    NotUnitQuaternion,
    /// A time stamp ahead of the receiver's clock.
    FromTheFuture,
    /// Published longer ago than [`limits::MAX_AGE_NS`].
    TooOld,
    /// A sequence number not above the publisher's last.
    Repeated,
    /// An unknown enumeration value or flag, or an inconsistent header.
    Malformed,
}

impl Reject {
    /// Every reason, in the order of [`Rejections::counts`].
    pub const ALL: [Reject; 7] = [
        Reject::NonFinite,
        Reject::OutOfRange,
        Reject::NotUnitQuaternion,
        Reject::FromTheFuture,
        Reject::TooOld,
        Reject::Repeated,
        Reject::Malformed,
    ];

    /// The reason's name in counters and reports.
    pub fn name(self) -> &'static str {
        match self {
            Reject::NonFinite => "non_finite",
            Reject::OutOfRange => "out_of_range",
            Reject::NotUnitQuaternion => "not_unit_quaternion",
            Reject::FromTheFuture => "from_the_future",
            Reject::TooOld => "too_old",
            Reject::Repeated => "repeated",
            Reject::Malformed => "malformed",
        }
    }

    fn index(self) -> usize {
        Reject::ALL
            .iter()
            .position(|r| *r == self)
            .expect("every reason is listed")
    }
}

/// True when every value is finite.
pub fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

pub(crate) fn finite(v: &[f64]) -> Result<(), Reject> {
    if all_finite(v) {
        Ok(())
    } else {
        Err(Reject::NonFinite)
    }
}

pub(crate) fn within(v: &[f64], bound: f64) -> Result<(), Reject> {
    finite(v)?;
    if v.iter().all(|x| x.abs() <= bound) {
        Ok(())
    } else {
        Err(Reject::OutOfRange)
    }
}

fn non_negative(v: &[f64]) -> Result<(), Reject> {
    finite(v)?;
    if v.iter().all(|x| *x >= 0.0) {
        Ok(())
    } else {
        Err(Reject::OutOfRange)
    }
}

/// A finite quaternion of unit norm within [`limits::QUATERNION_NORM`].
pub fn quaternion(q: &[f64; 4]) -> Result<(), Reject> {
    finite(q)?;
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    if (n - 1.0).abs() < limits::QUATERNION_NORM {
        Ok(())
    } else {
        Err(Reject::NotUnitQuaternion)
    }
}

/// The receiver's clock for the header checks: the time of the check and
/// how old (by wall time) a message may be. In real time that is
/// [`limits::MAX_AGE_NS`]; in lockstep a message's wall-clock age says
/// nothing (the set's time is the step, and a set starved of CPU by others
/// is late, not wrong), so [`Now::lockstep`] takes any age. A bare `u64`
/// (ns, CLOCK_MONOTONIC) is the real-time rule.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Now {
    /// The time of the check (ns, CLOCK_MONOTONIC).
    pub ns: u64,
    /// The oldest publication admitted (ns before `ns`).
    pub max_age_ns: u64,
}

impl Now {
    /// Real time: messages older than [`limits::MAX_AGE_NS`] are refused.
    pub fn wall(ns: u64) -> Self {
        Self {
            ns,
            max_age_ns: limits::MAX_AGE_NS,
        }
    }

    /// Lockstep: no message is refused for its wall-clock age.
    pub fn lockstep(ns: u64) -> Self {
        Self {
            ns,
            max_age_ns: u64::MAX,
        }
    }

    /// [`Self::lockstep`] when `lockstep`, else [`Self::wall`].
    pub fn of(ns: u64, lockstep: bool) -> Self {
        if lockstep {
            Self::lockstep(ns)
        } else {
            Self::wall(ns)
        }
    }
}

impl From<u64> for Now {
    fn from(ns: u64) -> Self {
        Self::wall(ns)
    }
}

/// The header's time stamps against the receiver's clock `now`: neither
/// stamp later than `now` + [`limits::FUTURE_NS`], the publication not
/// older than the clock's `max_age_ns`, the origin not after the
/// publication.
pub fn header(h: &Header, now: impl Into<Now>) -> Result<(), Reject> {
    let now = now.into();
    let late = now.ns.saturating_add(limits::FUTURE_NS);
    if h.publish_ns > late || h.origin_ns > late {
        return Err(Reject::FromTheFuture);
    }
    if now.ns.saturating_sub(h.publish_ns) > now.max_age_ns {
        return Err(Reject::TooOld);
    }
    if h.origin_ns > h.publish_ns.saturating_add(limits::FUTURE_NS) {
        return Err(Reject::Malformed);
    }
    Ok(())
}

pub(crate) fn sample_time(t: f64) -> Result<(), Reject> {
    finite(&[t])?;
    if (0.0..=limits::SAMPLE_TIME_S).contains(&t) {
        Ok(())
    } else {
        Err(Reject::OutOfRange)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{
        MapUpdate, PathCommand, RotorCommand, StateEstimate, WrenchRequest, estimate_flags,
        path_kind, wrench_flags,
    };

    const NOW: u64 = 50_000_000_000;

    fn circle(parameters: [f64; 6]) -> PathCommand {
        PathCommand {
            header: Header::new(1, NOW - 1000, NOW - 1000),
            start_time_s: 2.0,
            kind: path_kind::CIRCLE,
            command_id: 1,
            parameters,
        }
    }

    #[test]
    fn path_commands_are_checked_by_kind() {
        assert_eq!(
            path_command(&circle([0.0, 0.0, 3.0, 0.5, 0.0, 0.0]), NOW),
            Ok(())
        );
        // Non-finite, zero radius, too fast, a parameter the kind does not use.
        let bad = [
            ([f64::NAN, 0.0, 3.0, 0.5, 0.0, 0.0], Reject::NonFinite),
            ([0.0, 0.0, 0.0, 0.5, 0.0, 0.0], Reject::OutOfRange),
            ([0.0, 0.0, 80.0, 1.0, 0.0, 0.0], Reject::OutOfRange),
            ([0.0, 0.0, 3.0, 0.5, 0.0, 1.0], Reject::Malformed),
        ];
        for (p, why) in bad {
            assert_eq!(path_command(&circle(p), NOW), Err(why), "{p:?}");
        }
        let mut unknown = circle([0.0, 0.0, 3.0, 0.5, 0.0, 0.0]);
        unknown.kind = 9;
        assert_eq!(path_command(&unknown, NOW), Err(Reject::Malformed));
        let mut spin = circle([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]);
        spin.kind = path_kind::CONSTANT_ANGULAR_VELOCITY;
        assert_eq!(path_command(&spin, NOW), Ok(()));
        spin.parameters[4] = 1.0;
        assert_eq!(path_command(&spin, NOW), Err(Reject::Malformed));
        let mut late = circle([0.0, 0.0, 3.0, 0.5, 0.0, 0.0]);
        late.start_time_s = -1.0;
        assert_eq!(path_command(&late, NOW), Err(Reject::OutOfRange));
        let mut old = circle([0.0, 0.0, 3.0, 0.5, 0.0, 0.0]);
        old.header.publish_ns = NOW - 2 * limits::MAX_AGE_NS;
        assert_eq!(path_command(&old, NOW), Err(Reject::TooOld));
    }

    /// Lockstep takes a message of any wall-clock age (a set starved of CPU
    /// by others is late, not wrong) and still refuses one from the future.
    #[test]
    fn lockstep_refuses_nothing_for_its_age() {
        let h = |publish_ns| Header::new(1, publish_ns, publish_ns);
        let old = h(NOW - 2 * limits::MAX_AGE_NS);
        assert_eq!(header(&old, NOW), Err(Reject::TooOld));
        assert_eq!(header(&old, Now::wall(NOW)), Err(Reject::TooOld));
        assert_eq!(header(&old, Now::lockstep(NOW)), Ok(()));
        assert_eq!(header(&h(0), Now::of(NOW, true)), Ok(()));
        let future = h(NOW + 2 * limits::FUTURE_NS);
        assert_eq!(
            header(&future, Now::lockstep(NOW)),
            Err(Reject::FromTheFuture)
        );
        let mut c = RotorCommand {
            header: old,
            ..Default::default()
        };
        c.thrust = [1.0; 6];
        assert_eq!(rotor(&c, 0.0, 6.0, NOW), Err(Reject::TooOld));
        assert_eq!(rotor(&c, 0.0, 6.0, Now::lockstep(NOW)), Ok(()));
    }

    #[test]
    fn map_updates_name_a_generation_and_a_size() {
        let ok = MapUpdate {
            header: Header::new(1, NOW, NOW),
            generation: 1,
            checksum: 7,
            size_bytes: 1000,
        };
        assert_eq!(map_update(&ok, NOW), Ok(()));
        assert_eq!(
            map_update(
                &MapUpdate {
                    generation: 0,
                    ..ok
                },
                NOW
            ),
            Err(Reject::OutOfRange)
        );
        assert_eq!(
            map_update(
                &MapUpdate {
                    size_bytes: limits::MAP_BYTES + 1,
                    ..ok
                },
                NOW
            ),
            Err(Reject::OutOfRange)
        );
    }

    fn good_estimate() -> StateEstimate {
        StateEstimate {
            header: Header::new(1, NOW - 1000, NOW - 2000),
            orientation: [1.0, 0.0, 0.0, 0.0],
            flags: estimate_flags::ALL_VALID,
            sample_time_s: 1.0,
            ..StateEstimate::default()
        }
    }

    #[test]
    fn each_fault_is_named() {
        let e = good_estimate();
        assert_eq!(estimate(&e, NOW), Ok(()));
        let mut bad = e;
        bad.omega[1] = f64::INFINITY;
        assert_eq!(estimate(&bad, NOW), Err(Reject::NonFinite));
        let mut bad = e;
        bad.contact[0] = 2.0e5;
        assert_eq!(estimate(&bad, NOW), Err(Reject::OutOfRange));
        let mut bad = e;
        bad.orientation = [1.0, 0.01, 0.0, 0.0];
        assert_eq!(estimate(&bad, NOW), Err(Reject::NotUnitQuaternion));
        let mut bad = e;
        bad.header.origin_ns = NOW + 2 * limits::FUTURE_NS;
        bad.header.publish_ns = bad.header.origin_ns;
        assert_eq!(estimate(&bad, NOW), Err(Reject::FromTheFuture));
        let mut bad = e;
        bad.header.publish_ns = NOW - 2 * limits::MAX_AGE_NS;
        bad.header.origin_ns = bad.header.publish_ns;
        assert_eq!(estimate(&bad, NOW), Err(Reject::TooOld));
        let mut bad = e;
        bad.flags |= 64;
        assert_eq!(estimate(&bad, NOW), Err(Reject::Malformed));
    }

    #[test]
    fn a_hold_needs_no_orientation_but_a_command_does() {
        let mut w = WrenchRequest {
            header: Header::new(1, NOW, NOW),
            flags: wrench_flags::HOLD,
            ..WrenchRequest::default()
        };
        assert_eq!(wrench(&w, NOW), Ok(()));
        w.flags = 0;
        assert_eq!(wrench(&w, NOW), Err(Reject::NotUnitQuaternion));
        w.orientation = [0.0, 0.0, 0.0, 1.0];
        assert_eq!(wrench(&w, NOW), Ok(()));
        w.generalized_force[2] = -2.0e5;
        assert_eq!(wrench(&w, NOW), Err(Reject::OutOfRange));
    }

    #[test]
    fn thrusts_outside_the_bounds_are_refused() {
        let mut c = RotorCommand {
            header: Header::new(1, NOW, NOW),
            thrust: [0.0, 1.0, 2.0, 3.0, 4.0, 6.0],
            ..RotorCommand::default()
        };
        assert_eq!(rotor(&c, 0.0, 6.0, NOW), Ok(()));
        c.thrust[5] = 6.000001;
        assert_eq!(rotor(&c, 0.0, 6.0, NOW), Err(Reject::OutOfRange));
        c.thrust[5] = f64::NAN;
        assert_eq!(rotor(&c, 0.0, 6.0, NOW), Err(Reject::NonFinite));
    }

    #[test]
    fn sequences_are_per_publisher() {
        let mut s = Sequences::default();
        assert_eq!(s.check(7, 1), Ok(0));
        assert_eq!(s.check(7, 2), Ok(0));
        assert_eq!(s.check(7, 2), Err(Reject::Repeated));
        assert_eq!(s.check(7, 1), Err(Reject::Repeated));
        assert_eq!(s.check(7, 6), Ok(3));
        // A restarted publisher is another publisher: it starts at 1.
        assert_eq!(s.check(9, 1), Ok(0));
        assert_eq!(s.check(7, 7), Ok(0));
        assert_eq!(s.check(7, 0), Err(Reject::Malformed));
        // Eight publishers are remembered: seven more push out 9, the least
        // recently heard, and a ninth after them the next least recent.
        for p in 100..107 {
            assert_eq!(s.check(p, 5), Ok(0));
        }
        assert_eq!(s.check(7, 8), Ok(0));
        assert_eq!(s.check(200, 1), Ok(0));
        assert_eq!(s.check(9, 1), Ok(0), "forgotten, so heard as new");
        assert_eq!(s.check(7, 8), Err(Reject::Repeated), "still remembered");
    }

    #[test]
    fn rejections_count_per_reason() {
        let mut r = Rejections::default();
        r.record(Reject::TooOld);
        r.record(Reject::TooOld);
        r.record(Reject::NonFinite);
        r.gaps += 4;
        assert_eq!(r.of(Reject::TooOld), 2);
        assert_eq!(r.total(), 3);
        let named: Vec<_> = r.named().collect();
        assert_eq!(named.len(), 8);
        assert!(named.contains(&("too_old", 2)));
        assert!(named.contains(&("sequence_gaps", 4)));
    }
}
