//! What changes with PX4's release: topic names (message versioning adds
//! `_v<N>` from v1.16 to a topic whose message has `MESSAGE_VERSION` > 0)
//! and the layout of `VehicleStatus`. Read off `px4_msgs` branches
//! `release/1.15` … `release/1.18` and `main` (`msg/*.msg`) and PX4's
//! `src/modules/uxrce_dds_client` (`dds_topics.yaml`, `utilities.hpp`).

use serde::{Deserialize, Serialize};

use crate::msgs::Field::{self, Bool, U8, U16, U32, U64};

/// A PX4 release whose messages the driver speaks (deployment key `px4.release`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Release {
    /// v1.15: no message versioning.
    #[serde(rename = "1.15")]
    V1_15,
    /// v1.16: `vehicle_status_v1`.
    #[serde(rename = "1.16")]
    V1_16,
    /// v1.17: `vehicle_status_v1`.
    #[serde(rename = "1.17")]
    V1_17,
    /// v1.18: `vehicle_status_v4`.
    #[serde(rename = "1.18")]
    V1_18,
    /// `main` as of `px4_msgs` main in 2026 (as v1.18 for these topics).
    #[serde(rename = "main")]
    Main,
}

/// Which way a topic goes, as PX4 names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Published by PX4 (`fmu/out`).
    Out,
    /// Subscribed by PX4 (`fmu/in`).
    In,
}

/// One of the topics the driver uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// `fmu/out/sensor_combined` ([`crate::msgs::SensorCombined`]).
    SensorCombined,
    /// `fmu/out/vehicle_odometry` ([`crate::msgs::VehicleOdometry`]).
    VehicleOdometry,
    /// `fmu/out/vehicle_status[_vN]` ([`crate::msgs::VehicleStatus`]).
    VehicleStatus,
    /// `fmu/in/actuator_motors` ([`crate::msgs::ActuatorMotors`]).
    ActuatorMotors,
    /// `fmu/in/offboard_control_mode` ([`crate::msgs::OffboardControlMode`]).
    OffboardControlMode,
    /// `fmu/in/vehicle_command` ([`crate::msgs::VehicleCommand`]).
    VehicleCommand,
}

impl Topic {
    /// Every topic the driver uses.
    pub const ALL: [Topic; 6] = [
        Topic::SensorCombined,
        Topic::VehicleOdometry,
        Topic::VehicleStatus,
        Topic::ActuatorMotors,
        Topic::OffboardControlMode,
        Topic::VehicleCommand,
    ];

    /// The uORB topic name.
    pub fn base(self) -> &'static str {
        match self {
            Topic::SensorCombined => "sensor_combined",
            Topic::VehicleOdometry => "vehicle_odometry",
            Topic::VehicleStatus => "vehicle_status",
            Topic::ActuatorMotors => "actuator_motors",
            Topic::OffboardControlMode => "offboard_control_mode",
            Topic::VehicleCommand => "vehicle_command",
        }
    }

    /// PX4's direction.
    pub fn direction(self) -> Direction {
        match self {
            Topic::SensorCombined | Topic::VehicleOdometry | Topic::VehicleStatus => Direction::Out,
            _ => Direction::In,
        }
    }

    /// The DDS type name.
    pub fn type_name(self) -> &'static str {
        use crate::msgs::*;
        match self {
            Topic::SensorCombined => SensorCombined::TYPE,
            Topic::VehicleOdometry => VehicleOdometry::TYPE,
            Topic::VehicleStatus => VehicleStatus::TYPE,
            Topic::ActuatorMotors => ActuatorMotors::TYPE,
            Topic::OffboardControlMode => OffboardControlMode::TYPE,
            Topic::VehicleCommand => VehicleCommand::TYPE,
        }
    }
}

impl Release {
    /// `MESSAGE_VERSION` of `topic`'s message in this release (0: none).
    pub fn message_version(self, topic: Topic) -> u32 {
        match (self, topic) {
            (Release::V1_15, _) => 0,
            (Release::V1_16 | Release::V1_17, Topic::VehicleStatus) => 1,
            (Release::V1_18 | Release::Main, Topic::VehicleStatus) => 4,
            _ => 0,
        }
    }

    /// The DDS topic name: `rt/[<namespace>/]fmu/{in,out}/<name>[_v<N>]`,
    /// as PX4's `generate_topic_name` makes it.
    pub fn topic_name(self, namespace: Option<&str>, topic: Topic) -> String {
        let dir = match topic.direction() {
            Direction::Out => "out",
            Direction::In => "in",
        };
        let version = match self.message_version(topic) {
            0 => String::new(),
            v => format!("_v{v}"),
        };
        match namespace {
            Some(ns) => format!("rt/{ns}/fmu/{dir}/{}{version}", topic.base()),
            None => format!("rt/fmu/{dir}/{}{version}", topic.base()),
        }
    }

    /// The fields of `VehicleStatus` in this release, in order.
    pub fn vehicle_status_layout(self) -> &'static [Field] {
        match self {
            Release::V1_15 => &STATUS_1_15,
            Release::V1_16 | Release::V1_17 => &STATUS_1_16,
            Release::V1_18 | Release::Main => &STATUS_1_18,
        }
    }
}

/// The first fields, the same in every release.
const HEAD: &[Field] = &[
    U64("timestamp"),
    U64("armed_time"),
    U64("takeoff_time"),
    U8("arming_state"),
    U8("latest_arming_reason"),
    U8("latest_disarming_reason"),
    U64("nav_state_timestamp"),
    U8("nav_state_user_intention"),
    U8("nav_state"),
];

/// The mode fields of v1.15–v1.17.
const MODES_1_15: &[Field] = &[
    U8("executor_in_charge"),
    U32("valid_nav_states_mask"),
    U32("can_set_nav_states_mask"),
    U16("failure_detector_status"),
];

