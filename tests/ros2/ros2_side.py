"""A ROS 2 side that is not rollo's, on PyPI `cyclonedds`: it subscribes to
the bridge's topics with ROS 2's type names and default QoS profiles (as
rclcpp's publishers and subscribers set them), sends pose fixes back (good
ones made from the odometry it gets, NaN ones, ones in another frame, and a
thousand malformed samples under the fix's type name), and writes what it
saw as JSON when terminated (SIGTERM) or after --duration.

    python3 ros2_side.py --domain 0 --out seen.json [--duration 30]
"""

import argparse
import json
import math
import signal
import sys
import types
import threading
import time
import pathlib

sys.path.insert(0, str(pathlib.Path(__file__).parent))
import ros2_types as t  # noqa: E402
from cyclonedds.core import Listener, Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
RELIABLE = Policy.Reliability.Reliable(duration(milliseconds=100))
# rclcpp's profiles; readers keep more than depth 10 so that nothing is lost
# to this script's own pace (the QoS still matches: depth is local).
DEFAULT = Qos(RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(1000), XCDR1)
SENSOR = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(1000), XCDR1)
TF = Qos(RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(1000), XCDR1)
TF_STATIC = Qos(RELIABLE, Policy.Durability.TransientLocal, Policy.History.KeepLast(100), XCDR1)
WRITER = Qos(RELIABLE, Policy.Durability.Volatile, Policy.History.KeepLast(10), XCDR1)

ap = argparse.ArgumentParser()
ap.add_argument("--domain", type=int, default=0)
ap.add_argument("--out", required=True)
ap.add_argument("--duration", type=float, default=60.0)
ap.add_argument("--rollo-msgs", help="interfaces/ros2/rollo_msgs: read /rollo/raw/state/estimate "
                "with the StateEstimate type its .msg files declare")
args = ap.parse_args()

dp = DomainParticipant(args.domain)
lock = threading.Lock()
seen = {"odom": [], "tf": [], "tf_static": [], "imu": [], "contact": [], "rotors": [], "diagnostics": [],
        "sent": {"good": 0, "nan": 0, "frame": 0, "junk": 0}, "path": None, "bad_paths": 0, "reference": []}


def valid(r):
    """The samples `r` holds; not the notices of a writer gone at the end."""
    return [m for m in r.take(N=100) if type(m).__name__ != "InvalidSample"]


def ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def vec(v):
    return [v.x, v.y, v.z]


def quat(q):
    return [q.x, q.y, q.z, q.w]


path_w = DataWriter(dp, Topic(dp, "rt/rollo/path", t.Path), qos=WRITER)
fix_topic = Topic(dp, "rt/rollo/fix", t.PoseWithCovarianceStamped)
fix_w = DataWriter(dp, fix_topic, qos=WRITER)
odoms = 0


def on_odom(r):
    global odoms
    for m in valid(r):
        with lock:
            seen["odom"].append({
                "stamp_ns": ns(m.header.stamp), "frame": m.header.frame_id, "child": m.child_frame_id,
                "p": vec(m.pose.pose.position), "q": quat(m.pose.pose.orientation),
                "linear": vec(m.twist.twist.linear), "angular": vec(m.twist.twist.angular),
                "pose_covariance": list(m.pose.covariance), "twist_covariance": list(m.twist.covariance),
            })
        odoms += 1
        if odoms % 5:
            continue
        # Back as a fix, position only: the pose the set estimated, at its stamp.
        cov = [0.0] * 36
        for i in range(3):
            cov[7 * i] = 1e-4
        for i in range(3, 6):
            cov[7 * i] = 1e6
        good = t.PoseWithCovarianceStamped(
            header=t.Header(stamp=m.header.stamp, frame_id="odom"),
            pose=t.PoseWithCovariance(pose=m.pose.pose, covariance=cov))
        fix_w.write(good)
        bad = t.PoseWithCovarianceStamped(
            header=t.Header(stamp=m.header.stamp, frame_id="odom"),
            pose=t.PoseWithCovariance(pose=t.Pose(position=t.Point(x=math.nan, y=0.0, z=0.0)), covariance=cov))
        fix_w.write(bad)
        other = t.PoseWithCovarianceStamped(
            header=t.Header(stamp=m.header.stamp, frame_id="map"),
            pose=t.PoseWithCovariance(pose=m.pose.pose, covariance=cov))
        fix_w.write(other)
        with lock:
            seen["sent"]["good"] += 1
            seen["sent"]["nan"] += 1
            seen["sent"]["frame"] += 1


def transforms(key):
    def on(r):
        for m in valid(r):
            with lock:
                for tr in m.transforms:
                    seen[key].append({"stamp_ns": ns(tr.header.stamp), "parent": tr.header.frame_id,
                                      "child": tr.child_frame_id, "t": vec(tr.transform.translation),
                                      "q": quat(tr.transform.rotation)})
    return on


def on_imu(r):
    for m in valid(r):
        with lock:
            seen["imu"].append({"stamp_ns": ns(m.header.stamp), "frame": m.header.frame_id,
                                "gyro": vec(m.angular_velocity), "accel": vec(m.linear_acceleration),
                                "orientation_covariance0": m.orientation_covariance[0]})


def on_contact(r):
    for m in valid(r):
        with lock:
            seen["contact"].append({"stamp_ns": ns(m.header.stamp), "frame": m.header.frame_id, "p": vec(m.point)})


def on_rotors(r):
    for m in valid(r):
        with lock:
            seen["rotors"].append({"labels": [d.label for d in m.layout.dim], "data": list(m.data)})


