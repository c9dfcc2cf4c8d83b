//! Golden bytes: every standard message as PyPI `rosbags` serializes it
//! (`tests/ros2/make_golden.py`, an encoder that is not ours) decodes to
//! the values it was given, and ours encodes the same bytes. The system
//! test `ros2_bytes` makes them again with rosbags and has rosbags read
//! ours.

use rollo_ros2_msgs::msgs::*;

mod samples;
use samples::samples;

fn golden(name: &str) -> Vec<u8> {
    let hex = include_str!("golden.txt")
        .lines()
        .find_map(|l| l.strip_prefix(name)?.strip_prefix(' '))
        .unwrap_or_else(|| panic!("no golden sample {name}"));
    let bytes: Vec<u8> = (0..hex.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&hex[i..i + 2], 16).unwrap())
        .collect();
    assert_eq!(bytes[..4], [0, 1, 0, 0], "{name}: XCDR1 little-endian");
    bytes[4..].to_vec()
}

/// Decodes rosbags' bytes as `T`, re-encodes them, and compares with ours.
fn same<T: RosMessage + std::fmt::Debug>(name: &str, ours: &[u8]) {
    let theirs = golden(name);
    // Ours writes no trailing padding; rosbags pads to 4 bytes.
    assert_eq!(ours, &theirs[..ours.len()], "{name}");
    assert!(theirs.len() - ours.len() < 4, "{name}");
    let m = T::decode(&theirs).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(m.encode(), ours, "{name}: decoded {m:?}");
}

#[test]
fn every_standard_message_is_the_bytes_rosbags_makes() {
    let s = samples();
    let ours = |n: &str| s.iter().find(|(k, _)| *k == n).unwrap().1.clone();
    same::<PointStamped>("point_stamped", &ours("point_stamped"));
    same::<Odometry>("odometry", &ours("odometry"));
    same::<TFMessage>("tf_message", &ours("tf_message"));
    same::<Imu>("imu", &ours("imu"));
    same::<Float64MultiArray>("float64_multi_array", &ours("float64_multi_array"));
    same::<DiagnosticArray>("diagnostic_array", &ours("diagnostic_array"));
    same::<PoseWithCovarianceStamped>(
        "pose_with_covariance_stamped",
        &ours("pose_with_covariance_stamped"),
    );
    same::<Path>("path", &ours("path"));
    assert_eq!(s.len(), 8);
}
