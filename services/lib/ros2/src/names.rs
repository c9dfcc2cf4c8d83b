//! ROS 2's names and QoS on DDS: a ROS topic `/a/b` is the DDS topic
//! `rt/a/b`, its type `<pkg>::msg::dds_::<Type>_`
//! ([`crate::msgs::RosMessage::DDS_TYPE`]), and its QoS one of rclcpp's
//! profiles.

/// A QoS as ROS 2's profiles set it (history keep-last).
pub use rollo_cdr::Qos;

/// `rmw_qos_profile_default`: reliable, volatile, keep last 10.
pub const DEFAULT: Qos = Qos {
    reliable: true,
    transient_local: false,
    depth: 10,
};

/// `rmw_qos_profile_sensor_data`: best effort, volatile, keep last 5 (for
/// high-rate streams).
pub const SENSOR_DATA: Qos = Qos {
    reliable: false,
    transient_local: false,
    depth: 5,
};

/// tf2_ros's `DynamicBroadcasterQoS` (`/tf`): reliable, volatile, keep last 100.
pub const TF: Qos = Qos {
    reliable: true,
    transient_local: false,
    depth: 100,
};

/// Reliable, transient-local, keep last 1: the newest sample for a late
/// listener too (a map server's, a planner's path).
pub const LATCHED: Qos = Qos {
    reliable: true,
    transient_local: true,
    depth: 1,
};

/// tf2_ros's `StaticBroadcasterQoS` (`/tf_static`): [`LATCHED`], so a late
/// listener gets the static frames.
pub const TF_STATIC: Qos = LATCHED;

/// Why a name is not a ROS 2 topic name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "`{0}` is not an absolute ROS 2 topic name (`/` then tokens of letters, digits and `_`, separated by `/`, none starting with a digit)"
)]
pub struct BadName(pub String);

/// The DDS topic of ROS 2 topic `name` (absolute, as `ros2 topic list`
/// prints it): `rt` before it.
///
/// ```
/// assert_eq!(rollo_ros2_msgs::names::dds_topic("/rollo/odom").unwrap(), "rt/rollo/odom");
/// assert!(rollo_ros2_msgs::names::dds_topic("rollo/odom").is_err());
/// ```
pub fn dds_topic(name: &str) -> Result<String, BadName> {
    let bad = || BadName(name.to_string());
    let rest = name.strip_prefix('/').ok_or_else(bad)?;
    for token in rest.split('/') {
        let ok = !token.is_empty()
            && !token.starts_with(|c: char| c.is_ascii_digit())
            && token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !token.contains("__");
        if !ok {
            return Err(bad());
        }
    }
    Ok(format!("rt{name}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_absolute_well_formed_names_are_topics() {
        assert_eq!(dds_topic("/tf").unwrap(), "rt/tf");
        for bad in [
            "",
            "/",
            "tf",
            "/rollo//odom",
            "/rollo/1odom",
            "/rollo/od-om",
            "/a__b",
            "/odom/",
        ] {
            assert!(dds_topic(bad).is_err(), "{bad}");
        }
    }
}
