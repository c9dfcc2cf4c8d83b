//! PX4's samples into the set: each is decoded, checked and converted to
//! rollo's frames and clock, or refused with its reason. A refused sample
//! reaches nothing; the caller counts it ([`Refusals`]).

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use rollo_interfaces::{Header, ImuSample, PositionFix};

use crate::clock::ClockMap;
use crate::config::Px4Config;
use crate::frames::{attitude_to_rollo, frd_to_flu, ned_to_enu};
use crate::msgs::{SensorCombined, VehicleOdometry, VehicleStatus};

/// Why a sample from PX4 was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refusal {
    /// Its bytes are not the message's layout (or not XCDR1 little-endian).
    Malformed,
    /// A value is NaN or infinite where the message needs a number.
    NonFinite,
    /// A value is beyond the deployment's limits, or a frame PX4's
    /// message calls unknown.
    OutOfRange,
    /// Older at arrival than the deployment allows.
    Stale,
    /// Not after the previous sample of its topic.
    OutOfOrder,
    /// PX4's odometry reset counter moved: a jump of its estimate.
    Reset,
    /// PX4's clock is not known yet: its first samples only teach the
    /// clock map ([`ClockMap::is_known`]).
    ClockUnknown,
    /// Its time is before the run's start ([`Inbound::start`]): the
    /// samples the driver learns PX4's clock from before the set starts.
    BeforeRun,
}

/// Refusals by reason (count).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Refusals {
    /// [`Refusal::Malformed`].
    pub malformed: u64,
    /// [`Refusal::NonFinite`].
    pub non_finite: u64,
    /// [`Refusal::OutOfRange`].
    pub out_of_range: u64,
    /// [`Refusal::Stale`].
    pub stale: u64,
    /// [`Refusal::OutOfOrder`].
    pub out_of_order: u64,
    /// [`Refusal::Reset`].
    pub resets: u64,
    /// [`Refusal::ClockUnknown`].
    pub clock_unknown: u64,
    /// [`Refusal::BeforeRun`].
    pub before_run: u64,
}

impl Refusals {
    /// Counts one refusal.
    pub fn count(&mut self, r: Refusal) {
        let c = match r {
            Refusal::Malformed => &mut self.malformed,
            Refusal::NonFinite => &mut self.non_finite,
            Refusal::OutOfRange => &mut self.out_of_range,
            Refusal::Stale => &mut self.stale,
            Refusal::OutOfOrder => &mut self.out_of_order,
            Refusal::Reset => &mut self.resets,
            Refusal::ClockUnknown => &mut self.clock_unknown,
            Refusal::BeforeRun => &mut self.before_run,
        };
        *c += 1;
    }

    /// All refusals of bad input (not of samples only early: before the
    /// clock is known or the run has started).
    pub fn total(&self) -> u64 {
        self.malformed
            + self.non_finite
            + self.out_of_range
            + self.stale
            + self.out_of_order
            + self.resets
    }
}

/// The inbound conversions of one PX4, with its clock map.
#[derive(Debug, Clone)]
pub struct Inbound {
    cfg: Px4Config,
    period_ns: u64,
    epoch_ns: u64,
    clock: ClockMap,
    imu_seq: u64,
    fix_seq: u64,
    last_imu_us: Option<u64>,
    last_fix_us: Option<u64>,
    reset_counter: Option<u8>,
}

/// An offset step beyond this restarts the clock map (ns).
const CLOCK_STEP_NS: u64 = 100_000_000;

impl Inbound {
    /// Conversions for `cfg` at the set's `period_ns`; scenario time counts
    /// from `epoch_ns` (CLOCK_MONOTONIC), and samples before it are refused
    /// ([`Refusal::BeforeRun`]; `u64::MAX`: not started, see [`Self::start`]).
    pub fn new(cfg: &Px4Config, period_ns: u64, epoch_ns: u64) -> Self {
        Self {
            cfg: cfg.clone(),
            period_ns,
            epoch_ns,
            clock: ClockMap::new(
                (cfg.clock_window_s * 1e9) as u64,
                cfg.link_latency_us * 1000,
                CLOCK_STEP_NS,
                cfg.clock_slew_ppm,
            ),
            imu_seq: 0,
            fix_seq: 0,
            last_imu_us: None,
            last_fix_us: None,
            reset_counter: None,
        }
    }

