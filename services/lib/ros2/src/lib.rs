//! ROS 2's side of the `rollo-ros2` bridge, as ROS 2 defines it and apart
//! from any DDS implementation (the process wires it to `rollo-dds`):
//!
//! - [`msgs`]: the standard messages (`nav_msgs`, `geometry_msgs`,
//!   `sensor_msgs`, `tf2_msgs`, `std_msgs`, `diagnostic_msgs`) field for
//!   field, XCDR1 ([`rollo_cdr`]), with their DDS type names;
//! - [`names`]: ROS topic names on DDS (`rt/…`) and rclcpp's QoS profiles;
//! - [`time`]: CLOCK_MONOTONIC ↔ ROS time, in one place;
//! - [`config`]: the deployment's `[ros2]`;
//! - [`convert`]: the set's estimate, IMU samples, rotor commands,
//!   diagnostics and reference as ROS messages;
//! - [`inbound`]: ROS pose fixes and timed paths as the set's, checked.
//!
//! ```
//! use rollo_ros2_msgs::msgs::{Odometry, RosMessage};
//! assert_eq!(Odometry::DDS_TYPE, "nav_msgs::msg::dds_::Odometry_");
//! ```

pub mod config;
pub mod convert;
pub mod inbound;
pub mod msgs;
pub mod names;
pub mod time;

pub use config::Ros2Config;
