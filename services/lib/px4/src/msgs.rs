//! PX4's messages that the driver reads and writes, field for field as
//! `px4_msgs/msg/*.msg` declares them (constants are not serialized), with
//! their XCDR1 encoding. Units and frames are PX4's: FRD body, NED world,
//! times in µs of PX4's clock (synchronised with the agent when
//! `UXRCE_DDS_SYNCT` is set).

use crate::cdr::{CdrError, Reader, Writer};
use crate::release::Release;

/// Declares a PX4 message once: the struct, its DDS type name, and its
/// encoding and decoding in the declared field order.
macro_rules! px4_message {
    (
        $(#[doc = $doc:literal])*
        $name:ident = $type_name:literal {
            $( $(#[doc = $fdoc:literal])* $f:ident : $t:ty ),* $(,)?
        }
    ) => {
        $(#[doc = $doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Default)]
        pub struct $name {
            $( $(#[doc = $fdoc])* pub $f: $t ),*
        }

        impl $name {
            /// The DDS type name.
            pub const TYPE: &'static str = $type_name;

            /// The XCDR1 body.
            pub fn encode(&self) -> Vec<u8> {
                let mut w = Writer::new();
                $( w.write(&self.$f); )*
                w.into_bytes()
            }

            /// Decodes an XCDR1 body.
            pub fn decode(b: &[u8]) -> Result<Self, CdrError> {
                let mut r = Reader::new(Self::TYPE, b);
                let m = Self { $( $f: r.read(stringify!($f))? ),* };
                r.finish()?;
                Ok(m)
            }
        }
    };
}

px4_message! {
    /// `px4_msgs/msg/SensorCombined` (identical in v1.14–main).
    SensorCombined = "px4_msgs::msg::dds_::SensorCombined_" {
        /// Time of the gyro sample (µs, PX4's clock).
        timestamp: u64,
        /// Angular rate averaged over the gyro's sampling period (rad/s, FRD body).
        gyro_rad: [f32; 3],
        /// Gyro sampling period (µs).
        gyro_integral_dt: u32,
        /// Accelerometer time minus `timestamp` (µs); `RELATIVE_TIMESTAMP_INVALID`: invalid.
        accelerometer_timestamp_relative: i32,
        /// Specific force averaged over the accelerometer's period (m/s², FRD body).
        accelerometer_m_s2: [f32; 3],
        /// Accelerometer sampling period (µs).
        accelerometer_integral_dt: u32,
        /// Per-axis clipping bits (`CLIPPING_X` = 1, `_Y` = 2, `_Z` = 4).
        accelerometer_clipping: u8,
        /// Per-axis clipping bits of the gyro.
        gyro_clipping: u8,
        /// Accelerometer calibration change counter.
        accel_calibration_count: u8,
        /// Gyro calibration change counter.
        gyro_calibration_count: u8,
    }
}

impl SensorCombined {
    /// `RELATIVE_TIMESTAMP_INVALID`: the accelerometer values are invalid.
    pub const RELATIVE_TIMESTAMP_INVALID: i32 = 0x7fff_ffff;
}

px4_message! {
    /// `px4_msgs/msg/VehicleOdometry` (MESSAGE_VERSION 0; identical in v1.14–main).
    VehicleOdometry = "px4_msgs::msg::dds_::VehicleOdometry_" {
        /// Publication time (µs, PX4's clock).
        timestamp: u64,
        /// Time of the estimate (µs, PX4's clock).
        timestamp_sample: u64,
        /// `POSE_FRAME_*`: 1 NED, 2 FRD (arbitrary heading), 0 unknown.
        pose_frame: u8,
        /// Position of the vehicle (m, `pose_frame`); NaN when invalid.
        position: [f32; 3],
        /// Attitude [w, x, y, z], FRD body to `pose_frame`; NaN first value when invalid.
        q: [f32; 4],
        /// `VELOCITY_FRAME_*`: 1 NED, 2 FRD, 3 body FRD, 0 unknown.
        velocity_frame: u8,
        /// Velocity (m/s, `velocity_frame`).
        velocity: [f32; 3],
        /// Angular velocity (rad/s, FRD body).
        angular_velocity: [f32; 3],
        /// Variance of each position component (m²).
        position_variance: [f32; 3],
        /// Variance of the attitude error per body axis (rad²).
        orientation_variance: [f32; 3],
        /// Variance of each velocity component (m²/s²).
        velocity_variance: [f32; 3],
        /// Counts resets of attitude, velocity and position (wraps at 256).
        reset_counter: u8,
        /// Quality (0 invalid, else 1–100; "unused" in PX4's own estimator).
        quality: i8,
    }
}

impl VehicleOdometry {
    /// `POSE_FRAME_NED`.
    pub const POSE_FRAME_NED: u8 = 1;
    /// `POSE_FRAME_FRD`.
    pub const POSE_FRAME_FRD: u8 = 2;
}

px4_message! {
    /// `px4_msgs/msg/ActuatorMotors` (MESSAGE_VERSION 0; identical in v1.14–main).
    ActuatorMotors = "px4_msgs::msg::dds_::ActuatorMotors_" {
        /// Publication time (µs, PX4's clock).
        timestamp: u64,
        /// Time of the sample this command answers (µs, PX4's clock).
        timestamp_sample: u64,
        /// Bit i: motor i is reversible.
        reversible_flags: u16,
        /// Normalised thrust of motors 1–12 in [-1, 1] (0–1 for non-reversible);
        /// NaN: disarmed (stopped).
        control: [f32; 12],
    }
}

impl ActuatorMotors {
    /// `NUM_CONTROLS`.
    pub const NUM_CONTROLS: usize = 12;
}

px4_message! {
    /// `px4_msgs/msg/OffboardControlMode` (identical in v1.15–main): the
    /// offboard heartbeat, and which setpoints offboard control uses.
    OffboardControlMode = "px4_msgs::msg::dds_::OffboardControlMode_" {
        /// Publication time (µs, PX4's clock).
        timestamp: u64,
        /// Position setpoints.
        position: bool,
        /// Velocity setpoints.
        velocity: bool,
        /// Acceleration setpoints.
        acceleration: bool,
        /// Attitude setpoints.
        attitude: bool,
        /// Body-rate setpoints.
        body_rate: bool,
        /// Thrust and torque setpoints.
        thrust_and_torque: bool,
        /// Direct actuator (motor) setpoints: the driver's mode.
        direct_actuator: bool,
    }
}

impl OffboardControlMode {
    /// The heartbeat of direct actuator control at `timestamp` (µs).
    pub fn direct_actuator(timestamp: u64) -> Self {
        Self {
            timestamp,
            direct_actuator: true,
            ..Self::default()
        }
    }
}

px4_message! {
    /// `px4_msgs/msg/VehicleCommand` (MESSAGE_VERSION 0; identical in v1.15–main).
    VehicleCommand = "px4_msgs::msg::dds_::VehicleCommand_" {
        /// Publication time (µs, PX4's clock).
        timestamp: u64,
        /// Parameter 1 (command-specific).
        param1: f32,
        /// Parameter 2.
        param2: f32,
        /// Parameter 3.
        param3: f32,
        /// Parameter 4.
        param4: f32,
        /// Parameter 5 (latitude for position commands).
        param5: f64,
        /// Parameter 6 (longitude for position commands).
        param6: f64,
        /// Parameter 7 (altitude for position commands).
        param7: f32,
        /// MAVLink command id (`VEHICLE_CMD_*`).
        command: u32,
        /// System that should execute the command.
        target_system: u8,
        /// Component that should execute the command (0 for all).
        target_component: u8,
        /// System sending the command.
        source_system: u8,
        /// Component sending the command.
        source_component: u16,
        /// 0: first transmission; 1–255: confirmations.
        confirmation: u8,
        /// True: from outside PX4 (the companion computer).
        from_external: bool,
    }
}

impl VehicleCommand {
    /// `VEHICLE_CMD_DO_SET_MODE`.
    pub const DO_SET_MODE: u32 = 176;
    /// `VEHICLE_CMD_COMPONENT_ARM_DISARM`.
    pub const COMPONENT_ARM_DISARM: u32 = 400;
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
    /// `ARMING_STATE_DISARMED`.
    pub const ARMING_STATE_DISARMED: u8 = 1;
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
                    let v = r.read(name)?;
                    match name {
                        "arming_state" => m.arming_state = v,
                        "nav_state" => m.nav_state = v,
                        _ => {}
                    }
                }
                Field::Bool(name) => {
                    let v = r.read(name)?;
                    match name {
                        "failsafe" => m.failsafe = v,
                        "pre_flight_checks_pass" => m.pre_flight_checks_pass = v,
                        _ => {}
                    }
                }
                Field::U16(name) => {
                    r.read::<u16>(name)?;
                }
                Field::U32(name) => {
                    r.read::<u32>(name)?;
                }
                Field::U64(name) => {
                    let v = r.read(name)?;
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
                Field::U8("arming_state") => w.write(&self.arming_state),
                Field::U8("nav_state") => w.write(&self.nav_state),
                Field::U8(_) => w.write(&0u8),
                Field::Bool("failsafe") => w.write(&self.failsafe),
                Field::Bool("pre_flight_checks_pass") => w.write(&self.pre_flight_checks_pass),
                Field::Bool(_) => w.write(&false),
                Field::U16(_) => w.write(&0u16),
                Field::U32(_) => w.write(&0u32),
                Field::U64("timestamp") => w.write(&self.timestamp),
                Field::U64(_) => w.write(&0u64),
            }
        }
        w.into_bytes()
    }
}