    /// The run starts at `epoch_ns`: scenario time counts from it, and
    /// samples before it are refused. Until then samples only teach the
    /// clock map, so that PX4's clock is known when the run starts.
    pub fn start(&mut self, epoch_ns: u64) {
        self.epoch_ns = epoch_ns;
    }

    /// The clock map (for the commands' timestamps and the report).
    pub fn clock(&self) -> &ClockMap {
        &self.clock
    }

    /// A `sensor_combined` body that arrived at `arrival_ns`, as an IMU
    /// sample: body FLU, its own time in `origin_ns`.
    pub fn imu(&mut self, body: &[u8], arrival_ns: u64) -> Result<ImuSample, Refusal> {
        let m = SensorCombined::decode(body).map_err(|_| Refusal::Malformed)?;
        let values = m.gyro_rad.iter().chain(&m.accelerometer_m_s2);
        if values.clone().any(|v| !v.is_finite()) {
            return Err(Refusal::NonFinite);
        }
        let gyro = Vector3::from(m.gyro_rad.map(f64::from));
        let accel = Vector3::from(m.accelerometer_m_s2.map(f64::from));
        // The accelerometer must be of the same sample: within half a period.
        let rel_ns = i64::from(m.accelerometer_timestamp_relative) * 1000;
        if m.timestamp == 0
            || m.accelerometer_timestamp_relative == SensorCombined::RELATIVE_TIMESTAMP_INVALID
            || rel_ns.unsigned_abs() * 2 > self.period_ns
            || gyro.amax() > self.cfg.gyro_max_rad_s
            || accel.amax() > self.cfg.accel_max_m_s2
        {
            return Err(Refusal::OutOfRange);
        }
        // A repeat or a small step back is a duplicate or a reordering; a
        // stamp far behind is old (stale) or PX4 rebooted (the clock map
        // decides).
        if let Some(last) = self.last_imu_us
            && m.timestamp <= last
            && last - m.timestamp < CLOCK_STEP_NS / 1000
        {
            return Err(Refusal::OutOfOrder);
        }
        let origin = self.clock.observe(m.timestamp, arrival_ns);
        if !self.clock.is_known() {
            return Err(Refusal::ClockUnknown);
        }
        if arrival_ns.saturating_sub(origin) > self.cfg.silence_periods * self.period_ns {
            return Err(Refusal::Stale);
        }
        if origin < self.epoch_ns {
            return Err(Refusal::BeforeRun);
        }
        self.last_imu_us = Some(m.timestamp);
        self.imu_seq += 1;
        Ok(ImuSample {
            header: Header::new(self.imu_seq, arrival_ns, origin),
            sample_time_s: self.scenario_time(origin),
            gyro: frd_to_flu(gyro).into(),
            accel: frd_to_flu(accel).into(),
        })
    }

