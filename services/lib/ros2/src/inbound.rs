//! ROS 2's messages into the set: pose fixes (`PoseWithCovarianceStamped`)
//! as [`PositionFix`]es and timed paths (`nav_msgs/Path`) as
//! [`WaypointCommand`]s, each checked as the contract checks every one and
//! refused with a reason.

use rollo_interfaces::validate::Reject;
use rollo_interfaces::{Header as SetHeader, PositionFix, WaypointCommand};

use crate::convert::Frames;
use crate::msgs::{Path, PoseWithCovarianceStamped};

/// Why a ROS pose fix was not let in (each counted under its name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FixRefusal {
    /// The pose is not in the `odom` frame.
    #[error("the pose is not in the odom frame")]
    Frame,
    /// Its stamp is before boot or malformed.
    #[error("its stamp is not a time of this computer")]
    Stamp,
    /// The contract's checks refused it.
    #[error("refused: {0:?}")]
    Contract(Reject),
}

/// Why a ROS path was not let in (each counted under its name).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PathRefusal {
    /// The path or one of its poses is not in the `odom` frame.
    #[error("the path is not in the odom frame")]
    Frame,
    /// Its first pose's stamp is before boot, before the set's start, or malformed.
    #[error("its first stamp is not a time of this set")]
    Stamp,
    /// More poses than a waypoint command carries.
    #[error("more than {} poses", rollo_interfaces::waypoints::MAX_WAYPOINTS)]
    TooMany,
    /// The contract's checks refused it (NaN, unordered or equal stamps,
    /// fewer than two poses, a leg too fast, …).
    #[error("refused: {0:?}")]
    Contract(Reject),
}

/// A `nav_msgs/Path` of timed poses in `odom` as the controller's waypoint
/// reference: each pose's position is a waypoint of the contact point's
/// x, y (ψ = 0, as the paper's paths), at its stamp's offset from the first
/// pose's (s); the path starts at the first pose's stamp, `start_mono_ns`
/// (monotonic, from [`crate::time`]), which is scenario time
/// `start_time_s`. Checked as every waypoint command, against `now_ns`.
pub fn waypoints(
    p: &Path,
    frames: &Frames,
    start_mono_ns: Option<u64>,
    start_time_s: f64,
    command_id: u32,
    now_ns: u64,
) -> Result<WaypointCommand, PathRefusal> {
    use rollo_interfaces::waypoints::{MAX_WAYPOINTS, check};
    let in_odom = |f: &str| f == frames.odom || f.is_empty();
    if p.header.frame_id != frames.odom || !p.poses.iter().all(|q| in_odom(&q.header.frame_id)) {
        return Err(PathRefusal::Frame);
    }
    if p.poses.len() > MAX_WAYPOINTS {
        return Err(PathRefusal::TooMany);
    }
    let mut m = WaypointCommand {
        header: SetHeader::new(0, now_ns, now_ns),
        start_time_s,
        command_id,
        count: p.poses.len() as u32,
        ..WaypointCommand::default()
    };
    if let Some(first) = p.poses.first() {
        start_mono_ns.ok_or(PathRefusal::Stamp)?;
        let t0 = first.header.stamp.sec as i64 * 1_000_000_000 + first.header.stamp.nanosec as i64;
        for (i, q) in p.poses.iter().enumerate() {
            let ti = q.header.stamp.sec as i64 * 1_000_000_000 + q.header.stamp.nanosec as i64;
            m.t[i] = (ti - t0) as f64 * 1e-9;
            m.x[i] = q.pose.position.x;
            m.y[i] = q.pose.position.y;
        }
    }
    check(&m, now_ns).map_err(PathRefusal::Contract)?;
    Ok(m)
}

/// The largest orientation variance (rad²) taken as an orientation; a
/// larger one (ROS's "unknown", often 1e6 or 99999) makes the fix position
/// only.
pub const ORIENTATION_KNOWN_RAD2: f64 = 1.0;

