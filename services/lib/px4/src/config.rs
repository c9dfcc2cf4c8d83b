//! The deployment's `[px4]` section: which PX4, where, and how its motors
//! turn thrust into commands. Unknown keys are refused by the deployment's
//! parser; [`Px4Config::validate`] names the key of a bad value.

use std::net::IpAddr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::release::Release;
use crate::thrust::ThrustCurve;

/// A bad value in `[px4]`, with its key.
#[derive(Debug, Clone, PartialEq, Error)]
#[error("key `px4.{key}`: {message}")]
pub struct ConfigError {
    /// The key under `px4.`.
    pub key: &'static str,
    /// What is wrong with its value.
    pub message: String,
}

fn bad(key: &'static str, message: impl Into<String>) -> ConfigError {
    ConfigError {
        key,
        message: message.into(),
    }
}

/// `[px4]`: the PX4 flight controller behind the uXRCE-DDS agent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Px4Config {
    /// PX4's release: picks topic names and `VehicleStatus`'s layout.
    #[serde(default = "default_release")]
    pub release: Release,
    /// The DDS domain (PX4's `UXRCE_DDS_DOM_ID`, ROS_DOMAIN_ID).
    #[serde(default)]
    pub domain_id: u16,
    /// PX4's topic namespace (`uxrce_dds_client start -n NS`, or `uav_N`
    /// from `UXRCE_DDS_NS_IDX`); absent: none.
    #[serde(default)]
    pub namespace: Option<String>,
    /// Addresses of this computer's interfaces DDS may use (multicast,
    /// advertised locators); empty: all of them.
    #[serde(default)]
    pub interface_addresses: Vec<IpAddr>,
    /// PX4's motor number (1–12, `Motor 1` = `control[0]`) of MODEL.md's
    /// rotor i, i = 0…5.
    #[serde(default = "default_motors")]
    pub motors: [u8; 6],
    /// The motors' thrust curves: one for all, or one per rotor (MODEL.md's order).
    pub thrust_curves: Vec<ThrustCurve>,
    /// The link's minimum latency, PX4's sample to the agent's DDS write
    /// (µs): a frame's time on the wire (~0.6 ms for sensor_combined at
    /// 921 600 baud, ~0.05 ms over Ethernet).
    #[serde(default = "default_link_latency_us")]
    pub link_latency_us: u64,
    /// How far back the clock map looks for the link's fastest sample (s):
    /// longer is steadier, shorter follows a drifting PX4 clock closer
    /// (20 ppm over 10 s is 0.2 ms early). See `rollo_px4::clock`.
    #[serde(default = "default_clock_window_s")]
    pub clock_window_s: f64,
    /// How fast the sample times' offset may rise (µs per s of PX4's time,
    /// ppm): above any crystal's drift, and small enough that an IMU
    /// interval stays PX4's (100 ppm is 0.4 µs of a 4 ms interval).
    #[serde(default = "default_clock_slew_ppm")]
    pub clock_slew_ppm: f64,
    /// With no sample from PX4 for this many periods, the motors are
    /// disarmed (NaN) and the heartbeat stops.
    #[serde(default = "default_silence_periods")]
    pub silence_periods: u64,
    /// With no rotor command for this many periods, likewise.
    #[serde(default = "default_command_timeout_periods")]
    pub command_timeout_periods: u64,
    /// The offboard heartbeat's rate (Hz; PX4 wants at least 2, asks 10+).
    #[serde(default = "default_heartbeat_hz")]
    pub heartbeat_hz: f64,
    /// How long the driver waits at its start for PX4's endpoints to be
    /// discovered (s): it is ready only when PX4's `sensor_combined` writer
    /// and `actuator_motors` reader are matched, and fails after this.
    /// Below the launcher's 20 s for READY.
    #[serde(default = "default_discover_within_s")]
    pub discover_within_s: f64,
    /// PX4's `MAV_SYS_ID`, the target of the vehicle commands.
    #[serde(default = "one")]
    pub target_system: u8,
    /// PX4's component (1: the autopilot).
    #[serde(default = "one")]
    pub target_component: u8,
    /// This computer's system id in the commands it sends.
    #[serde(default = "one")]
    pub source_system: u8,
    /// This computer's component id in the commands it sends.
    #[serde(default = "one_u16")]
    pub source_component: u16,
    /// Where PX4's local origin (EKF origin) is in rollo's inertial frame (m, ENU).
    #[serde(default)]
    pub inertial_origin: [f64; 3],
    /// The flight controller's position from the sphere's centre (m, body FLU).
    #[serde(default)]
    pub fc_offset_m: [f64; 3],
    /// Gyro samples beyond this are refused (rad/s; 2000 °/s is 34.9).
    #[serde(default = "default_gyro_max")]
    pub gyro_max_rad_s: f64,
    /// Accelerometer samples beyond this are refused (m/s²; 16 g is 156.9).
    #[serde(default = "default_accel_max")]
    pub accel_max_m_s2: f64,
    /// Odometry of lower `quality` is refused (0: all; PX4's own EKF leaves it unused).
    #[serde(default)]
    pub min_odometry_quality: i8,
    /// Odometry older than this at arrival is refused (ms).
    #[serde(default = "default_max_fix_age_ms")]
    pub max_fix_age_ms: u64,
}

