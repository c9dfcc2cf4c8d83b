"""A stand-in for PX4 behind its uXRCE-DDS agent, on another DDS
implementation (PyPI cyclonedds): it publishes PX4's topics with PX4's
type names and QoS (best-effort, transient-local writers), and records what
arrives on rt/fmu/in/* (best-effort, volatile readers).

It acts as PX4's commander does for what the driver uses: it arms on
VehicleCommand 400 param1 1 only, disarms on param1 0, and enters offboard
(nav_state 14) on 176 param1 1 param2 6 only after a second of the
OffboardControlMode heartbeat with direct_actuator set; it drops out of
offboard when the heartbeat stops for COM_OF_LOSS_T (1 s).

The vehicle is at rest, level and heading north, its flight controller at
the sphere's centre `--centre` (m, rollo's inertial ENU); its IMU reads the
reaction to gravity. Its clock started `--boot-offset-s` after this
computer's CLOCK_MONOTONIC.

Modes:
  --silent-after S   stop every topic S seconds after start (a dead link)
  --malformed N      first send N bad samples of every kind (each with
                     marker values), and good ones on another domain and
                     another namespace, which must all reach nothing;
                     --burst-done F is created when they are all sent
  --plant-link D     the vehicle is a plant instead (tests/src/bin/plant-link.rs
                     on D/link.sock): its samples go out as sensor_combined
                     and vehicle_odometry (FLU/ENU to FRD/NED, stamped with
                     the sample's own time), and actuator_motors come back
                     to it as thrusts (N) by --thrust-curve A B (a u^2 + b u)
                     and --motors; only while armed and in offboard, else
                     0 N (PX4's disarmed outputs). --armed: armed and in
                     offboard from the start (the operator's steps are the
                     other tests')
Writes its record (JSON) to --record at the end (after --duration, or at
SIGTERM).
"""

import argparse
import json
import bisect
import collections
import math
import os
import socket
import signal
import struct
import sys
import threading
import time
from dataclasses import dataclass

from cyclonedds.core import Listener, Qos, Policy
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import array, float32, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic

sys.path.insert(0, __file__.rsplit("/", 1)[0])
import px4_types as t  # noqa: E402

G = 9.81
# PX4's agent (Fast DDS) writes XCDR1: say so, or Cyclone offers XCDR2 only.
XCDR1 = Policy.DataRepresentation(use_cdrv0_representation=True)
PX4_WRITER = Qos(Policy.Reliability.BestEffort, Policy.Durability.TransientLocal, Policy.History.KeepLast(1), XCDR1)
PX4_READER = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(32), XCDR1)

ap = argparse.ArgumentParser()
ap.add_argument("--domain", type=int, default=0)
ap.add_argument("--namespace", default=None)
ap.add_argument("--release", default="1.16")
ap.add_argument("--rate-hz", type=float, default=250.0)
ap.add_argument("--odometry-hz", type=float, default=50.0)
ap.add_argument("--duration", type=float, required=True)
ap.add_argument("--centre", type=float, nargs=3, default=[0.0, 0.0, 0.2])
ap.add_argument("--boot-offset-s", type=float, default=3.5)
ap.add_argument("--silent-after", type=float, default=None)
ap.add_argument("--malformed", type=int, default=0)
ap.add_argument("--burst-done", default=None)
ap.add_argument("--plant-link", default=None)
ap.add_argument("--armed", action="store_true")
ap.add_argument("--thrust-curve", type=float, nargs=2, default=[4.8, 1.2])
ap.add_argument("--motors", type=int, nargs=6, default=[1, 2, 3, 4, 5, 6])
ap.add_argument("--record", required=True)
args = ap.parse_args()

# Cyclone's listener threads and the main loop share the GIL: hand it over
# in 0.1 ms, not Python's 5 ms, or a motor command waits for the next sample.
sys.setswitchinterval(1e-4)
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *_: stop.set())
boot_ns = time.clock_gettime_ns(time.CLOCK_MONOTONIC) - int(args.boot_offset_s * 1e9)


def px4_us():
    return (time.clock_gettime_ns(time.CLOCK_MONOTONIC) - boot_ns) // 1000


dp = DomainParticipant(args.domain)
StatusType, _ = t.vehicle_status_type(args.release)


def topic(direction, base, typ, participant=dp, namespace=args.namespace):
    return Topic(participant, t.topic_name(args.release, direction, base, namespace), typ)


