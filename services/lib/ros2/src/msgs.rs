//! ROS 2's standard messages the bridge speaks, field for field as their
//! `.msg` files in `common_interfaces` (Jazzy) define them, each with its
//! XCDR1 encoding ([`rollo_cdr`]) and its DDS type name
//! (`<pkg>::msg::dds_::<Type>_`, as every ROS 2 RMW names it).
//!
//! Frames and units are ROS's (REP 103): metres, radians, seconds,
//! right-handed; quaternions `x, y, z, w`.

use rollo_cdr::{Cdr, CdrError, Reader, Writer};

/// A ROS 2 message: its ROS name and its DDS type name.
pub trait RosMessage: Cdr {
    /// `pkg/msg/Type`, as `ros2 topic echo` names it.
    const ROS_NAME: &'static str;
    /// `pkg::msg::dds_::Type_`, the DDS type name of every ROS 2 RMW.
    const DDS_TYPE: &'static str;

    /// The body of `self` (XCDR1 little-endian, no encapsulation header).
    fn encode(&self) -> Vec<u8> {
        let mut w = Writer::new();
        w.write(self);
        w.into_bytes()
    }

    /// `bytes` (a body) as this message; the whole body must be it.
    fn decode(bytes: &[u8]) -> Result<Self, CdrError> {
        let mut r = Reader::new(Self::ROS_NAME, bytes);
        let m = r.read("")?;
        r.finish()?;
        Ok(m)
    }
}

/// A field's zero value (`Default` for arrays of any length).
pub trait Blank {
    /// Zero, empty, or every field blank.
    fn blank() -> Self;
}

macro_rules! blank {
    ($($t:ty),*) => {$(
        impl Blank for $t {
            fn blank() -> Self {
                Self::default()
            }
        }
    )*};
}
blank!(u8, i8, u16, u32, i32, u64, f32, f64, String);

impl<T> Blank for Vec<T> {
    fn blank() -> Self {
        Vec::new()
    }
}

impl<T: Blank, const N: usize> Blank for [T; N] {
    fn blank() -> Self {
        std::array::from_fn(|_| T::blank())
    }
}