    /// A `vehicle_odometry` body that arrived at `arrival_ns`, as a pose
    /// fix of the sphere's centre: inertial (ENU) position, FLU → ENU
    /// attitude when PX4 gives one, standard deviations from its variances.
    pub fn fix(&mut self, body: &[u8], arrival_ns: u64) -> Result<PositionFix, Refusal> {
        let m = VehicleOdometry::decode(body).map_err(|_| Refusal::Malformed)?;
        if m.pose_frame != VehicleOdometry::POSE_FRAME_NED {
            // FRD poses have an arbitrary heading: not rollo's inertial frame.
            return Err(Refusal::OutOfRange);
        }
        if !m.position.iter().all(|v| v.is_finite())
            || !m.position_variance.iter().all(|v| v.is_finite())
        {
            return Err(Refusal::NonFinite);
        }
        let has_q = m.q[0].is_finite();
        if has_q
            && (!m.q.iter().all(|v| v.is_finite())
                || !m.orientation_variance.iter().all(|v| v.is_finite()))
        {
            return Err(Refusal::NonFinite);
        }
        let norm =
            m.q.iter()
                .map(|v| f64::from(*v).powi(2))
                .sum::<f64>()
                .sqrt();
        if m.timestamp_sample == 0
            || m.quality < self.cfg.min_odometry_quality
            || m.position_variance.iter().any(|v| *v < 0.0)
            || m.orientation_variance.iter().any(|v| *v < 0.0)
            || (has_q && (norm - 1.0).abs() > 1e-3)
        {
            return Err(Refusal::OutOfRange);
        }
        if self.last_fix_us.is_some_and(|l| m.timestamp_sample <= l) {
            return Err(Refusal::OutOfOrder);
        }
        self.last_fix_us = Some(m.timestamp_sample);
        if let Some(r) = self.reset_counter.replace(m.reset_counter)
            && r != m.reset_counter
        {
            return Err(Refusal::Reset);
        }
        if !self.clock.is_known() {
            return Err(Refusal::ClockUnknown);
        }
        let origin = self.clock.map(m.timestamp_sample).min(arrival_ns);
        if arrival_ns - origin > self.cfg.max_fix_age_ms * 1_000_000 {
            return Err(Refusal::Stale);
        }
        if origin < self.epoch_ns {
            return Err(Refusal::BeforeRun);
        }
        let q_px4 = UnitQuaternion::from_quaternion(Quaternion::new(
            f64::from(m.q[0]),
            f64::from(m.q[1]),
            f64::from(m.q[2]),
            f64::from(m.q[3]),
        ));
        let q = if has_q {
            attitude_to_rollo(q_px4)
        } else {
            UnitQuaternion::identity()
        };
        // PX4's position is the flight controller's; the fix is the centre's.
        let fc = ned_to_enu(Vector3::from(m.position.map(f64::from)))
            + Vector3::from(self.cfg.inertial_origin);
        let centre = if has_q {
            fc - q * Vector3::from(self.cfg.fc_offset_m)
        } else {
            fc
        };
        let max_var = |v: &[f32; 3]| v.iter().fold(0.0f64, |a, x| a.max(f64::from(*x)));
        // PX4's pose is float32: it is known to its rounding at best, so a
        // variance below that (0 from a simulator's exact pose) is not an
        // exact fix, which the estimator would take as it is.
        let position_floor = f64::from(f32::EPSILON)
            * m.position
                .iter()
                .fold(1.0f64, |a, v| a.max(f64::from(v.abs())));
        let orientation_floor = f64::from(f32::EPSILON);
        self.fix_seq += 1;
        Ok(PositionFix {
            header: Header::new(self.fix_seq, arrival_ns, origin),
            sample_time_s: self.scenario_time(origin),
            position: centre.into(),
            orientation: [q.w, q.i, q.j, q.k],
            position_std_m: max_var(&m.position_variance).sqrt().max(position_floor),
            orientation_std_rad: if has_q {
                max_var(&m.orientation_variance)
                    .sqrt()
                    .max(orientation_floor)
            } else {
                0.0
            },
            has_orientation: u32::from(has_q),
            reserved: 0,
        })
    }

    /// A `vehicle_status` body of the deployment's release.
    pub fn status(&self, body: &[u8]) -> Result<VehicleStatus, Refusal> {
        VehicleStatus::decode(self.cfg.release, body).map_err(|_| Refusal::Malformed)
    }

    fn scenario_time(&self, origin_ns: u64) -> f64 {
        (origin_ns as i128 - self.epoch_ns as i128) as f64 * 1e-9
    }
}
