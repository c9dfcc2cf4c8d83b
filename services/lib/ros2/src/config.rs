//! The deployment's `[ros2]` section: the bridge's domain, frames, topic
//! names and rates. Unknown keys are refused by the deployment's parser;
//! [`Ros2Config::validate`] names the key of a bad value.

use std::net::IpAddr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::names::dds_topic;

/// A bad value in `[ros2]`, with its key.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("key `ros2.{key}`: {message}")]
pub struct ConfigError {
    /// The key under `ros2.`.
    pub key: String,
    /// What is wrong with its value.
    pub message: String,
}

/// The bridge's ROS 2 topic names (absolute, as `ros2 topic list` shows them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Topics {
    /// `nav_msgs/Odometry`, from the estimate.
    pub odom: String,
    /// `sensor_msgs/Imu`, from the IMU samples.
    pub imu: String,
    /// `geometry_msgs/PointStamped`, the contact point.
    pub contact: String,
    /// `std_msgs/Float64MultiArray`, the rotor thrusts and flags.
    pub rotors: String,
    /// `diagnostic_msgs/DiagnosticArray`, each process's health.
    pub diagnostics: String,
    /// In: `geometry_msgs/PoseWithCovarianceStamped` pose fixes.
    pub fix: String,
    /// In: `nav_msgs/Path` of timed poses, the controller's next trajectory.
    pub path: String,
    /// `nav_msgs/Path`: the contact point's reference, each pose stamped
    /// when it is due (transient-local: a late listener gets it).
    pub reference: String,
}

impl Default for Ros2Topics {
    fn default() -> Self {
        Self {
            odom: "/rollo/odom".into(),
            imu: "/rollo/imu".into(),
            contact: "/rollo/contact".into(),
            rotors: "/rollo/rotors".into(),
            diagnostics: "/rollo/diagnostics".into(),
            fix: "/rollo/fix".into(),
            path: "/rollo/path".into(),
            reference: "/rollo/reference".into(),
        }
    }
}

/// `[ros2]`: the ROS 2 bridge (`rollo up --ros2`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Config {
    /// The DDS domain (`ROS_DOMAIN_ID`).
    pub domain_id: u16,
    /// Addresses of this computer's interfaces DDS may use; empty: all.
    pub interface_addresses: Vec<IpAddr>,
    /// The world frame (REP 105's `odom`).
    pub odom_frame: String,
    /// The shell's body frame at the sphere's centre.
    pub base_frame: String,
    /// Topic names.
    pub topics: Ros2Topics,
    /// Odometry, `/tf` and the contact point per second (Hz; the newest
    /// estimate each time).
    pub odom_rate_hz: f64,
    /// IMU samples per second (Hz).
    pub imu_rate_hz: f64,
    /// Rotor commands per second (Hz).
    pub rotors_rate_hz: f64,
    /// Publish the fixes of `topics.fix` into the set (off: the bridge only
    /// observes).
    pub fixes_in: bool,
    /// Take the paths of `topics.path` as the controller's next trajectory.
    pub paths_in: bool,
    /// The set's services to publish as they are, as `rollo_msgs` types
    /// (`interfaces/ros2/rollo_msgs/`), on `/rollo/raw/<topic>` (e.g.
    /// `state/estimate` on `/rollo/raw/state/estimate`); none by default.
    pub raw: Vec<String>,
    /// Raw messages per second and service (Hz).
    pub raw_rate_hz: f64,
}

impl Default for Ros2Config {
    fn default() -> Self {
        Self {
            domain_id: 0,
            interface_addresses: Vec::new(),
            odom_frame: "odom".into(),
            base_frame: "base_link".into(),
            topics: Ros2Topics::default(),
            odom_rate_hz: 50.0,
            imu_rate_hz: 100.0,
            rotors_rate_hz: 50.0,
            fixes_in: true,
            paths_in: true,
            raw: Vec::new(),
            raw_rate_hz: 50.0,
        }
    }
}

fn bad(key: &str, message: impl Into<String>) -> ConfigError {
    ConfigError {
        key: key.into(),
        message: message.into(),
    }
}