/// Declares structs whose encoding is their fields in order.
macro_rules! ros_struct {
    ($(
        $(#[doc = $doc:literal])*
        $pkg:literal $name:ident { $( $(#[doc = $fdoc:literal])* $f:ident : $t:ty ),* $(,)? }
    )*) => {$(
        $(#[doc = $doc])*
        #[derive(Debug, Clone, PartialEq)]
        pub struct $name {
            $( $(#[doc = $fdoc])* pub $f: $t, )*
        }

        impl Blank for $name {
            fn blank() -> Self {
                Self { $( $f: Blank::blank(), )* }
            }
        }

        impl Default for $name {
            fn default() -> Self {
                Self::blank()
            }
        }

        impl Cdr for $name {
            fn write(&self, w: &mut Writer) {
                $( w.write(&self.$f); )*
            }
            #[allow(unused_variables)]
            fn read(r: &mut Reader<'_>, _: &'static str) -> Result<Self, CdrError> {
                Ok(Self { $( $f: r.read(stringify!($f))?, )* })
            }
        }

        impl RosMessage for $name {
            const ROS_NAME: &'static str = concat!($pkg, "/msg/", stringify!($name));
            const DDS_TYPE: &'static str = concat!($pkg, "::msg::dds_::", stringify!($name), "_");
        }
    )*};
}

ros_struct! {
    /// `builtin_interfaces/msg/Time`: ROS time.
    "builtin_interfaces" Time {
        /// Seconds (s).
        sec: i32,
        /// Nanoseconds within the second (ns, below 10⁹).
        nanosec: u32,
    }
    /// `std_msgs/msg/Header`.
    "std_msgs" Header {
        /// The time of the data (the sample's own time, ROS time).
        stamp: Time,
        /// The frame the data is in.
        frame_id: String,
    }
    /// `geometry_msgs/msg/Point` (m).
    "geometry_msgs" Point {
        /// x (m).
        x: f64,
        /// y (m).
        y: f64,
        /// z (m).
        z: f64,
    }
    /// `geometry_msgs/msg/Vector3` (the unit of what it carries).
    "geometry_msgs" Vector3 {
        /// x.
        x: f64,
        /// y.
        y: f64,
        /// z.
        z: f64,
    }
    /// `geometry_msgs/msg/Quaternion`, `x, y, z, w` (unit norm for a rotation).
    "geometry_msgs" Quaternion {
        /// x.
        x: f64,
        /// y.
        y: f64,
        /// z.
        z: f64,
        /// w.
        w: f64,
    }
    /// `geometry_msgs/msg/Pose`.
    "geometry_msgs" Pose {
        /// Position (m).
        position: Point,
        /// Orientation.
        orientation: Quaternion,
    }
    /// `geometry_msgs/msg/PoseWithCovariance`.
    "geometry_msgs" PoseWithCovariance {
        /// The pose.
        pose: Pose,
        /// Row-major 6×6 over x, y, z (m) and rotations about the fixed
        /// x, y, z axes (rad).
        covariance: [f64; 36],
    }
    /// `geometry_msgs/msg/Twist`.
    "geometry_msgs" Twist {
        /// Linear velocity (m/s).
        linear: Vector3,
        /// Angular velocity (rad/s).
        angular: Vector3,
    }
    /// `geometry_msgs/msg/TwistWithCovariance`.
    "geometry_msgs" TwistWithCovariance {
        /// The twist.
        twist: Twist,
        /// Row-major 6×6 over linear x, y, z ((m/s)²) and angular x, y, z ((rad/s)²).
        covariance: [f64; 36],
    }
    /// `geometry_msgs/msg/PointStamped`.
    "geometry_msgs" PointStamped {
        /// Stamp and frame.
        header: Header,
        /// The point (m).
        point: Point,
    }
    /// `geometry_msgs/msg/PoseStamped`.
    "geometry_msgs" PoseStamped {
        /// Stamp and frame.
        header: Header,
        /// The pose.
        pose: Pose,
    }
    /// `geometry_msgs/msg/PoseWithCovarianceStamped`.
    "geometry_msgs" PoseWithCovarianceStamped {
        /// Stamp and frame.
        header: Header,
        /// The pose and its covariance.
        pose: PoseWithCovariance,
    }
    /// `geometry_msgs/msg/Transform`.
    "geometry_msgs" Transform {
        /// Translation (m).
        translation: Vector3,
        /// Rotation.
        rotation: Quaternion,
    }
    /// `geometry_msgs/msg/TransformStamped`: `header.frame_id` → `child_frame_id`.
    "geometry_msgs" TransformStamped {
        /// Stamp and parent frame.
        header: Header,
        /// The child frame.
        child_frame_id: String,
        /// The child's pose in the parent frame.
        transform: Transform,
    }
    /// `tf2_msgs/msg/TFMessage`.
    "tf2_msgs" TFMessage {
        /// The transforms.
        transforms: Vec<TransformStamped>,
    }
    /// `nav_msgs/msg/Odometry`: pose in `header.frame_id`, twist in `child_frame_id`.
    "nav_msgs" Odometry {
        /// Stamp and the pose's frame.
        header: Header,
        /// The twist's frame.
        child_frame_id: String,
        /// Pose and covariance.
        pose: PoseWithCovariance,
        /// Twist and covariance.
        twist: TwistWithCovariance,
    }
    /// `nav_msgs/msg/Path`.
    "nav_msgs" Path {
        /// Stamp and frame.
        header: Header,
        /// The poses, each with its own stamp.
        poses: Vec<PoseStamped>,
    }
    /// `sensor_msgs/msg/Imu`. A covariance of all zeros is "unknown"; one
    /// whose first element is −1 says the quantity is not given (REP 145).
    "sensor_msgs" Imu {
        /// Stamp and the IMU's frame.
        header: Header,
        /// Orientation (not given: covariance −1).
        orientation: Quaternion,
        /// Row-major 3×3 (rad²).
        orientation_covariance: [f64; 9],
        /// Angular velocity (rad/s).
        angular_velocity: Vector3,
        /// Row-major 3×3 ((rad/s)²).
        angular_velocity_covariance: [f64; 9],
        /// Linear acceleration with gravity's reaction, the specific force (m/s²).
        linear_acceleration: Vector3,
        /// Row-major 3×3 ((m/s²)²).
        linear_acceleration_covariance: [f64; 9],
    }
    /// `std_msgs/msg/MultiArrayDimension`.
    "std_msgs" MultiArrayDimension {
        /// The dimension's label.
        label: String,
        /// Its size (count).
        size: u32,
        /// Its stride (count).
        stride: u32,
    }
    /// `std_msgs/msg/MultiArrayLayout`.
    "std_msgs" MultiArrayLayout {
        /// The dimensions.
        dim: Vec<MultiArrayDimension>,
        /// Padding elements at the front of the data (count).
        data_offset: u32,
    }
    /// `std_msgs/msg/Float64MultiArray`.
    "std_msgs" Float64MultiArray {
        /// The layout.
        layout: MultiArrayLayout,
        /// The data.
        data: Vec<f64>,
    }
    /// `diagnostic_msgs/msg/KeyValue`.
    "diagnostic_msgs" KeyValue {
        /// The key.
        key: String,
        /// The value, as text.
        value: String,
    }
    /// `diagnostic_msgs/msg/DiagnosticStatus`.
    "diagnostic_msgs" DiagnosticStatus {
        /// [`level`] (OK, WARN, ERROR, STALE).
        level: u8,
        /// The component's name.
        name: String,
        /// What is the matter, for people.
        message: String,
        /// The hardware it runs on.
        hardware_id: String,
        /// Its values.
        values: Vec<KeyValue>,
    }
    /// `diagnostic_msgs/msg/DiagnosticArray`.
    "diagnostic_msgs" DiagnosticArray {
        /// Stamp.
        header: Header,
        /// One status per component.
        status: Vec<DiagnosticStatus>,
    }
}

/// `DiagnosticStatus.level`'s values.
pub mod level {
    /// All is well.
    pub const OK: u8 = 0;
    /// Something needs looking at.
    pub const WARN: u8 = 1;
    /// Something is wrong.
    pub const ERROR: u8 = 2;
    /// No report lately.
    pub const STALE: u8 = 3;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_ros_2s() {
        assert_eq!(Odometry::ROS_NAME, "nav_msgs/msg/Odometry");
        assert_eq!(Odometry::DDS_TYPE, "nav_msgs::msg::dds_::Odometry_");
        assert_eq!(TFMessage::DDS_TYPE, "tf2_msgs::msg::dds_::TFMessage_");
    }

    #[test]
    fn a_message_round_trips_and_a_truncated_one_is_refused() {
        let m = Odometry {
            header: Header {
                stamp: Time { sec: 3, nanosec: 4 },
                frame_id: "odom".into(),
            },
            child_frame_id: "base_link".into(),
            ..Odometry::default()
        };
        let b = m.encode();
        assert_eq!(Odometry::decode(&b).unwrap(), m);
        assert!(Odometry::decode(&b[..b.len() - 8]).is_err());
    }
}
