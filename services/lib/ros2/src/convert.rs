//! The set's messages as ROS 2's, in ROS's conventions (REP 103,
//! REP 105): ENU, metres, radians, `header.stamp` the sample's own time.
//!
//! **Frames.** rollo's inertial frame is right-handed with z up (MODEL.md),
//! and is `odom` as it stands: x east, y north, z up once the deployment
//! puts the set's x axis east. The body frame of the shell is `base_link`
//! at the sphere's centre. No axis is swapped, so a pose is the estimate's
//! own: position the centre r_P, orientation body → inertial with its
//! quaternion reordered from `[w, x, y, z]` to ROS's `x, y, z, w`.

use nalgebra::{Matrix3, Matrix6, UnitQuaternion, Vector3 as V3};
use rollo_interfaces::{Diagnostics, ImuSample, RotorCommand, StateEstimate};

use crate::msgs::{
    DiagnosticStatus, Float64MultiArray, Header, Imu, KeyValue, MultiArrayDimension,
    MultiArrayLayout, Odometry, Path, Point, PointStamped, Pose, PoseStamped, PoseWithCovariance,
    Quaternion, Time, Transform, TransformStamped, Twist, TwistWithCovariance, Vector3, level,
};

/// The frame names of the deployment's `[ros2]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Frames {
    /// The world frame (`odom`).
    pub odom: String,
    /// The shell's body frame at the sphere's centre (`base_link`).
    pub base_link: String,
}

impl Default for Frames {
    fn default() -> Self {
        Self {
            odom: "odom".into(),
            base_link: "base_link".into(),
        }
    }
}

fn header(stamp: Time, frame: &str) -> Header {
    Header {
        stamp,
        frame_id: frame.to_string(),
    }
}

fn point(p: [f64; 3]) -> Point {
    Point {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

fn vector(v: V3<f64>) -> Vector3 {
    Vector3 {
        x: v.x,
        y: v.y,
        z: v.z,
    }
}

/// rollo's `[w, x, y, z]` as ROS's quaternion.
pub fn quaternion(q: [f64; 4]) -> Quaternion {
    Quaternion {
        x: q[1],
        y: q[2],
        z: q[3],
        w: q[0],
    }
}

fn rotation(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
}

fn skew(d: V3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -d.z, d.y, d.z, 0.0, -d.x, -d.y, d.x, 0.0)
}

fn row_major<const N: usize>(m: &Matrix6<f64>) -> [f64; N] {
    let mut out = [0.0; N];
    for (k, o) in out.iter_mut().enumerate() {
        *o = m[(k / 6, k % 6)];
    }
    out
}

/// The pose covariance (odom frame) of an estimate: the filter's 5×5 over
/// [x_C, y_C, θ_x, θ_y, θ_z] put at x, y and the three rotations (its
/// diagonal variances when it gives no full matrix). The centre's x, y
/// stand for the contact point's (they differ by ρ n_xy, known given the
/// terrain); z is not a state of its own (the rolling constraint fixes it
/// given x, y), so its row and column are zero.
pub fn pose_covariance(e: &StateEstimate) -> [f64; 36] {
    let at = [0, 1, 3, 4, 5];
    let mut m = Matrix6::zeros();
    if e.covariance.iter().any(|c| *c != 0.0) {
        for (i, a) in at.iter().enumerate() {
            for (j, b) in at.iter().enumerate() {
                m[(*a, *b)] = e.covariance[5 * i + j];
            }
        }
    } else {
        let d = [
            e.position_variance[0],
            e.position_variance[1],
            e.orientation_variance[0],
            e.orientation_variance[1],
            e.orientation_variance[2],
        ];
        for (a, v) in at.iter().zip(d) {
            m[(*a, *a)] = v;
        }
    }
    row_major(&m)
}

/// The twist of an estimate in `base_link` and its covariance: ω in the
/// body frame, and the centre's velocity v = ω × (r_P − r_C) (rolling
/// without slip) in the body frame, with ω's variances carried through
/// the same linear maps (v = −[d]ₓ ω).
pub fn twist(e: &StateEstimate) -> TwistWithCovariance {
    let r = rotation(e.orientation);
    let to_body = r.inverse().to_rotation_matrix().into_inner();
    let omega = V3::from(e.omega);
    let d = V3::from(e.centre) - V3::from(e.contact);
    let v = omega.cross(&d);
    let s_omega = Matrix3::from_diagonal(&V3::from(e.omega_variance));
    let map_v = -skew(d);
    let mut c = Matrix6::zeros();
    let vv = to_body * map_v * s_omega * map_v.transpose() * to_body.transpose();
    let vw = to_body * map_v * s_omega * to_body.transpose();
    let ww = to_body * s_omega * to_body.transpose();
    c.fixed_view_mut::<3, 3>(0, 0).copy_from(&vv);
    c.fixed_view_mut::<3, 3>(0, 3).copy_from(&vw);
    c.fixed_view_mut::<3, 3>(3, 0).copy_from(&vw.transpose());
    c.fixed_view_mut::<3, 3>(3, 3).copy_from(&ww);
    TwistWithCovariance {
        twist: Twist {
            linear: vector(to_body * v),
            angular: vector(to_body * omega),
        },
        covariance: row_major(&c),
    }
}

/// An estimate as `nav_msgs/Odometry`: `odom` → `base_link`.
pub fn odometry(e: &StateEstimate, stamp: Time, f: &Frames) -> Odometry {
    Odometry {
        header: header(stamp, &f.odom),
        child_frame_id: f.base_link.clone(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: point(e.centre),
                orientation: quaternion(e.orientation),
            },
            covariance: pose_covariance(e),
        },
        twist: twist(e),
    }
}

