//! The PX4 driver's own flow: an operator's request (`rollo px4 arm`,
//! `offboard`, `disarm`) to the driver, and the driver's status back.
//! Nothing else in the set may ask PX4 to arm.

use iceoryx2::prelude::ZeroCopySend;

use crate::Header;

/// The topics of the PX4 driver.
pub mod topics {
    /// [`super::Px4Request`], on demand, `rollo px4 …` → driver; with an
    /// event of the same name that wakes the driver.
    pub const REQUEST: &str = "driver/px4/request";
    /// [`super::Px4Status`], driver → observers and `rollo px4 …`: on every
    /// `vehicle_status` from PX4, every request handled and every change of
    /// the output; with an event of the same name.
    pub const STATUS: &str = "driver/px4/status";
}

/// Operator requests of a [`Px4Request`].
pub mod px4_request {
    /// Arm (`VehicleCommand` 400, param1 1).
    pub const ARM: u32 = 1;
    /// Offboard mode (`VehicleCommand` 176, param1 1, param2 6).
    pub const OFFBOARD: u32 = 2;
    /// Disarm (`VehicleCommand` 400, param1 0).
    pub const DISARM: u32 = 3;
}

crate::message! {
    /// An operator's request to the PX4 driver.
    #[type_name("rollo.Px4Request.v1")]
    pub struct Px4Request {
        /// Common header.
        pub header: Header,
        /// [`px4_request`] code.
        pub request: u32,
        /// The sender's number for it (count), echoed in [`Px4Status::last_request_id`].
        pub request_id: u32,
    }
}

crate::message! {
    /// The PX4 driver's view of PX4 and of its own output.
    #[type_name("rollo.Px4Status.v1")]
    pub struct Px4Status {
        /// Common header.
        pub header: Header,
        /// PX4's `arming_state` (1 disarmed, 2 armed; 0 not heard yet).
        pub arming_state: u32,
        /// PX4's `nav_state` (14 offboard).
        pub nav_state: u32,
        /// 1 while PX4 reports a failsafe.
        pub failsafe: u32,
        /// 1 while the offboard heartbeat streams.
        pub heartbeat: u32,
        /// 1 while the motors are driven; 0 while disarmed (NaN).
        pub driving: u32,
        /// Why disarmed (0 driven, 1 no command yet, 2 stopped, 3 PX4
        /// silent, 4 command timeout, 5 safe output, 6 bad command).
        pub disarmed_reason: u32,
        /// The last request handled ([`px4_request`] code; 0 none).
        pub last_request: u32,
        /// Its `request_id`.
        pub last_request_id: u32,
        /// IMU samples taken from PX4 (count).
        pub imu_samples: u64,
        /// Samples from PX4 refused (count, every topic and reason).
        pub refused: u64,
        /// The measured IMU rate over the last second (Hz).
        pub imu_rate_hz: f64,
    }
}