w_sensor = DataWriter(dp, topic("out", "sensor_combined", t.SensorCombined), qos=PX4_WRITER)
w_odom = DataWriter(dp, topic("out", "vehicle_odometry", t.VehicleOdometry), qos=PX4_WRITER)
w_status = DataWriter(dp, topic("out", "vehicle_status", StatusType), qos=PX4_WRITER)

record = {"motors": [], "heartbeats": [], "commands": [], "status": [], "sent_imu": 0,
          "boot_ns": boot_ns, "imu_stamps": [],
          "sent_bad": {}, "arming_state": 1, "nav_state": 4}
lock = threading.Lock()
state = {"armed": args.armed, "offboard": args.armed, "first_beat": None, "last_beat": None}
# Plant mode: the samples sent lately, PX4 stamp (µs) -> the plant's origin (ns).
sent_stamps = collections.deque(maxlen=512)
link = None
if args.plant_link:
    link = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    fake_sock = os.path.join(args.plant_link, "fake.sock")
    if os.path.exists(fake_sock):
        os.remove(fake_sock)
    link.bind(fake_sock)
    link.settimeout(0.2)
    link_to = os.path.join(args.plant_link, "link.sock")


def now_s():
    return time.clock_gettime_ns(time.CLOCK_MONOTONIC) * 1e-9


def on_motors(reader):
    for s in reader.take(N=64):
        if not isinstance(s, t.ActuatorMotors):
            continue
        with lock:
            # NaN (disarmed) as null: JSON has no NaN.
            controls = [None if math.isnan(c) else c for c in s.control]
            record["motors"].append([now_s(), s.timestamp, s.timestamp_sample, controls])
            active = state["armed"] and state["offboard"]
        if link is not None:
            drive_plant(s, active)


def drive_plant(s, active):
    """The motors' thrusts (N) to the plant, answering the sample of timestamp_sample."""
    with lock:
        stamps = list(sent_stamps)
    if not stamps:
        return
    i = bisect.bisect_left(stamps, (s.timestamp_sample, 0))
    near = min(stamps[max(0, i - 1):i + 1], key=lambda e: abs(e[0] - s.timestamp_sample))
    u = [s.control[m - 1] for m in args.motors]
    a, b = args.thrust_curve
    if active and not any(math.isnan(v) for v in u):
        thrust = [a * v * v + b * v for v in u]
    else:
        thrust = [0.0] * 6
    try:
        link.sendto(struct.pack("<cQ6d", b"M", near[1], *thrust), link_to)
    except OSError:
        record["link_unsent"] = record.get("link_unsent", 0) + 1


def on_beat(reader):
    for s in reader.take(N=64):
        if not isinstance(s, t.OffboardControlMode):
            continue
        with lock:
            record["heartbeats"].append([now_s(), s.timestamp, s.direct_actuator])
            t_ = now_s()
            if s.direct_actuator:
                if state["first_beat"] is None or t_ - (state["last_beat"] or 0) > 1.0:
                    state["first_beat"] = t_
                state["last_beat"] = t_


def on_command(reader):
    for s in reader.take(N=16):
        if not isinstance(s, t.VehicleCommand):
            continue
        with lock:
            record["commands"].append([now_s(), s.command, s.param1, s.param2, s.target_system,
                                       s.target_component, s.from_external])
            if s.command == 400 and s.param1 == 1.0:
                state["armed"] = True
            elif s.command == 400 and s.param1 == 0.0:
                state["armed"] = False
                state["offboard"] = False
            elif s.command == 176 and s.param1 == 1.0 and s.param2 == 6.0:
                fb = state["first_beat"]
                if fb is not None and now_s() - fb >= 1.0:
                    state["offboard"] = True


readers = [
    DataReader(dp, topic("in", "actuator_motors", t.ActuatorMotors), qos=PX4_READER,
               listener=Listener(on_data_available=on_motors)),
    DataReader(dp, topic("in", "offboard_control_mode", t.OffboardControlMode), qos=PX4_READER,
               listener=Listener(on_data_available=on_beat)),
    DataReader(dp, topic("in", "vehicle_command", t.VehicleCommand), qos=PX4_READER,
               listener=Listener(on_data_available=on_command)),
]


def imu(stamp, gyro=(0.0, 0.0, 0.0), accel=(0.0, 0.0, -G), rel=0):
    return t.SensorCombined(timestamp=stamp, gyro_rad=list(gyro), gyro_integral_dt=4000,
                            accelerometer_timestamp_relative=rel, accelerometer_m_s2=list(accel),
                            accelerometer_integral_dt=4000, accelerometer_clipping=0, gyro_clipping=0,
                            accel_calibration_count=0, gyro_calibration_count=0)