/// An estimate as the transform `odom` → `base_link`.
pub fn transform(e: &StateEstimate, stamp: Time, f: &Frames) -> TransformStamped {
    TransformStamped {
        header: header(stamp, &f.odom),
        child_frame_id: f.base_link.clone(),
        transform: Transform {
            translation: vector(V3::from(e.centre)),
            rotation: quaternion(e.orientation),
        },
    }
}

/// The contact point of an estimate, in `odom`.
pub fn contact(e: &StateEstimate, stamp: Time, f: &Frames) -> PointStamped {
    PointStamped {
        header: header(stamp, &f.odom),
        point: point(e.contact),
    }
}

/// An IMU sample as `sensor_msgs/Imu` in `base_link`: no orientation
/// (covariance −1, REP 145), covariances unknown (zero).
pub fn imu(s: &ImuSample, stamp: Time, f: &Frames) -> Imu {
    let mut orientation_covariance = [0.0; 9];
    orientation_covariance[0] = -1.0;
    Imu {
        header: header(stamp, &f.base_link),
        orientation: Quaternion {
            w: 1.0,
            ..Quaternion::default()
        },
        orientation_covariance,
        angular_velocity: vector(V3::from(s.gyro)),
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: vector(V3::from(s.accel)),
        linear_acceleration_covariance: [0.0; 9],
    }
}

/// The labels of [`rotors`]' data, in order.
pub const ROTOR_LABELS: [&str; 9] = [
    "thrust_0_N",
    "thrust_1_N",
    "thrust_2_N",
    "thrust_3_N",
    "thrust_4_N",
    "thrust_5_N",
    "flags",
    "at_lower_bits",
    "at_upper_bits",
];

/// A rotor command as `std_msgs/Float64MultiArray`: the six thrusts (N,
/// along each rotor's axis), then the allocator's flags and the rotors at
/// their bounds (bit i: rotor i), as numbers. One dimension, labelled with
/// [`ROTOR_LABELS`] joined by commas.
pub fn rotors(c: &RotorCommand) -> Float64MultiArray {
    let mut data = c.thrust.to_vec();
    data.extend([c.flags, c.at_lower, c.at_upper].map(f64::from));
    Float64MultiArray {
        layout: MultiArrayLayout {
            dim: vec![MultiArrayDimension {
                label: ROTOR_LABELS.join(","),
                size: ROTOR_LABELS.len() as u32,
                stride: ROTOR_LABELS.len() as u32,
            }],
            data_offset: 0,
        },
        data,
    }
}

/// Each process's diagnostics as a `DiagnosticStatus`: OK, or WARN while
/// its refusals, stale inputs, deadline misses or fallbacks grow (since its
/// previous report), with its counters and latency percentiles as values.
#[derive(Debug, Default)]
pub struct DiagnosticLevels {
    /// Per process: its name and last counters.
    last: Vec<(String, [u64; 4])>,
}