def on_diagnostics(r):
    for m in valid(r):
        with lock:
            for s in m.status:
                seen["diagnostics"].append({"name": s.name, "level": s.level, "hardware_id": s.hardware_id,
                                            "keys": [kv.key for kv in s.values]})


readers = []


def on_reference(r):
    for m in valid(r):
        with lock:
            seen["reference"].append({"frame": m.header.frame_id,
                                      "stamps_ns": [ns(p.header.stamp) for p in m.poses],
                                      "xy": [[p.pose.position.x, p.pose.position.y] for p in m.poses]})



def read(name, typ, qos, on):
    readers.append(DataReader(dp, Topic(dp, name, typ), qos=qos, listener=Listener(on_data_available=on)))


def msg_type(folder, name, known):
    """A cyclonedds type made from rollo_msgs/msg/<name>.msg: what a ROS 2
    user's rosidl would make of the file, field for field."""
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl import types as it
    prims = {"float64": it.float64, "uint64": it.uint64, "uint32": it.uint32, "uint8": it.uint8}
    ann = {}
    for line in (pathlib.Path(folder) / "msg" / f"{name}.msg").read_text().splitlines():
        line = line.split("#")[0].strip()
        if not line:
            continue
        ty, field_name = line.split()
        n = None
        if ty.endswith("]"):
            ty, n = ty[:-1].split("[")
        base = known[ty.split("/")[1]] if "/" in ty else prims[ty]
        ann[field_name] = it.array[base, int(n)] if n else base
    from dataclasses import dataclass
    cls = dataclass(types.new_class(name, (IdlStruct,), {"typename": f"rollo_msgs::msg::dds_::{name}_"},
                                    lambda ns: ns.update({"__annotations__": ann})))
    known[name] = cls
    return cls


if args.rollo_msgs:
    known = {}
    msg_type(args.rollo_msgs, "Header", known)
    Raw = msg_type(args.rollo_msgs, "StateEstimate", known)
    seen["raw_estimates"] = []

    def on_raw(r):
        for m in valid(r):
            with lock:
                seen["raw_estimates"].append({
                    "seq": m.header.seq, "origin_ns": m.header.origin_ns, "sample_time_s": m.sample_time_s,
                    "centre": list(m.centre), "orientation": list(m.orientation), "covariance": list(m.covariance),
                    "flags": m.flags, "estimator_id": m.estimator_id})

    read("rt/rollo/raw/state/estimate", Raw, SENSOR, on_raw)

read("rt/rollo/odom", t.Odometry, DEFAULT, on_odom)
read("rt/rollo/reference", t.Path, TF_STATIC, on_reference)
read("rt/tf", t.TFMessage, TF, transforms("tf"))
read("rt/rollo/imu", t.Imu, SENSOR, on_imu)
read("rt/rollo/contact", t.PointStamped, DEFAULT, on_contact)
read("rt/rollo/rotors", t.Float64MultiArray, DEFAULT, on_rotors)
read("rt/rollo/diagnostics", t.DiagnosticArray, DEFAULT, on_diagnostics)

done = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: done.set())
print("READY", flush=True)
start = time.monotonic()
# Once the set runs (half a second of odometry): a late joiner of
# /tf_static gets the static frames (transient local).
while not done.is_set() and odoms < 25:
    done.wait(0.01)
if not done.is_set():
    read("rt/tf_static", t.TFMessage, TF_STATIC, transforms("tf_static"))
    # A path from where the robot is: 0.3 m along x in 1 s, then 0.3 m
    # along y, starting 0.3 s after the newest contact point's stamp.
    with lock:
        c = seen["contact"][-1]
    t0 = c["stamp_ns"] + 300_000_000
    x0, y0 = c["p"][0], c["p"][1]
    points = [(0.0, x0, y0), (1.0, x0 + 0.3, y0), (2.0, x0 + 0.3, y0 + 0.3)]

    def stamped(dt, x, y, frame=""):
        ns_ = t0 + int(dt * 1e9)
        return t.PoseStamped(header=t.Header(stamp=t.Time(sec=ns_ // 1_000_000_000, nanosec=ns_ % 1_000_000_000),
                                             frame_id=frame),
                             pose=t.Pose(position=t.Point(x=x, y=y, z=0.5)))

    def path(poses):
        return t.Path(header=t.Header(stamp=poses[0].header.stamp, frame_id="odom"), poses=poses)

    good = [stamped(*p) for p in points]
    path_w.write(path(good))
    with lock:
        seen["path"] = {"start_ns": t0, "points": points}
    nan = [stamped(*p) for p in points]
    nan[1].pose.position.y = math.nan
    unordered = [good[0], good[2], good[1]]
    too_many = [stamped(0.1 * i, x0, y0) for i in range(33)]
    for bad in (nan, unordered, too_many):
        path_w.write(path(bad))
    with lock:
        seen["bad_paths"] = 3
    # A thousand malformed samples under the fix's type name, from another
    # participant (one participant cannot hold two types of one topic).
    junk_dp = DomainParticipant(args.domain)
    junk_w = DataWriter(junk_dp, Topic(junk_dp, "rt/rollo/fix", t.NotAPose), qos=WRITER)
    time.sleep(0.5)
    # At 1 kHz, as a sensor would send them (a best-effort reader keeps
    # rclcpp's sensor-data depth of 5 and drops what a burst overruns).
    for _ in range(1000):
        junk_w.write(t.NotAPose())
        time.sleep(0.001)
    with lock:
        seen["sent"]["junk"] = 1000
done.wait(max(0.0, args.duration - (time.monotonic() - start)))
with lock:
    pathlib.Path(args.out).write_text(json.dumps(seen))