def odom(stamp):
    e, n, u = args.centre
    return t.VehicleOdometry(timestamp=stamp, timestamp_sample=stamp, pose_frame=1,
                             position=[n, e, -u], q=[1.0, 0.0, 0.0, 0.0], velocity_frame=1,
                             velocity=[0.0] * 3, angular_velocity=[0.0] * 3,
                             position_variance=[1e-4] * 3, orientation_variance=[1e-4] * 3,
                             velocity_variance=[1e-2] * 3, reset_counter=0, quality=100)


@dataclass
class ShortSensorCombined(IdlStruct, typename="px4_msgs::msg::dds_::SensorCombined_"):
    """Another layout under PX4's type name (as an older release would send)."""
    timestamp: uint64
    gyro_rad: array[float32, 3]


def pace():
    """One bad sample per 0.2 ms: a burst the driver's reader queue holds."""
    time.sleep(0.0002)


def send_malformed(n):
    """n samples of every bad kind, each marked 7.25 rad/s on gyro x where it decodes."""
    mark = 7.25
    stamp0 = px4_us()
    kinds = {
        "nan": lambda k: imu(stamp0 + k, gyro=(math.nan, mark, 0.0)),
        "inf_accel": lambda k: imu(stamp0 + k, gyro=(mark, 0.0, 0.0), accel=(math.inf, 0.0, -G)),
        "fast": lambda k: imu(stamp0 + k, gyro=(40.0 + mark, 0.0, 0.0)),
        "accel_invalid": lambda k: imu(stamp0 + k, gyro=(mark, 0, 0), rel=0x7FFFFFFF),
        "stale": lambda k: imu(max(1, stamp0 - 5_000_000 + k), gyro=(mark, 0, 0)),
        "zero_stamp": lambda k: imu(0, gyro=(mark, 0, 0)),
    }
    for name, make in kinds.items():
        for k in range(n):
            w_sensor.write(make(k))
            pace()
        record["sent_bad"][name] = n
    # Another layout under the same type name: the driver's decoder must refuse it.
    w_short = DataWriter(dp, Topic(dp, t.topic_name(args.release, "out", "sensor_combined", args.namespace),
                                   ShortSensorCombined), qos=PX4_WRITER)
    for k in range(n):
        w_short.write(ShortSensorCombined(timestamp=stamp0 + k, gyro_rad=[mark, 0.0, 0.0]))
        pace()
    record["sent_bad"]["short_layout"] = n
    # Good samples, marked, on another domain and under another namespace.
    other = DomainParticipant(args.domain + 1)
    w_other = DataWriter(other, topic("out", "sensor_combined", t.SensorCombined, participant=other), qos=PX4_WRITER)
    w_ns = DataWriter(dp, topic("out", "sensor_combined", t.SensorCombined, namespace="intruder"), qos=PX4_WRITER)
    for k in range(n):
        w_other.write(imu(px4_us(), gyro=(mark, 0.0, 0.0)))
        w_ns.write(imu(px4_us(), gyro=(mark, 0.0, 0.0)))
    record["sent_bad"]["other_domain"] = n
    record["sent_bad"]["other_namespace"] = n


# Wait until the driver's reader is matched (discovery); stream from then.
# The bad samples go a second after the first motor command (the chain
# runs, PX4's clock is known to the driver), then good ones to the end.
start = now_s()
while now_s() - start < 20.0:
    if w_sensor.get_matched_subscriptions():
        break
    time.sleep(0.01)
record["matched_after_s"] = now_s() - start
first_motors = None

period = 1.0 / args.rate_hz
odom_every = max(1, round(args.rate_hz / args.odometry_hz))
status_every = max(1, round(args.rate_hz / 5.0))


def send_status(stamp, now):
    """vehicle_status as commander has it; offboard ends a second after the heartbeat."""
    with lock:
        beat = state["last_beat"]
        if state["offboard"] and beat is not None and now - beat > 1.0:
            state["offboard"] = False
        arming = 2 if state["armed"] else 1
        nav = 14 if state["offboard"] else 4
        record["arming_state"], record["nav_state"] = arming, nav
        record["status"].append([now, arming, nav])
    fields = {n: (0 if StatusType.__annotations__[n] is not bool else False)
              for n in StatusType.__annotations__}
    fields.update(timestamp=stamp, arming_state=arming, nav_state=nav, pre_flight_checks_pass=True)
    w_status.write(StatusType(**fields))