impl DiagnosticLevels {
    /// The status of report `d` of the set under `prefix` (the hardware id).
    pub fn status(&mut self, d: &Diagnostics, prefix: &str) -> DiagnosticStatus {
        let process = String::from_utf8_lossy(&d.process)
            .trim_end_matches('\0')
            .to_string();
        let now = [d.rejected, d.stale, d.deadline_misses, d.fallbacks];
        let grew = match self.last.iter_mut().find(|(p, _)| *p == process) {
            Some((_, before)) => {
                let grew: Vec<&str> = ["rejected", "stale", "deadline_misses", "fallbacks"]
                    .iter()
                    .zip(now.iter().zip(before.iter()))
                    .filter(|(_, (n, b))| n > b)
                    .map(|(k, _)| *k)
                    .collect();
                *before = now;
                grew
            }
            None => {
                self.last.push((process.clone(), now));
                Vec::new()
            }
        };
        let kv = |k: &str, v: String| KeyValue {
            key: k.into(),
            value: v,
        };
        let mut values = vec![
            kv("handled", d.handled.to_string()),
            kv("rejected", d.rejected.to_string()),
            kv("stale", d.stale.to_string()),
            kv("deadline_misses", d.deadline_misses.to_string()),
            kv("fallbacks", d.fallbacks.to_string()),
        ];
        for (k, v) in ["p50_us", "p99_us", "p999_us", "p9999_us", "max_us"]
            .iter()
            .zip(d.latency_us)
        {
            values.push(kv(k, format!("{v:.1}")));
        }
        DiagnosticStatus {
            level: if grew.is_empty() {
                level::OK
            } else {
                level::WARN
            },
            name: format!("rollo/{process}"),
            message: if grew.is_empty() {
                "ok".into()
            } else {
                format!("growing: {}", grew.join(", "))
            },
            hardware_id: prefix.to_string(),
            values,
        }
    }
}

