//! The samples of `golden.txt` as ours builds them, with the same values
//! as `tests/ros2/make_golden.py`'s (shared by this crate's golden test and
//! the system test that has rosbags read ours).

use rollo_ros2_msgs::msgs::*;

/// The samples of `golden.txt`, as ours builds them: the same values as
/// `make_golden.py`'s.
pub fn samples() -> Vec<(&'static str, Vec<u8>)> {
    let ramp = |n: usize, s: f64| (0..n).map(|k| k as f64 * s).collect::<Vec<_>>();
    let arr36 = |s: f64| <[f64; 36]>::try_from(ramp(36, s)).unwrap();
    let arr9 = |s: f64| <[f64; 9]>::try_from(ramp(9, s)).unwrap();
    let header = |sec: i32, nanosec: u32, frame: &str| Header {
        stamp: Time { sec, nanosec },
        frame_id: frame.into(),
    };
    let point = |x, y, z| Point { x, y, z };
    let vector = |x, y, z| Vector3 { x, y, z };
    let quat = |x, y, z, w| Quaternion { x, y, z, w };
    let pose = |p: [f64; 3], q: [f64; 4]| Pose {
        position: point(p[0], p[1], p[2]),
        orientation: quat(q[0], q[1], q[2], q[3]),
    };
    let transform = |sec, child: &str, t: [f64; 3], q: [f64; 4]| TransformStamped {
        header: header(sec, 250_000_000, "odom"),
        child_frame_id: child.into(),
        transform: Transform {
            translation: vector(t[0], t[1], t[2]),
            rotation: quat(q[0], q[1], q[2], q[3]),
        },
    };
    let kv = |k: &str, v: &str| KeyValue {
        key: k.into(),
        value: v.into(),
    };
    let mut orientation_covariance = [0.0; 9];
    orientation_covariance[0] = -1.0;
    vec![
        (
            "point_stamped",
            PointStamped {
                header: header(1_700_000_000, 5, "odom"),
                point: point(1.5, -2.25, 0.125),
            }
            .encode(),
        ),
        (
            "odometry",
            Odometry {
                header: header(1_700_000_001, 500_000_000, "odom"),
                child_frame_id: "base_link".into(),
                pose: PoseWithCovariance {
                    pose: pose([1.0, 2.0, 0.5], [0.0, 0.0, 0.5, 0.875]),
                    covariance: arr36(0.25),
                },
                twist: TwistWithCovariance {
                    twist: Twist {
                        linear: vector(-1.0, 0.0, 0.0),
                        angular: vector(0.0, -2.0, 0.0),
                    },
                    covariance: arr36(-0.5),
                },
            }
            .encode(),
        ),
        (
            "tf_message",
            TFMessage {
                transforms: vec![
                    transform(7, "base_link", [1.0, 2.0, 0.5], [0.0, 0.0, 0.0, 1.0]),
                    transform(8, "rotor_0", [0.25, 0.0, 0.0], [0.5, 0.5, 0.5, 0.5]),
                ],
            }
            .encode(),
        ),
        (
            "imu",
            Imu {
                header: header(3, 4, "base_link"),
                orientation: quat(0.0, 0.0, 0.0, 1.0),
                orientation_covariance,
                angular_velocity: vector(0.125, -0.25, 1.5),
                angular_velocity_covariance: arr9(0.5),
                linear_acceleration: vector(0.5, -0.75, 9.8125),
                linear_acceleration_covariance: arr9(2.0),
            }
            .encode(),
        ),
        (
            "float64_multi_array",
            Float64MultiArray {
                layout: MultiArrayLayout {
                    dim: vec![MultiArrayDimension {
                        label: "thrust_0_N,flags".into(),
                        size: 2,
                        stride: 2,
                    }],
                    data_offset: 0,
                },
                data: vec![1.5, 8.0],
            }
            .encode(),
        ),
        (
            "diagnostic_array",
            DiagnosticArray {
                header: header(9, 10, ""),
                status: vec![
                    DiagnosticStatus {
                        level: level::OK,
                        name: "rollo/controller".into(),
                        message: "ok".into(),
                        hardware_id: "rollo".into(),
                        values: vec![kv("handled", "1000"), kv("p99_us", "12.5")],
                    },
                    DiagnosticStatus {
                        level: level::WARN,
                        name: "rollo/estimator".into(),
                        message: "growing: stale".into(),
                        hardware_id: "rollo".into(),
                        values: vec![],
                    },
                ],
            }
            .encode(),
        ),
        (
            "pose_with_covariance_stamped",
            PoseWithCovarianceStamped {
                header: header(11, 12, "odom"),
                pose: PoseWithCovariance {
                    pose: pose([0.5, 0.25, 0.5], [0.0, 0.0, 0.0, 1.0]),
                    covariance: arr36(0.125),
                },
            }
            .encode(),
        ),
        (
            "path",
            Path {
                header: header(13, 0, "odom"),
                poses: vec![
                    PoseStamped {
                        header: header(13, 0, "odom"),
                        pose: pose([0.0, 0.0, 0.5], [0.0, 0.0, 0.0, 1.0]),
                    },
                    PoseStamped {
                        header: header(14, 500_000_000, "odom"),
                        pose: pose([1.0, 0.5, 0.5], [0.0, 0.0, 0.0, 1.0]),
                    },
                ],
            }
            .encode(),
        ),
    ]
}
