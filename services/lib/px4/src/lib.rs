//! PX4's side of the `rollo-px4` driver, as PX4 defines it and apart from
//! any DDS implementation (the process wires it to one):
//!
//! - [`msgs`]: `px4_msgs` types field for field, XCDR1 little-endian ([`cdr`]);
//! - [`release`]: topic names (namespace, message versions), type names,
//!   `VehicleStatus`'s layout per release, and PX4's QoS;
//! - [`frames`]: FRD/NED to rollo's body and inertial frames, in one place;
//! - [`clock`]: PX4's clock to `CLOCK_MONOTONIC`;
//! - [`inbound`]: `sensor_combined` → `ImuSample`, `vehicle_odometry` →
//!   `PositionFix`, checked, refused with a reason;
//! - [`thrust`] and [`outbound`]: thrust curves, the motor table, the output
//!   gate (disarmed on every fault), the heartbeat and the operator's commands;
//! - [`config`]: the deployment's `[px4]`.
//!
//! ```
//! use rollo_px4::release::{Release, Topic};
//! assert_eq!(
//!     Release::V1_16.topic_name(Some("uav_1"), Topic::VehicleStatus),
//!     "rt/uav_1/fmu/out/vehicle_status_v1"
//! );
//! ```

/// XCDR1, shared with the ROS 2 bridge's messages.
pub use rollo_cdr as cdr;
pub mod clock;
pub mod config;
pub mod frames;
pub mod inbound;
pub mod msgs;
pub mod outbound;
pub mod release;
pub mod thrust;

pub use config::Px4Config;