/// The mode fields of v1.18 and main (`failure_detector_status` gone).
const MODES_1_18: &[Field] = &[
    U8("executor_in_charge"),
    U8("nav_state_display"),
    Bool("accepts_offboard_setpoints"),
    U32("valid_nav_states_mask"),
    U32("can_set_nav_states_mask"),
];

/// From `hil_state` to `parachute_system_healthy`, the same in every release.
const BODY: &[Field] = &[
    U8("hil_state"),
    U8("vehicle_type"),
    Bool("failsafe"),
    Bool("failsafe_and_user_took_over"),
    U8("failsafe_defer_state"),
    Bool("gcs_connection_lost"),
    U8("gcs_connection_lost_counter"),
    Bool("high_latency_data_link_lost"),
    Bool("is_vtol"),
    Bool("is_vtol_tailsitter"),
    Bool("in_transition_mode"),
    Bool("in_transition_to_fw"),
    U8("system_type"),
    U8("system_id"),
    U8("component_id"),
    Bool("safety_button_available"),
    Bool("safety_off"),
    Bool("power_input_valid"),
    Bool("usb_connected"),
    Bool("open_drone_id_system_present"),
    Bool("open_drone_id_system_healthy"),
    Bool("parachute_system_present"),
    Bool("parachute_system_healthy"),
];

/// The last fields, the same in every release.
const TAIL: &[Field] = &[
    Bool("rc_calibration_in_progress"),
    Bool("calibration_enabled"),
    Bool("pre_flight_checks_pass"),
];

/// The parts of a layout, in order, as one array of `N` fields.
const fn layout<const N: usize>(parts: [&[Field]; 5]) -> [Field; N] {
    let mut out = [U8(""); N];
    let (mut i, mut p) = (0, 0);
    while p < parts.len() {
        let mut k = 0;
        while k < parts[p].len() {
            out[i] = parts[p][k];
            i += 1;
            k += 1;
        }
        p += 1;
    }
    assert!(i == N, "a layout's parts must fill it exactly");
    out
}

const STATUS_1_15: [Field; 41] = layout([
    HEAD,
    MODES_1_15,
    BODY,
    &[
        Bool("avoidance_system_required"),
        Bool("avoidance_system_valid"),
    ],
    TAIL,
]);

const STATUS_1_16: [Field; 39] = layout([HEAD, MODES_1_15, BODY, &[], TAIL]);

const STATUS_1_18: [Field; 41] = layout([
    HEAD,
    MODES_1_18,
    BODY,
    &[Bool("traffic_avoidance_system_present")],
    TAIL,
]);

/// A DDS QoS: PX4's uXRCE-DDS client creates its endpoints
/// (`utilities.hpp`) with its writers best-effort, transient-local, keep
/// last; its readers best-effort, volatile, keep last.
pub use rollo_cdr::Qos;

/// The QoS of the driver's reader of a topic PX4 writes: best-effort
/// matches PX4's best-effort writer; volatile asks no history of it; a
/// depth of 16 keeps every sample of a burst (each IMU sample wakes the
/// chain once).
pub const READ_PX4: Qos = Qos {
    reliable: false,
    transient_local: false,
    depth: 16,
};

/// The QoS of the driver's writer of a topic PX4 reads: best-effort and
/// volatile like PX4's reader (a transient-local writer would replay a
/// stale motor command to a late reader).
pub const WRITE_PX4: Qos = Qos {
    reliable: false,
    transient_local: false,
    depth: 1,
};

/// The QoS of PX4's own writers (for a stand-in of PX4 in tests).
pub const PX4_WRITER: Qos = Qos {
    reliable: false,
    transient_local: true,
    depth: 1,
};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn topic_names_follow_pxs_generate_topic_name_and_message_versions() {
        let r = Release::V1_16;
        assert_eq!(
            r.topic_name(None, Topic::SensorCombined),
            "rt/fmu/out/sensor_combined"
        );
        assert_eq!(
            r.topic_name(None, Topic::VehicleStatus),
            "rt/fmu/out/vehicle_status_v1"
        );
        assert_eq!(
            Release::V1_15.topic_name(None, Topic::VehicleStatus),
            "rt/fmu/out/vehicle_status"
        );
        assert_eq!(
            Release::Main.topic_name(Some("uav_1"), Topic::VehicleStatus),
            "rt/uav_1/fmu/out/vehicle_status_v4"
        );
        assert_eq!(
            r.topic_name(Some("uav_1"), Topic::ActuatorMotors),
            "rt/uav_1/fmu/in/actuator_motors"
        );
        for t in Topic::ALL {
            assert!(t.type_name().starts_with("px4_msgs::msg::dds_::"));
            assert!(t.type_name().ends_with('_'));
        }
    }

    #[test]
    fn vehicle_status_layouts_differ_where_the_msg_files_do() {
        let names = |r: Release| -> Vec<&str> {
            r.vehicle_status_layout()
                .iter()
                .map(|f| match *f {
                    U8(n) | Bool(n) | U16(n) | U32(n) | U64(n) => n,
                })
                .collect()
        };
        assert!(names(Release::V1_15).contains(&"avoidance_system_valid"));
        assert!(!names(Release::V1_16).contains(&"avoidance_system_valid"));
        assert!(names(Release::V1_18).contains(&"accepts_offboard_setpoints"));
        assert!(!names(Release::V1_18).contains(&"failure_detector_status"));
        for r in [Release::V1_15, Release::V1_16, Release::V1_18] {
            assert_eq!(names(r).last(), Some(&"pre_flight_checks_pass"));
            assert!(names(r).iter().all(|n| !n.is_empty()));
        }
    }
}
