//! The checks of each message of the contract.

use crate::{
    ImuSample, MapUpdate, PathCommand, PositionFix, RotorCommand, StateEstimate, TerrainAnswer,
    TerrainQuery, WrenchRequest, coordinates, estimate_flags, path_kind, rotor_flags,
    terrain_status, wrench_flags,
};

use super::{Now, Reject, finite, header, limits, non_negative, quaternion, sample_time, within};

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
