//! PX4's messages that the driver reads and writes, field for field as
//! `px4_msgs/msg/*.msg` declares them (constants are not serialized), with
//! their XCDR1 encoding. Units and frames are PX4's: FRD body, NED world,
//! times in µs of PX4's clock (synchronised with the agent when
//! `UXRCE_DDS_SYNCT` is set).

use crate::cdr::{CdrError, Reader, Writer};
use crate::release::Release;

/// `px4_msgs/msg/SensorCombined` (identical in v1.14–main).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorCombined {
    /// Time of the gyro sample (µs, PX4's clock).
    pub timestamp: u64,
    /// Angular rate averaged over the gyro's sampling period (rad/s, FRD body).
    pub gyro_rad: [f32; 3],
    /// Gyro sampling period (µs).
    pub gyro_integral_dt: u32,
    /// Accelerometer time minus `timestamp` (µs); `RELATIVE_TIMESTAMP_INVALID`: invalid.
    pub accelerometer_timestamp_relative: i32,
    /// Specific force averaged over the accelerometer's period (m/s², FRD body).
    pub accelerometer_m_s2: [f32; 3],
    /// Accelerometer sampling period (µs).
    pub accelerometer_integral_dt: u32,
    /// Per-axis clipping bits (`CLIPPING_X` = 1, `_Y` = 2, `_Z` = 4).
    pub accelerometer_clipping: u8,
    /// Per-axis clipping bits of the gyro.
    pub gyro_clipping: u8,
    /// Accelerometer calibration change counter.
    pub accel_calibration_count: u8,
    /// Gyro calibration change counter.
    pub gyro_calibration_count: u8,
}

impl SensorCombined {
    /// The DDS type name.
    pub const TYPE: &'static str = "px4_msgs::msg::dds_::SensorCombined_";
    /// `RELATIVE_TIMESTAMP_INVALID`: the accelerometer values are invalid.
    pub const RELATIVE_TIMESTAMP_INVALID: i32 = 0x7fff_ffff;

    /// The XCDR1 body.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.u64(self.timestamp);
        w.f32s(&self.gyro_rad);
        w.u32(self.gyro_integral_dt);
        w.i32(self.accelerometer_timestamp_relative);
        w.f32s(&self.accelerometer_m_s2);
        w.u32(self.accelerometer_integral_dt);
        w.u8(self.accelerometer_clipping);
        w.u8(self.gyro_clipping);
        w.u8(self.accel_calibration_count);
        w.u8(self.gyro_calibration_count);
        w.into_bytes()
    }

    /// Decodes an XCDR1 body.
    pub fn decode(b: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(Self::TYPE, b);
        let m = Self {
            timestamp: r.u64()?,
            gyro_rad: r.f32s()?,
            gyro_integral_dt: r.u32()?,
            accelerometer_timestamp_relative: r.i32()?,
            accelerometer_m_s2: r.f32s()?,
            accelerometer_integral_dt: r.u32()?,
            accelerometer_clipping: r.u8()?,
            gyro_clipping: r.u8()?,
            accel_calibration_count: r.u8()?,
            gyro_calibration_count: r.u8()?,
        };
        r.finish()?;
        Ok(m)
    }
}

/// `px4_msgs/msg/VehicleOdometry` (MESSAGE_VERSION 0; identical in v1.14–main).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleOdometry {
    /// Publication time (µs, PX4's clock).
    pub timestamp: u64,
    /// Time of the estimate (µs, PX4's clock).
    pub timestamp_sample: u64,
    /// `POSE_FRAME_*`: 1 NED, 2 FRD (arbitrary heading), 0 unknown.
    pub pose_frame: u8,
    /// Position of the vehicle (m, `pose_frame`); NaN when invalid.
    pub position: [f32; 3],
    /// Attitude [w, x, y, z], FRD body to `pose_frame`; NaN first value when invalid.
    pub q: [f32; 4],
    /// `VELOCITY_FRAME_*`: 1 NED, 2 FRD, 3 body FRD, 0 unknown.
    pub velocity_frame: u8,
    /// Velocity (m/s, `velocity_frame`).
    pub velocity: [f32; 3],
    /// Angular velocity (rad/s, FRD body).
    pub angular_velocity: [f32; 3],
    /// Variance of each position component (m²).
    pub position_variance: [f32; 3],
    /// Variance of the attitude error per body axis (rad²).
    pub orientation_variance: [f32; 3],
    /// Variance of each velocity component (m²/s²).
    pub velocity_variance: [f32; 3],
    /// Counts resets of attitude, velocity and position (wraps at 256).
    pub reset_counter: u8,
    /// Quality (0 invalid, else 1–100; "unused" in PX4's own estimator).
    pub quality: i8,
}