fn default_release() -> Release {
    Release::V1_16
}
fn default_motors() -> [u8; 6] {
    [1, 2, 3, 4, 5, 6]
}
fn default_link_latency_us() -> u64 {
    600
}
fn default_clock_window_s() -> f64 {
    10.0
}
fn default_clock_slew_ppm() -> f64 {
    100.0
}
fn default_silence_periods() -> u64 {
    3
}
fn default_command_timeout_periods() -> u64 {
    5
}
fn default_heartbeat_hz() -> f64 {
    20.0
}
fn default_discover_within_s() -> f64 {
    10.0
}
fn one() -> u8 {
    1
}
fn one_u16() -> u16 {
    1
}
fn default_gyro_max() -> f64 {
    34.9
}
fn default_accel_max() -> f64 {
    156.9
}
fn default_max_fix_age_ms() -> u64 {
    200
}

impl Px4Config {
    /// Checks every value; the error names the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if let Some(ns) = &self.namespace
            && (ns.is_empty()
                || !ns.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
                || ns.starts_with(|c: char| c.is_ascii_digit()))
        {
            return Err(bad(
                "namespace",
                format!(
                    "`{ns}` must be letters, digits and _ (not first a digit), as a ROS 2 name token"
                ),
            ));
        }
        if self.domain_id > 232 {
            return Err(bad(
                "domain_id",
                format!("{} is beyond DDS's port mapping (0–232)", self.domain_id),
            ));
        }
        let mut seen = [false; 13];
        for m in self.motors {
            if !(1..=12).contains(&m) {
                return Err(bad("motors", format!("motor {m} is outside 1–12")));
            }
            if std::mem::replace(&mut seen[usize::from(m)], true) {
                return Err(bad("motors", format!("motor {m} is given twice")));
            }
        }
        if self.thrust_curves.len() != 1 && self.thrust_curves.len() != 6 {
            return Err(bad(
                "thrust_curves",
                format!(
                    "{} curves: give one for all motors or six",
                    self.thrust_curves.len()
                ),
            ));
        }
        for c in &self.thrust_curves {
            c.validate()
                .map_err(|e| bad("thrust_curves", e.to_string()))?;
        }
        if !(self.clock_window_s.is_finite() && (0.1..=600.0).contains(&self.clock_window_s)) {
            return Err(bad(
                "clock_window_s",
                format!("{} s is outside 0.1–600", self.clock_window_s),
            ));
        }
        if !(self.clock_slew_ppm.is_finite() && (1.0..=10_000.0).contains(&self.clock_slew_ppm)) {
            return Err(bad(
                "clock_slew_ppm",
                format!(
                    "{} ppm is outside 1–10000 (a crystal drifts tens)",
                    self.clock_slew_ppm
                ),
            ));
        }
        if self.silence_periods == 0 {
            return Err(bad("silence_periods", "must be at least 1"));
        }
        if self.command_timeout_periods == 0 {
            return Err(bad("command_timeout_periods", "must be at least 1"));
        }
        if !(self.heartbeat_hz.is_finite() && (2.0..=1000.0).contains(&self.heartbeat_hz)) {
            return Err(bad(
                "heartbeat_hz",
                format!(
                    "{} Hz is outside 2–1000 (PX4 asks at least 2)",
                    self.heartbeat_hz
                ),
            ));
        }
        if !(self.discover_within_s.is_finite() && (0.1..=19.0).contains(&self.discover_within_s)) {
            return Err(bad(
                "discover_within_s",
                format!(
                    "{} s is outside 0.1–19 (the launcher waits 20 s for READY)",
                    self.discover_within_s
                ),
            ));
        }
        for (key, v) in [
            ("inertial_origin", &self.inertial_origin),
            ("fc_offset_m", &self.fc_offset_m),
        ] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(bad(key, format!("{v:?} is not a finite point (m)")));
            }
        }
        for (key, v) in [
            ("gyro_max_rad_s", self.gyro_max_rad_s),
            ("accel_max_m_s2", self.accel_max_m_s2),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(key, format!("{v} must be positive and finite")));
            }
        }
        if self.max_fix_age_ms == 0 {
            return Err(bad("max_fix_age_ms", "must be at least 1"));
        }
        Ok(())
    }

    /// The thrust curve of MODEL.md's rotor `i`.
    pub fn curve(&self, i: usize) -> &ThrustCurve {
        if self.thrust_curves.len() == 1 {
            &self.thrust_curves[0]
        } else {
            &self.thrust_curves[i]
        }
    }

    /// Checks that every motor can give the rotors' upper thrust bound (N).
    pub fn check_thrust_range(&self, thrust_max: f64) -> Result<(), ConfigError> {
        for i in 0..6 {
            let m = self.curve(i).max_thrust();
            if m + 1e-9 < thrust_max {
                return Err(bad(
                    "thrust_curves",
                    format!(
                        "rotor {i}'s curve gives at most {m} N, below the rotors' thrust_max {thrust_max} N"
                    ),
                ));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Px4Config {
        toml::from_str(text).unwrap()
    }

    #[test]
    fn a_minimal_section_takes_pxs_defaults() {
        let c = parse("thrust_curves = [{ kind = \"quadratic\", a = 4.5, b = 1.5 }]\n");
        c.validate().unwrap();
        assert_eq!(c.release, Release::V1_16);
        assert_eq!(c.motors, [1, 2, 3, 4, 5, 6]);
        assert_eq!(c.curve(5).max_thrust(), 6.0);
        c.check_thrust_range(6.0).unwrap();
        assert_eq!(c.check_thrust_range(7.0).unwrap_err().key, "thrust_curves");
    }

    #[test]
    fn bad_values_name_their_key() {
        let base = "thrust_curves = [{ kind = \"quadratic\", a = 4.5, b = 1.5 }]\n";
        for (extra, key) in [
            ("motors = [1, 2, 3, 4, 5, 5]\n", "motors"),
            ("motors = [0, 2, 3, 4, 5, 6]\n", "motors"),
            ("namespace = \"uav 1\"\n", "namespace"),
            ("heartbeat_hz = 1.0\n", "heartbeat_hz"),
            ("discover_within_s = 30.0\n", "discover_within_s"),
            ("silence_periods = 0\n", "silence_periods"),
            ("clock_window_s = 0.0\n", "clock_window_s"),
            ("clock_slew_ppm = nan\n", "clock_slew_ppm"),
            ("domain_id = 300\n", "domain_id"),
        ] {
            let c = parse(&format!("{base}{extra}"));
            assert_eq!(c.validate().unwrap_err().key, key, "{extra}");
        }
        let two = parse(
            "thrust_curves = [{ kind = \"quadratic\", a = 4.5, b = 1.5 }, { kind = \"quadratic\", a = 4.5, b = 1.5 }]\n",
        );
        assert_eq!(two.validate().unwrap_err().key, "thrust_curves");
        assert!(toml::from_str::<Px4Config>("release = \"1.16\"\n").is_err());
        assert!(toml::from_str::<Px4Config>(&format!("{base}relase = \"1.16\"\n")).is_err());
    }
}