def q_mul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)


S = math.sqrt(0.5)
NED_FROM_ENU = (0.0, -S, -S, 0.0)  # the inverse of ENU <- NED, a half turn about (1, 1, 0)/sqrt 2
FLU_FROM_FRD = (0.0, -1.0, 0.0, 0.0)  # a half turn about x


def run_plant():
    """The plant's samples out as PX4's, until SIGTERM or --duration. Until
    the plant's first, PX4 at rest as the flight controller streams before
    the set starts, stopping two periods before the set's epoch (D/epoch,
    CLOCK_MONOTONIC ns, written by the test when the set has one)."""
    t0, n = now_s(), 0
    epoch, plant_seen = None, False
    link.settimeout(period)
    while now_s() - t0 < args.duration and not stop.is_set():
        try:
            d = link.recv(256)
        except socket.timeout:
            if epoch is None:
                try:
                    epoch = int(open(os.path.join(args.plant_link, "epoch")).read())
                except (OSError, ValueError):
                    pass
            now_ns = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
            if not plant_seen and (epoch is None or now_ns < epoch - 2 * period * 1e9):
                stamp = px4_us()
                w_sensor.write(imu(stamp))
                if n % status_every == 0:
                    send_status(stamp, now_s())
                n += 1
            continue
        plant_seen = True
        if d[:1] == b"I" and len(d) == 65:
            # PX4 stamps a sample with its instant; the plant's publish
            # time (origin) names the sample in the answer.
            origin, instant, gx, gy, gz, ax, ay, az = struct.unpack("<QQ6d", d[1:])
            stamp = (instant - boot_ns) // 1000
            with lock:
                sent_stamps.append((stamp, origin))
            w_sensor.write(imu(stamp, gyro=(gx, -gy, -gz), accel=(ax, -ay, -az)))
            record["sent_imu"] += 1
            record["imu_stamps"].append(stamp)
            if n % status_every == 0:
                send_status(stamp, now_s())
            n += 1
        elif d[:1] == b"F" and len(d) == 93:
            origin, instant, x, y, z, qw, qx, qy, qz, p_std, q_std, has_q = struct.unpack("<QQ9dI", d[1:])
            stamp = (instant - boot_ns) // 1000
            q = q_mul(q_mul(NED_FROM_ENU, (qw, qx, qy, qz)), FLU_FROM_FRD) if has_q else (math.nan,) * 4
            w_odom.write(t.VehicleOdometry(
                timestamp=stamp, timestamp_sample=stamp, pose_frame=1, position=[y, x, -z], q=list(q),
                velocity_frame=1, velocity=[math.nan] * 3, angular_velocity=[math.nan] * 3,
                position_variance=[p_std ** 2] * 3, orientation_variance=[q_std ** 2] * 3,
                velocity_variance=[math.nan] * 3, reset_counter=0, quality=100))


def run_synthetic():
    """A vehicle at rest, its samples at --rate-hz."""
    global first_motors
    t0 = now_s()
    k = 0
    next_t = t0
    while True:
        now = now_s()
        if now - t0 >= args.duration or stop.is_set():
            break
        with lock:
            if first_motors is None and record["motors"]:
                first_motors = now
        if args.malformed and first_motors is not None and now - first_motors >= 1.0 and not record["sent_bad"]:
            send_malformed(args.malformed)
            if args.burst_done:
                open(args.burst_done, "w").close()
            next_t = now_s()
            continue
        silent = args.silent_after is not None and now - t0 >= args.silent_after
        if not silent:
            stamp = px4_us()
            w_sensor.write(imu(stamp))
            record["sent_imu"] += 1
            record["imu_stamps"].append(stamp)
            if k % odom_every == 0:
                w_odom.write(odom(stamp))
            if k % status_every == 0:
                send_status(stamp, now)
        k += 1
        next_t += period
        delay = next_t - now_s()
        if delay > 0:
            time.sleep(delay)
        else:
            next_t = now_s()


if link is not None:
    run_plant()
else:
    run_synthetic()

# Take what is still on its way: until nothing has come for half a second.
end = now_s()
while now_s() - end < 5.0:
    with lock:
        last = max([m[0] for m in record["motors"][-1:]] + [b[0] for b in record["heartbeats"][-1:]] + [end])
    if now_s() - last >= 0.5:
        break
    time.sleep(0.1)
with lock:
    json.dump(record, open(args.record, "w"))