/// A `PoseWithCovarianceStamped` of `base_link` in `odom` as the set's
/// fix: its stamp is `origin_ns` (monotonic, from [`crate::time`]), its
/// scenario time `sample_time_s`; each standard deviation is that of the
/// worst axis (the set's fix has one per part). It is then checked as the
/// contract checks every fix, against `now_ns`.
pub fn fix(
    p: &PoseWithCovarianceStamped,
    frames: &Frames,
    origin_ns: Option<u64>,
    sample_time_s: f64,
    now_ns: u64,
) -> Result<PositionFix, FixRefusal> {
    if p.header.frame_id != frames.odom {
        return Err(FixRefusal::Frame);
    }
    let origin_ns = origin_ns.ok_or(FixRefusal::Stamp)?;
    let c = &p.pose.covariance;
    let worst = |ix: [usize; 3]| ix.iter().map(|i| c[7 * i]).fold(0.0, f64::max);
    let (pos_var, rot_var) = (worst([0, 1, 2]), worst([3, 4, 5]));
    let has_orientation = rot_var.is_finite() && rot_var <= ORIENTATION_KNOWN_RAD2;
    let o = &p.pose.pose.orientation;
    let pos = &p.pose.pose.position;
    let m = PositionFix {
        header: SetHeader::new(0, now_ns, origin_ns),
        sample_time_s,
        position: [pos.x, pos.y, pos.z],
        orientation: if has_orientation {
            [o.w, o.x, o.y, o.z]
        } else {
            [1.0, 0.0, 0.0, 0.0]
        },
        position_std_m: pos_var.sqrt(),
        orientation_std_rad: if has_orientation { rot_var.sqrt() } else { 0.0 },
        has_orientation: u32::from(has_orientation),
        reserved: 0,
    };
    rollo_interfaces::validate::fix(&m, now_ns).map_err(FixRefusal::Contract)?;
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{Header, Point, Pose, Time};

    #[test]
    fn a_fix_in_another_frame_with_a_bad_stamp_or_nan_is_refused() {
        let f = Frames::default();
        let mut p = PoseWithCovarianceStamped::default();
        p.header.frame_id = "odom".into();
        p.pose.pose.orientation.w = 1.0;
        p.pose.covariance[0] = 0.01;
        p.pose.covariance[7] = 0.04;
        p.pose.covariance[21] = 1e6;
        let now = 10_000_000_000;
        let m = fix(&p, &f, Some(now - 1_000_000), 1.0, now).unwrap();
        assert_eq!((m.has_orientation, m.position_std_m), (0, 0.2));
        p.pose.covariance[21] = 1e-4;
        let m = fix(&p, &f, Some(now - 1_000_000), 1.0, now).unwrap();
        assert_eq!(m.has_orientation, 1);
        assert!((m.orientation_std_rad - 0.01).abs() < 1e-15);
        assert_eq!(fix(&p, &f, None, 1.0, now), Err(FixRefusal::Stamp));
        p.pose.pose.position.x = f64::NAN;
        assert!(matches!(
            fix(&p, &f, Some(now), 1.0, now),
            Err(FixRefusal::Contract(_))
        ));
        p.header.frame_id = "map".into();
        assert_eq!(fix(&p, &f, Some(now), 1.0, now), Err(FixRefusal::Frame));
    }

    #[test]
    fn a_timed_path_becomes_waypoints_and_bad_ones_are_refused_by_reason() {
        use crate::msgs::PoseStamped;
        let f = Frames::default();
        let pose = |sec: i32, nanosec: u32, x: f64, y: f64| PoseStamped {
            header: Header {
                stamp: Time { sec, nanosec },
                frame_id: String::new(),
            },
            pose: Pose {
                position: Point { x, y, z: 0.5 },
                ..Pose::default()
            },
        };
        let mut p = Path {
            header: Header {
                stamp: Time::default(),
                frame_id: "odom".into(),
            },
            poses: vec![
                pose(10, 0, 1.0, 2.0),
                pose(10, 500_000_000, 1.5, 2.0),
                pose(12, 0, 1.5, 3.0),
            ],
        };
        let now = 5_000_000_000;
        let m = waypoints(&p, &f, Some(now), 1.25, 9, now).unwrap();
        assert_eq!(
            m.waypoints(),
            [
                (0.0, 1.0, 2.0, 0.0),
                (0.5, 1.5, 2.0, 0.0),
                (2.0, 1.5, 3.0, 0.0)
            ]
        );
        assert_eq!((m.start_time_s, m.command_id), (1.25, 9));
        assert_eq!(
            waypoints(&p, &f, None, 0.0, 9, now),
            Err(PathRefusal::Stamp)
        );
        let mut nan = p.clone();
        nan.poses[1].pose.position.y = f64::NAN;
        assert_eq!(
            waypoints(&nan, &f, Some(now), 1.0, 9, now),
            Err(PathRefusal::Contract(Reject::NonFinite))
        );
        let mut unordered = p.clone();
        unordered.poses.swap(1, 2);
        assert_eq!(
            waypoints(&unordered, &f, Some(now), 1.0, 9, now),
            Err(PathRefusal::Contract(Reject::Malformed))
        );
        let mut long = p.clone();
        long.poses = (0..33).map(|i| pose(10 + i, 0, 0.0, 0.0)).collect();
        assert_eq!(
            waypoints(&long, &f, Some(now), 1.0, 9, now),
            Err(PathRefusal::TooMany)
        );
        p.poses[2].header.frame_id = "map".into();
        assert_eq!(
            waypoints(&p, &f, Some(now), 1.0, 9, now),
            Err(PathRefusal::Frame)
        );
    }
}