impl VehicleOdometry {
    /// The DDS type name.
    pub const TYPE: &'static str = "px4_msgs::msg::dds_::VehicleOdometry_";
    /// `POSE_FRAME_NED`.
    pub const POSE_FRAME_NED: u8 = 1;
    /// `POSE_FRAME_FRD`.
    pub const POSE_FRAME_FRD: u8 = 2;

    /// The XCDR1 body.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.u64(self.timestamp);
        w.u64(self.timestamp_sample);
        w.u8(self.pose_frame);
        w.f32s(&self.position);
        w.f32s(&self.q);
        w.u8(self.velocity_frame);
        w.f32s(&self.velocity);
        w.f32s(&self.angular_velocity);
        w.f32s(&self.position_variance);
        w.f32s(&self.orientation_variance);
        w.f32s(&self.velocity_variance);
        w.u8(self.reset_counter);
        w.i8(self.quality);
        w.into_bytes()
    }

    /// Decodes an XCDR1 body.
    pub fn decode(b: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(Self::TYPE, b);
        let m = Self {
            timestamp: r.u64()?,
            timestamp_sample: r.u64()?,
            pose_frame: r.u8()?,
            position: r.f32s()?,
            q: r.f32s()?,
            velocity_frame: r.u8()?,
            velocity: r.f32s()?,
            angular_velocity: r.f32s()?,
            position_variance: r.f32s()?,
            orientation_variance: r.f32s()?,
            velocity_variance: r.f32s()?,
            reset_counter: r.u8()?,
            quality: r.i8()?,
        };
        r.finish()?;
        Ok(m)
    }
}

/// `px4_msgs/msg/ActuatorMotors` (MESSAGE_VERSION 0; identical in v1.14–main).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorMotors {
    /// Publication time (µs, PX4's clock).
    pub timestamp: u64,
    /// Time of the sample this command answers (µs, PX4's clock).
    pub timestamp_sample: u64,
    /// Bit i: motor i is reversible.
    pub reversible_flags: u16,
    /// Normalised thrust of motors 1–12 in [-1, 1] (0–1 for non-reversible);
    /// NaN: disarmed (stopped).
    pub control: [f32; 12],
}

impl ActuatorMotors {
    /// The DDS type name.
    pub const TYPE: &'static str = "px4_msgs::msg::dds_::ActuatorMotors_";
    /// `NUM_CONTROLS`.
    pub const NUM_CONTROLS: usize = 12;

    /// The XCDR1 body.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.u64(self.timestamp);
        w.u64(self.timestamp_sample);
        w.u16(self.reversible_flags);
        w.f32s(&self.control);
        w.into_bytes()
    }

    /// Decodes an XCDR1 body.
    pub fn decode(b: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(Self::TYPE, b);
        let m = Self {
            timestamp: r.u64()?,
            timestamp_sample: r.u64()?,
            reversible_flags: r.u16()?,
            control: r.f32s()?,
        };
        r.finish()?;
        Ok(m)
    }
}