/// The most a rate may be: the observers look every 10 ms.
pub const MAX_RATE_HZ: f64 = 100.0;

impl Ros2Config {
    /// Checks every value; the error names its key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.domain_id > 232 {
            return Err(bad(
                "domain_id",
                format!("{} is above 232 (DDS's port formula)", self.domain_id),
            ));
        }
        for (key, frame) in [
            ("odom_frame", &self.odom_frame),
            ("base_frame", &self.base_frame),
        ] {
            let ok = !frame.is_empty()
                && !frame.starts_with('/')
                && frame
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '/');
            if !ok {
                return Err(bad(
                    key,
                    format!(
                        "`{frame}` is not a tf2 frame id (letters, digits, _, /; no leading /)"
                    ),
                ));
            }
        }
        if self.odom_frame == self.base_frame {
            return Err(bad(
                "base_frame",
                "the body frame must differ from the world frame",
            ));
        }
        let t = &self.topics;
        let names = [
            ("topics.odom", &t.odom),
            ("topics.imu", &t.imu),
            ("topics.contact", &t.contact),
            ("topics.rotors", &t.rotors),
            ("topics.diagnostics", &t.diagnostics),
            ("topics.fix", &t.fix),
            ("topics.path", &t.path),
            ("topics.reference", &t.reference),
        ];
        for (i, (key, name)) in names.iter().enumerate() {
            dds_topic(name).map_err(|e| bad(key, e.to_string()))?;
            if ["/tf", "/tf_static"].contains(&name.as_str()) {
                return Err(bad(key, format!("`{name}` is tf2's own topic")));
            }
            if let Some((other, _)) = names[..i].iter().find(|(_, n)| n == name) {
                return Err(bad(key, format!("`{name}` is also `ros2.{other}`")));
            }
        }
        for (key, r) in [
            ("odom_rate_hz", self.odom_rate_hz),
            ("imu_rate_hz", self.imu_rate_hz),
            ("rotors_rate_hz", self.rotors_rate_hz),
            ("raw_rate_hz", self.raw_rate_hz),
        ] {
            if !(r.is_finite() && r > 0.0 && r <= MAX_RATE_HZ) {
                return Err(bad(
                    key,
                    format!(
                        "{r} must be in (0, {MAX_RATE_HZ}] (the bridge looks every 10 ms and sends the newest sample)"
                    ),
                ));
            }
        }
        for t in &self.raw {
            if !rollo_interfaces::topic_types::OBSERVED.contains(&t.as_str()) {
                return Err(bad(
                    "raw",
                    format!(
                        "`{t}` is not a service of the set an observer takes (known: {})",
                        rollo_interfaces::topic_types::OBSERVED.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The ROS name of raw service `topic`: `/rollo/raw/<topic>`.
    pub fn raw_name(topic: &str) -> String {
        format!("/rollo/raw/{topic}")
    }

    /// The frame names.
    pub fn frames(&self) -> crate::convert::Frames {
        crate::convert::Frames {
            odom: self.odom_frame.clone(),
            base_link: self.base_frame.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_is_valid_and_bad_values_name_their_key() {
        Ros2Config::default().validate().unwrap();
        let key = |f: fn(&mut Ros2Config)| {
            let mut c = Ros2Config::default();
            f(&mut c);
            c.validate().unwrap_err().key
        };
        assert_eq!(key(|c| c.domain_id = 300), "domain_id");
        assert_eq!(key(|c| c.odom_frame = "/odom".into()), "odom_frame");
        assert_eq!(key(|c| c.base_frame = "odom".into()), "base_frame");
        assert_eq!(key(|c| c.topics.imu = "rollo/imu".into()), "topics.imu");
        assert_eq!(
            key(|c| c.topics.contact = "/rollo/odom".into()),
            "topics.contact"
        );
        assert_eq!(key(|c| c.topics.odom = "/tf".into()), "topics.odom");
        assert_eq!(key(|c| c.imu_rate_hz = 1000.0), "imu_rate_hz");
        assert_eq!(key(|c| c.odom_rate_hz = f64::NAN), "odom_rate_hz");
        assert_eq!(key(|c| c.raw = vec!["control/path".into()]), "raw");
    }
}
