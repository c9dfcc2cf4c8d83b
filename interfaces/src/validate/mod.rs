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

use crate::{
    Header, ImuSample, MapUpdate, PathCommand, PositionFix, RotorCommand, StateEstimate,
    TerrainAnswer, TerrainQuery, WrenchRequest, coordinates, estimate_flags, path_kind,
    rotor_flags, terrain_status, wrench_flags,
};

mod inbox;
pub use inbox::{Inbox, Rejections, Sequences};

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

/// An IMU sample: finite, inside the gyro and accelerometer full scale.
pub fn imu(m: &ImuSample, now: impl Into<Now>) -> Result<(), Reject> {
    finite(&m.gyro)?;
    finite(&m.accel)?;
    sample_time(m.sample_time_s)?;
    within(&m.gyro, limits::GYRO_RADPS)?;
    within(&m.accel, limits::ACCEL_MPS2)?;
    header(&m.header, now)
}

/// A pose fix: finite, inside [`limits::POSITION_M`], standard deviations
/// non-negative, a unit quaternion when it carries an orientation.
pub fn fix(m: &PositionFix, now: impl Into<Now>) -> Result<(), Reject> {
    finite(&m.position)?;
    non_negative(&[m.position_std_m, m.orientation_std_rad])?;
    if m.has_orientation > 1 {
        return Err(Reject::Malformed);
    }
    if m.has_orientation == 1 {
        quaternion(&m.orientation)?;
    }
    sample_time(m.sample_time_s)?;
    within(&m.position, limits::POSITION_M)?;
    header(&m.header, now)
}

/// A state estimate: finite, inside the ranges, a unit quaternion, known flags.
pub fn estimate(m: &StateEstimate, now: impl Into<Now>) -> Result<(), Reject> {
    finite(&m.contact)?;
    finite(&m.centre)?;
    finite(&m.omega)?;
    finite(&m.contact_velocity)?;
    finite(&[m.psi])?;
    quaternion(&m.orientation)?;
    sample_time(m.sample_time_s)?;
    if m.flags & !(estimate_flags::ALL_VALID | estimate_flags::REASONS) != 0 {
        return Err(Reject::Malformed);
    }
    within(&m.contact, limits::POSITION_M)?;
    within(&m.centre, limits::POSITION_M)?;
    within(&m.omega, limits::OMEGA_RADPS)?;
    within(&m.contact_velocity, limits::SPEED_MPS)?;
    non_negative(&m.position_variance)?;
    non_negative(&m.orientation_variance)?;
    non_negative(&m.omega_variance)?;
    header(&m.header, now)
}

/// A wrench request: known coordinates and flags; unless it is a hold, τ
/// and Gᵀ finite and in range and the orientation a unit quaternion.
pub fn wrench(m: &WrenchRequest, now: impl Into<Now>) -> Result<(), Reject> {
    if m.coordinates != coordinates::ANGULAR_VELOCITY && m.coordinates != coordinates::CONTACT_POINT
    {
        return Err(Reject::Malformed);
    }
    if m.flags & !(wrench_flags::HOLD | wrench_flags::TERRAIN_FALLBACK) != 0 {
        return Err(Reject::Malformed);
    }
    finite(&m.generalized_force)?;
    if m.flags & wrench_flags::HOLD == 0 {
        for row in &m.g_transpose {
            finite(row)?;
        }
        quaternion(&m.orientation)?;
        sample_time(m.sample_time_s)?;
        for row in &m.g_transpose {
            within(row, limits::G_ENTRY)?;
        }
    }
    within(&m.generalized_force, limits::FORCE_N)?;
    header(&m.header, now)
}

/// A rotor command: every thrust finite and inside `[lower, upper]` (N),
/// known flags.
pub fn rotor(m: &RotorCommand, lower: f64, upper: f64, now: impl Into<Now>) -> Result<(), Reject> {
    finite(&m.thrust)?;
    let known = rotor_flags::SAFE_OUTPUT
        | rotor_flags::SATURATED
        | rotor_flags::NORMAL_FORCE_LOW
        | rotor_flags::SLIP_RISK
        | rotor_flags::ITERATION_CAP;
    if m.flags & !known != 0 {
        return Err(Reject::Malformed);
    }
    if !m.thrust.iter().all(|f| (lower..=upper).contains(f)) {
        return Err(Reject::OutOfRange);
    }
    header(&m.header, now)
}

/// A terrain query: a finite point inside [`limits::POSITION_M`] and a
/// positive radius up to [`limits::RADIUS_M`]. No clock check: the server
/// answers whatever a client asks, the answer carries its own stamps.
pub fn terrain_query(m: &TerrainQuery) -> Result<(), Reject> {
    finite(&[m.x, m.y, m.radius])?;
    within(&[m.x, m.y], limits::POSITION_M)?;
    if !(m.radius > 0.0 && m.radius <= limits::RADIUS_M) {
        return Err(Reject::OutOfRange);
    }
    Ok(())
}

/// A terrain answer: a known status, and a finite jet with a non-negative
/// σ_h when the status is OK.
pub fn terrain_answer(m: &TerrainAnswer) -> Result<(), Reject> {
    if m.status > terrain_status::NO_DATA {
        return Err(Reject::Malformed);
    }
    finite(&m.frame_origin)?;
    if m.status == terrain_status::OK {
        finite(&m.jet)?;
        finite(&[m.x, m.y])?;
        non_negative(&[m.height_std_m])?;
    }
    Ok(())
}