/// `px4_msgs/msg/OffboardControlMode` (identical in v1.14–main): the
/// offboard heartbeat, and which setpoints offboard control uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OffboardControlMode {
    /// Publication time (µs, PX4's clock).
    pub timestamp: u64,
    /// Position setpoints.
    pub position: bool,
    /// Velocity setpoints.
    pub velocity: bool,
    /// Acceleration setpoints.
    pub acceleration: bool,
    /// Attitude setpoints.
    pub attitude: bool,
    /// Body-rate setpoints.
    pub body_rate: bool,
    /// Thrust and torque setpoints.
    pub thrust_and_torque: bool,
    /// Direct actuator (motor) setpoints: the driver's mode.
    pub direct_actuator: bool,
}

impl OffboardControlMode {
    /// The DDS type name.
    pub const TYPE: &'static str = "px4_msgs::msg::dds_::OffboardControlMode_";

    /// The heartbeat of direct actuator control at `timestamp` (µs).
    pub fn direct_actuator(timestamp: u64) -> Self {
        Self {
            timestamp,
            direct_actuator: true,
            ..Self::default()
        }
    }

    /// The XCDR1 body.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.u64(self.timestamp);
        for b in [
            self.position,
            self.velocity,
            self.acceleration,
            self.attitude,
            self.body_rate,
            self.thrust_and_torque,
            self.direct_actuator,
        ] {
            w.bool(b);
        }
        w.into_bytes()
    }

    /// Decodes an XCDR1 body.
    pub fn decode(b: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(Self::TYPE, b);
        let m = Self {
            timestamp: r.u64()?,
            position: r.bool("position")?,
            velocity: r.bool("velocity")?,
            acceleration: r.bool("acceleration")?,
            attitude: r.bool("attitude")?,
            body_rate: r.bool("body_rate")?,
            thrust_and_torque: r.bool("thrust_and_torque")?,
            direct_actuator: r.bool("direct_actuator")?,
        };
        r.finish()?;
        Ok(m)
    }
}

/// `px4_msgs/msg/VehicleCommand` (MESSAGE_VERSION 0; identical in v1.14–main).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleCommand {
    /// Publication time (µs, PX4's clock).
    pub timestamp: u64,
    /// Parameter 1 (command-specific).
    pub param1: f32,
    /// Parameter 2.
    pub param2: f32,
    /// Parameter 3.
    pub param3: f32,
    /// Parameter 4.
    pub param4: f32,
    /// Parameter 5 (latitude for position commands).
    pub param5: f64,
    /// Parameter 6 (longitude for position commands).
    pub param6: f64,
    /// Parameter 7 (altitude for position commands).
    pub param7: f32,
    /// MAVLink command id (`VEHICLE_CMD_*`).
    pub command: u32,
    /// System that should execute the command.
    pub target_system: u8,
    /// Component that should execute the command (0 for all).
    pub target_component: u8,
    /// System sending the command.
    pub source_system: u8,
    /// Component sending the command.
    pub source_component: u16,
    /// 0: first transmission; 1–255: confirmations.
    pub confirmation: u8,
    /// True: from outside PX4 (the companion computer).
    pub from_external: bool,
}

impl VehicleCommand {
    /// The DDS type name.
    pub const TYPE: &'static str = "px4_msgs::msg::dds_::VehicleCommand_";
    /// `VEHICLE_CMD_DO_SET_MODE`.
    pub const DO_SET_MODE: u32 = 176;
    /// `VEHICLE_CMD_COMPONENT_ARM_DISARM`.
    pub const COMPONENT_ARM_DISARM: u32 = 400;

    /// The XCDR1 body.
    pub fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.u64(self.timestamp);
        w.f32(self.param1);
        w.f32(self.param2);
        w.f32(self.param3);
        w.f32(self.param4);
        w.f64(self.param5);
        w.f64(self.param6);
        w.f32(self.param7);
        w.u32(self.command);
        w.u8(self.target_system);
        w.u8(self.target_component);
        w.u8(self.source_system);
        w.u16(self.source_component);
        w.u8(self.confirmation);
        w.bool(self.from_external);
        w.into_bytes()
    }

    /// Decodes an XCDR1 body.
    pub fn decode(b: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(Self::TYPE, b);
        let m = Self {
            timestamp: r.u64()?,
            param1: r.f32()?,
            param2: r.f32()?,
            param3: r.f32()?,
            param4: r.f32()?,
            param5: r.f64()?,
            param6: r.f64()?,
            param7: r.f32()?,
            command: r.u32()?,
            target_system: r.u8()?,
            target_component: r.u8()?,
            source_system: r.u8()?,
            source_component: r.u16()?,
            confirmation: r.u8()?,
            from_external: r.bool("from_external")?,
        };
        r.finish()?;
        Ok(m)
    }
}

