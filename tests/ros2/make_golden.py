"""Golden bytes of ROS 2's standard messages, made by PyPI `rosbags`
(its own CDR serializer for ROS 2 message definitions: an encoder that is
not ours), for services/lib/ros2/tests/golden.rs.

    python3 tests/ros2/make_golden.py            # writes services/lib/ros2/tests/golden.txt
    python3 tests/ros2/make_golden.py --print    # the same lines on stdout
    python3 tests/ros2/make_golden.py --check F  # F: lines `name hex` made by ours;
                                                 # each decoded by rosbags must equal
                                                 # the sample of that name

Each line is a name and the hex of one sample, the 4-byte encapsulation
header first. The values are exact in binary, so no rounding hides a
difference. Needs `rosbags` (the ROS 2 tests provision it)."""

import pathlib
import sys

import numpy as np
from rosbags.typesys import Stores, get_typestore

ts = get_typestore(Stores.ROS2_JAZZY)
T = ts.types


def time(sec, nanosec):
    return T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def header(sec, nanosec, frame):
    return T["std_msgs/msg/Header"](stamp=time(sec, nanosec), frame_id=frame)


def point(x, y, z):
    return T["geometry_msgs/msg/Point"](x=x, y=y, z=z)


def vector(x, y, z):
    return T["geometry_msgs/msg/Vector3"](x=x, y=y, z=z)


def quat(x, y, z, w):
    return T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w)


def pose(p, q):
    return T["geometry_msgs/msg/Pose"](position=point(*p), orientation=quat(*q))


def ramp(n, scale):
    return np.array([k * scale for k in range(n)], dtype=np.float64)


def transform(sec, child, t, q):
    return T["geometry_msgs/msg/TransformStamped"](
        header=header(sec, 250_000_000, "odom"),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](translation=vector(*t), rotation=quat(*q)),
    )


def kv(k, v):
    return T["diagnostic_msgs/msg/KeyValue"](key=k, value=v)


samples = {
    "point_stamped": (
        "geometry_msgs/msg/PointStamped",
        T["geometry_msgs/msg/PointStamped"](header=header(1_700_000_000, 5, "odom"), point=point(1.5, -2.25, 0.125)),
    ),
    "odometry": (
        "nav_msgs/msg/Odometry",
        T["nav_msgs/msg/Odometry"](
            header=header(1_700_000_001, 500_000_000, "odom"),
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=pose((1.0, 2.0, 0.5), (0.0, 0.0, 0.5, 0.875)), covariance=ramp(36, 0.25)
            ),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=vector(-1.0, 0.0, 0.0), angular=vector(0.0, -2.0, 0.0)),
                covariance=ramp(36, -0.5),
            ),
        ),
    ),
    "tf_message": (
        "tf2_msgs/msg/TFMessage",
        T["tf2_msgs/msg/TFMessage"](
            transforms=[
                transform(7, "base_link", (1.0, 2.0, 0.5), (0.0, 0.0, 0.0, 1.0)),
                transform(8, "rotor_0", (0.25, 0.0, 0.0), (0.5, 0.5, 0.5, 0.5)),
            ]
        ),
    ),
    "imu": (
        "sensor_msgs/msg/Imu",
        T["sensor_msgs/msg/Imu"](
            header=header(3, 4, "base_link"),
            orientation=quat(0.0, 0.0, 0.0, 1.0),
            orientation_covariance=np.array([-1.0] + [0.0] * 8, dtype=np.float64),
            angular_velocity=vector(0.125, -0.25, 1.5),
            angular_velocity_covariance=ramp(9, 0.5),
            linear_acceleration=vector(0.5, -0.75, 9.8125),
            linear_acceleration_covariance=ramp(9, 2.0),
        ),
    ),
    "float64_multi_array": (
        "std_msgs/msg/Float64MultiArray",
        T["std_msgs/msg/Float64MultiArray"](
            layout=T["std_msgs/msg/MultiArrayLayout"](
                dim=[T["std_msgs/msg/MultiArrayDimension"](label="thrust_0_N,flags", size=2, stride=2)],
                data_offset=0,
            ),
            data=np.array([1.5, 8.0], dtype=np.float64),
        ),
    ),
    "diagnostic_array": (
        "diagnostic_msgs/msg/DiagnosticArray",
        T["diagnostic_msgs/msg/DiagnosticArray"](
            header=header(9, 10, ""),
            status=[
                T["diagnostic_msgs/msg/DiagnosticStatus"](
                    level=0, name="rollo/controller", message="ok", hardware_id="rollo",
                    values=[kv("handled", "1000"), kv("p99_us", "12.5")],
                ),
                T["diagnostic_msgs/msg/DiagnosticStatus"](
                    level=1, name="rollo/estimator", message="growing: stale", hardware_id="rollo",
                    values=[],
                ),
            ],
        ),
    ),
    "pose_with_covariance_stamped": (
        "geometry_msgs/msg/PoseWithCovarianceStamped",
        T["geometry_msgs/msg/PoseWithCovarianceStamped"](
            header=header(11, 12, "odom"),
            pose=T["geometry_msgs/msg/PoseWithCovariance"](
                pose=pose((0.5, 0.25, 0.5), (0.0, 0.0, 0.0, 1.0)), covariance=ramp(36, 0.125)
            ),
        ),
    ),
    "path": (
        "nav_msgs/msg/Path",
        T["nav_msgs/msg/Path"](
            header=header(13, 0, "odom"),
            poses=[
                T["geometry_msgs/msg/PoseStamped"](header=header(13, 0, "odom"), pose=pose((0.0, 0.0, 0.5), (0.0, 0.0, 0.0, 1.0))),
                T["geometry_msgs/msg/PoseStamped"](header=header(14, 500_000_000, "odom"), pose=pose((1.0, 0.5, 0.5), (0.0, 0.0, 0.0, 1.0))),
            ],
        ),
    ),
}


def lines():
    return [f"{name} {ts.serialize_cdr(m, ty).hex()}" for name, (ty, m) in samples.items()]


def check(path):
    """Decodes each of ours with rosbags and re-encodes it: it must be the
    sample of its name, byte for byte (rosbags pads to 4 bytes; ours does
    not: the DDS layer pads)."""
    bad = 0
    for line in pathlib.Path(path).read_text().splitlines():
        name, hexed = line.split(" ")
        ty, want = samples[name]
        ours = bytes.fromhex(hexed)
        try:
            back = ts.serialize_cdr(ts.deserialize_cdr(ours, ty), ty)
        except Exception as e:  # noqa: BLE001 — any failure is a mismatch to report
            print(f"{name}: rosbags cannot read ours: {e}")
            bad += 1
            continue
        theirs = ts.serialize_cdr(want, ty)
        if back != theirs or theirs[: len(ours)] != ours:
            print(f"{name}: ours {ours.hex()}\n{name}: rosbags {theirs.hex()}")
            bad += 1
        else:
            print(f"{name}: rosbags reads ours as the sample ({len(ours)} bytes)")
    return bad


if __name__ == "__main__":
    if sys.argv[1:2] == ["--check"]:
        sys.exit(1 if check(sys.argv[2]) else 0)
    text = "# made by tests/ros2/make_golden.py with PyPI rosbags; do not edit\n" + "\n".join(lines()) + "\n"
    if sys.argv[1:2] == ["--print"]:
        sys.stdout.write(text)
    else:
        out = pathlib.Path(__file__).parents[2] / "services/lib/ros2/tests/golden.txt"
        out.write_text(text)