/// A path command: a known kind with finite parameters inside the
/// contract's ranges (a circle or a figure eight of positive size whose
/// speed the contact point can have, an angular velocity the shell can
/// have), unused parameters zero, a start time that is a sample time.
pub fn path_command(m: &PathCommand, now: impl Into<Now>) -> Result<(), Reject> {
    finite(&m.parameters)?;
    sample_time(m.start_time_s)?;
    let p = &m.parameters;
    let used = match m.kind {
        path_kind::CIRCLE | path_kind::FIGURE_EIGHT => {
            within(&p[..2], limits::POSITION_M)?;
            let (size, rate) = if m.kind == path_kind::CIRCLE {
                within(&[p[4]], 2.0 * std::f64::consts::PI)?;
                (p[2].max(0.0), p[3])
            } else {
                (p[2].max(p[3]), p[4])
            };
            // Parameters are finite here.
            if p[2] <= 0.0 || (m.kind == path_kind::FIGURE_EIGHT && p[3] <= 0.0) {
                return Err(Reject::OutOfRange);
            }
            within(&[size], limits::POSITION_M)?;
            within(&[rate], limits::OMEGA_RADPS)?;
            // The lemniscate's top speed is √(a² + b²) ν; the circle's r ν.
            within(&[2.0 * size * rate], limits::SPEED_MPS)?;
            5
        }
        path_kind::CONSTANT_ANGULAR_VELOCITY => {
            within(&p[..3], limits::OMEGA_RADPS)?;
            3
        }
        _ => return Err(Reject::Malformed),
    };
    if p[used..].iter().any(|x| *x != 0.0) {
        return Err(Reject::Malformed);
    }
    header(&m.header, now)
}

/// A map update: a first generation or later, a size a map file can have.
pub fn map_update(m: &MapUpdate, now: impl Into<Now>) -> Result<(), Reject> {
    if m.generation == 0 || m.size_bytes == 0 || m.size_bytes > limits::MAP_BYTES {
        return Err(Reject::OutOfRange);
    }
    header(&m.header, now)
}

/// Runs the checks on arbitrary bytes and panics where one admits what it
/// must not: the body of the `messages` fuzz target (`fuzz/`) and of its
/// regression test. Byte 0 picks the message type, bytes 1–8 the clock,
/// the rest are the message's bytes (any bytes are a message: plain data);
/// then the remaining bytes as (publisher, sequence) pairs for an [`Inbox`].
#[doc(hidden)]
pub fn exercise(data: &[u8]) {
    fn load<T: crate::schema::Message>(b: &[u8]) -> Option<T> {
        let n = std::mem::size_of::<T>();
        let mut cdr = crate::schema::CDR_LE.to_vec();
        cdr.extend_from_slice(b.get(..n)?);
        crate::schema::from_cdr(&cdr)
    }
    let Some((&which, rest)) = data.split_first() else {
        return;
    };
    let Some(now) = rest.get(..8) else {
        return;
    };
    let now = u64::from_le_bytes(now.try_into().expect("8 bytes"));
    let body = &rest[8..];
    let fin = |v: &[f64]| v.iter().all(|x| x.is_finite());
    match which % 9 {
        0 => {
            if let Some(m) = load::<ImuSample>(body)
                && imu(&m, now).is_ok()
            {
                assert!(fin(&m.gyro) && fin(&m.accel));
                assert!(m.gyro.iter().all(|g| g.abs() <= limits::GYRO_RADPS));
            }
        }
        1 => {
            if let Some(m) = load::<PositionFix>(body)
                && fix(&m, now).is_ok()
            {
                assert!(fin(&m.position));
            }
        }
        2 => {
            if let Some(m) = load::<StateEstimate>(body)
                && estimate(&m, now).is_ok()
            {
                assert!(fin(&m.contact) && fin(&m.omega) && fin(&m.orientation));
                assert!(m.header.publish_ns <= now.saturating_add(limits::FUTURE_NS));
            }
        }
        3 => {
            if let Some(m) = load::<WrenchRequest>(body)
                && wrench(&m, now).is_ok()
            {
                assert!(fin(&m.generalized_force));
                if m.flags & wrench_flags::HOLD == 0 {
                    assert!(m.g_transpose.iter().all(|r| fin(r)));
                }
            }
        }
        4 => {
            if let Some(m) = load::<RotorCommand>(body)
                && rotor(&m, 0.0, 6.0, now).is_ok()
            {
                assert!(m.thrust.iter().all(|f| (0.0..=6.0).contains(f)));
            }
        }
        5 => {
            if let Some(m) = load::<TerrainQuery>(body) {
                let _ = terrain_query(&m);
            }
            if let Some(m) = load::<TerrainAnswer>(body)
                && terrain_answer(&m).is_ok()
                && m.status == terrain_status::OK
            {
                assert!(fin(&m.jet));
            }
        }
        7 => {
            if let Some(m) = load::<PathCommand>(body)
                && path_command(&m, now).is_ok()
            {
                assert!(fin(&m.parameters) && m.start_time_s.is_finite());
                assert!((1..=3).contains(&m.kind));
            }
        }
        8 => {
            if let Some(m) = load::<MapUpdate>(body)
                && map_update(&m, now).is_ok()
            {
                assert!(m.size_bytes > 0 && m.size_bytes <= limits::MAP_BYTES);
            }
        }
        _ => {
            let mut inbox = Inbox::default();
            let mut last: Vec<(u128, u64)> = Vec::new();
            for pair in body.chunks_exact(3) {
                let publisher = u128::from(pair[0] % 4);
                let seq = u64::from(u16::from_le_bytes([pair[1], pair[2]]));
                if inbox.admit(publisher, seq, Ok(())) {
                    if let Some(l) = last.iter_mut().find(|l| l.0 == publisher) {
                        assert!(seq > l.1, "{seq} admitted after {}", l.1);
                        l.1 = seq;
                    } else {
                        last.push((publisher, seq));
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