/// What the driver takes from `px4_msgs/msg/VehicleStatus`, whose layout
/// changes between releases ([`Release::vehicle_status_layout`]); every
/// field of the release's layout is read and checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VehicleStatus {
    /// Publication time (µs, PX4's clock).
    pub timestamp: u64,
    /// `ARMING_STATE_DISARMED` = 1, `ARMING_STATE_ARMED` = 2.
    pub arming_state: u8,
    /// The active mode (`NAVIGATION_STATE_*`; 14 offboard).
    pub nav_state: u8,
    /// A failsafe is active.
    pub failsafe: bool,
    /// The preflight checks pass.
    pub pre_flight_checks_pass: bool,
}

/// One field of a layout: its name and its primitive type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// `uint8` (or `int8`).
    U8(&'static str),
    /// `bool`.
    Bool(&'static str),
    /// `uint16`.
    U16(&'static str),
    /// `uint32`.
    U32(&'static str),
    /// `uint64`.
    U64(&'static str),
}

impl VehicleStatus {
    /// The DDS type name (the version is in the topic name, not the type).
    pub const TYPE: &'static str = "px4_msgs::msg::dds_::VehicleStatus_";
    /// `ARMING_STATE_ARMED`.
    pub const ARMING_STATE_ARMED: u8 = 2;
    /// `NAVIGATION_STATE_OFFBOARD`.
    pub const NAVIGATION_STATE_OFFBOARD: u8 = 14;

    /// True when armed.
    pub fn armed(&self) -> bool {
        self.arming_state == Self::ARMING_STATE_ARMED
    }

    /// Decodes an XCDR1 body of `release`'s layout.
    pub fn decode(release: Release, b: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(Self::TYPE, b);
        let mut m = Self::default();
        for f in release.vehicle_status_layout() {
            match *f {
                Field::U8(name) => {
                    let v = r.u8()?;
                    match name {
                        "arming_state" => m.arming_state = v,
                        "nav_state" => m.nav_state = v,
                        _ => {}
                    }
                }
                Field::Bool(name) => {
                    let v = r.bool(name)?;
                    match name {
                        "failsafe" => m.failsafe = v,
                        "pre_flight_checks_pass" => m.pre_flight_checks_pass = v,
                        _ => {}
                    }
                }
                Field::U16(_) => {
                    r.u16()?;
                }
                Field::U32(_) => {
                    r.u32()?;
                }
                Field::U64(name) => {
                    let v = r.u64()?;
                    if name == "timestamp" {
                        m.timestamp = v;
                    }
                }
            }
        }
        r.finish()?;
        Ok(m)
    }

    /// Encodes `self` in `release`'s layout, the fields the driver does not
    /// read zero (for the tests' PX4 side).
    pub fn encode(&self, release: Release) -> Vec<u8> {
        let mut w = Writer::new();
        for f in release.vehicle_status_layout() {
            match *f {
                Field::U8("arming_state") => w.u8(self.arming_state),
                Field::U8("nav_state") => w.u8(self.nav_state),
                Field::U8(_) => w.u8(0),
                Field::Bool("failsafe") => w.bool(self.failsafe),
                Field::Bool("pre_flight_checks_pass") => w.bool(self.pre_flight_checks_pass),
                Field::Bool(_) => w.bool(false),
                Field::U16(_) => w.u16(0),
                Field::U32(_) => w.u32(0),
                Field::U64("timestamp") => w.u64(self.timestamp),
                Field::U64(_) => w.u64(0),
            }
        }
        w.into_bytes()
    }
}