/// A reference of the contact point as `nav_msgs/Path` in `odom`: `points`
/// are `(t, x, y, z)` (scenario time s, m), each pose stamped `stamp(t)`
/// (the time it is due), orientation identity (a rolling sphere has no
/// heading to follow).
pub fn reference_path(
    points: &[(f64, f64, f64, f64)],
    stamp: impl Fn(f64) -> Time,
    f: &Frames,
) -> Path {
    let poses = points
        .iter()
        .map(|&(t, x, y, z)| PoseStamped {
            header: header(stamp(t), &f.odom),
            pose: Pose {
                position: Point { x, y, z },
                orientation: Quaternion {
                    w: 1.0,
                    ..Quaternion::default()
                },
            },
        })
        .collect();
    Path {
        header: header(
            points.first().map_or(Time::default(), |p| stamp(p.0)),
            &f.odom,
        ),
        poses,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimate() -> StateEstimate {
        // Tilted 90° about inertial z, rolling about inertial x at 2 rad/s
        // on flat ground, radius 0.5.
        let h = std::f64::consts::FRAC_PI_4;
        StateEstimate {
            contact: [1.0, 2.0, 0.0],
            centre: [1.0, 2.0, 0.5],
            orientation: [h.cos(), 0.0, 0.0, h.sin()],
            omega: [2.0, 0.0, 0.0],
            omega_variance: [0.01, 0.0, 0.0],
            position_variance: [1e-4, 4e-4, 0.0],
            orientation_variance: [1e-3, 2e-3, 3e-3],
            ..StateEstimate::default()
        }
    }

    #[test]
    fn odometry_is_the_estimate_reordered_with_the_twist_in_the_body_frame() {
        let e = estimate();
        let o = odometry(&e, Time { sec: 1, nanosec: 2 }, &Frames::default());
        assert_eq!(
            (o.header.frame_id.as_str(), o.child_frame_id.as_str()),
            ("odom", "base_link")
        );
        let p = &o.pose.pose;
        assert_eq!([p.position.x, p.position.y, p.position.z], e.centre);
        let q = &p.orientation;
        assert_eq!([q.w, q.x, q.y, q.z], e.orientation);
        // Rolling about x at 2 rad/s with the centre 0.5 above the contact:
        // v = ω × d = (0, −1, 0) inertial. The body is turned 90° about z,
        // so in the body frame ω = (0, −2, 0) and v = (−1, 0, 0).
        let t = &o.twist.twist;
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(
            close(t.angular.x, 0.0) && close(t.angular.y, -2.0) && close(t.angular.z, 0.0),
            "{t:?}"
        );
        assert!(
            close(t.linear.x, -1.0) && close(t.linear.y, 0.0) && close(t.linear.z, 0.0),
            "{t:?}"
        );
        // Inertial ω_x's variance 0.01 is body ω_y's; in the body
        // v = −d_b × ω_b with d_b = (0, 0, 0.5), so v_x = 0.5 ω_y:
        // var v_x = 0.25 · 0.01 and cov(v_x, ω_y) = 0.5 · 0.01.
        let c = &o.twist.covariance;
        assert!(close(c[4 * 6 + 4], 0.01), "{c:?}");
        assert!(close(c[0], 0.25 * 0.01), "{c:?}");
        assert!(
            close(c[4], 0.5 * 0.01) && close(c[4 * 6], 0.5 * 0.01),
            "{c:?}"
        );
        // Pose covariance: x, y and the rotations from the diagonal, z zero.
        let pc = &o.pose.covariance;
        assert_eq!(
            [pc[0], pc[7], pc[14], pc[21], pc[28], pc[35]],
            [1e-4, 4e-4, 0.0, 1e-3, 2e-3, 3e-3]
        );
    }

    #[test]
    fn a_full_filter_covariance_goes_to_x_y_and_the_rotations() {
        let mut e = estimate();
        for (k, c) in e.covariance.iter_mut().enumerate() {
            *c = k as f64 + 1.0;
        }
        let pc = pose_covariance(&e);
        // Filter (0, 2) (x_C with θ_x) is ROS (0, 3); filter (4, 1) is ROS (5, 1).
        assert_eq!(pc[3], 3.0);
        assert_eq!(pc[5 * 6 + 1], 22.0);
        assert_eq!(pc[2 * 6 + 2], 0.0);
    }

    #[test]
    fn the_imu_says_it_gives_no_orientation() {
        let s = ImuSample {
            gyro: [0.1, 0.2, 0.3],
            accel: [0.0, 0.0, 9.81],
            ..ImuSample::default()
        };
        let m = imu(&s, Time::default(), &Frames::default());
        assert_eq!(m.orientation_covariance[0], -1.0);
        assert_eq!(m.header.frame_id, "base_link");
        assert_eq!(m.linear_acceleration.z, 9.81);
        assert_eq!(m.angular_velocity.y, 0.2);
    }

    #[test]
    fn a_process_warns_while_its_refusals_grow() {
        let mut l = DiagnosticLevels::default();
        let mut d = Diagnostics::default();
        d.process[..10].copy_from_slice(b"controller");
        assert_eq!(l.status(&d, "p").level, level::OK);
        d.deadline_misses = 2;
        let s = l.status(&d, "p");
        assert_eq!(
            (s.level, s.message.as_str()),
            (level::WARN, "growing: deadline_misses")
        );
        assert_eq!(s.name, "rollo/controller");
        assert_eq!(l.status(&d, "p").level, level::OK);
    }

    #[test]
    fn a_reference_is_a_path_of_poses_stamped_when_due() {
        let f = Frames::default();
        let p = reference_path(
            &[(0.0, 1.0, 2.0, 0.0), (0.5, 1.5, 2.0, 0.25)],
            |t| Time {
                sec: 100,
                nanosec: (t * 1e9) as u32,
            },
            &f,
        );
        assert_eq!(p.header.frame_id, "odom");
        assert_eq!(p.poses.len(), 2);
        assert_eq!(p.poses[1].header.stamp.nanosec, 500_000_000);
        assert_eq!(p.poses[1].pose.position.z, 0.25);
        assert_eq!(p.poses[1].pose.orientation.w, 1.0);
    }

    #[test]
    fn rotors_are_labelled() {
        let c = RotorCommand {
            thrust: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
            flags: 8,
            at_upper: 1,
            ..RotorCommand::default()
        };
        let m = rotors(&c);
        assert_eq!(m.data, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 0.0, 1.0]);
        assert_eq!(m.layout.dim[0].size as usize, m.data.len());
        assert!(m.layout.dim[0].label.starts_with("thrust_0_N,"));
    }
}
