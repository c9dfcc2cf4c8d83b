#!/usr/bin/env python3
# /// script
# requires-python = ">=3.11"
# dependencies = ["iceoryx2==0.10.0"]
# ///
"""A replacement estimator for the rollo set, in Python, on iceoryx2 from PyPI.

It speaks the estimator contract of `interfaces/src/lib.rs` and nothing else:
it subscribes to `{prefix}/sensors/imu` (woken by its event service) and
`{prefix}/sensors/position`, and publishes `rollo.StateEstimate.v2` on
`{prefix}/state/estimate`, notifying that service's event (which wakes a
lockstep controller). The estimate: orientation from the gyro between pose
fixes and from each fix; ω = R(q)·gyro; the contact point under the fixed
centre (Newton on r_C + R n(r_C) = r_P over the run's Gaussian-bump or plane
terrain), dead-reckoned between fixes with the rolling constraint.

    python3 estimators/python/rollo_estimator.py RUN.toml [--id 2]

RUN.toml is the run file `rollo up` writes into its output folder. It needs
PyPI `iceoryx2` 0.10.0 (the one package; the header above declares it, so
`uv run estimators/python/rollo_estimator.py RUN.toml` or `pipx run ...`
provisions it by itself), or a virtual environment:

    python3 -m venv .venv && .venv/bin/pip install iceoryx2==0.10.0
    .venv/bin/python estimators/python/rollo_estimator.py RUN.toml
"""

import argparse
import ctypes
import math
import signal
import sys
import time
import tomllib

try:
    import iceoryx2 as iox2
except ModuleNotFoundError:
    sys.exit(
        f"rollo_estimator.py needs PyPI iceoryx2 0.10.0, which {sys.executable} does not have. Either\n"
        "  python3 -m venv .venv && .venv/bin/pip install iceoryx2==0.10.0\n"
        "  .venv/bin/python estimators/python/rollo_estimator.py RUN.toml\n"
        "or, with uv (which reads this file's inline dependencies):\n"
        "  uv run estimators/python/rollo_estimator.py RUN.toml"
    )


class Header(ctypes.Structure):
    """rollo.Header.v1: seq (sequence number), publish time, origin sensor time (ns, CLOCK_MONOTONIC)."""

    _fields_ = [("seq", ctypes.c_uint64), ("publish_ns", ctypes.c_uint64), ("origin_ns", ctypes.c_uint64)]


def _f64s(n):
    return ctypes.c_double * n


class ImuSample(ctypes.Structure):
    """rollo.ImuSample.v1: gyro (rad/s) and specific force (m/s²), body frame."""

    _fields_ = [("header", Header), ("sample_time_s", ctypes.c_double), ("gyro", _f64s(3)), ("accel", _f64s(3))]

    @staticmethod
    def type_name():
        return "rollo.ImuSample.v1"


class PositionFix(ctypes.Structure):
    """rollo.PositionFix.v1: centre (m, inertial), orientation [w, x, y, z]."""

    _fields_ = [
        ("header", Header),
        ("sample_time_s", ctypes.c_double),
        ("position", _f64s(3)),
        ("orientation", _f64s(4)),
        ("position_std_m", ctypes.c_double),
        ("orientation_std_rad", ctypes.c_double),
        ("has_orientation", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name():
        return "rollo.PositionFix.v1"


class StateEstimate(ctypes.Structure):
    """rollo.StateEstimate.v2: the estimator contract (see interfaces/src/lib.rs)."""

    _fields_ = [
        ("header", Header),
        ("sample_time_s", ctypes.c_double),
        ("contact", _f64s(3)),
        ("centre", _f64s(3)),
        ("orientation", _f64s(4)),
        ("omega", _f64s(3)),
        ("contact_velocity", _f64s(2)),
        ("psi", ctypes.c_double),
        ("position_variance", _f64s(3)),
        ("orientation_variance", _f64s(3)),
        ("omega_variance", _f64s(3)),
        ("covariance", _f64s(25)),
        ("gyro_bias", _f64s(3)),
        ("accel_bias", _f64s(3)),
        ("flags", ctypes.c_uint32),
        ("estimator_id", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name():
        return "rollo.StateEstimate.v2"


ALL_VALID = 1 | 2 | 4


# --- quaternions [w, x, y, z] ------------------------------------------------
def qmul(a, b):
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def qexp(v):
    ang = math.sqrt(sum(c * c for c in v))
    if ang < 1e-300:
        return (1.0, 0.0, 0.0, 0.0)
    s = math.sin(0.5 * ang) / ang
    return (math.cos(0.5 * ang), v[0] * s, v[1] * s, v[2] * s)


def qrot(q, v):
    p = qmul(qmul(q, (0.0, *v)), (q[0], -q[1], -q[2], -q[3]))
    return p[1:]


def qnorm(q):
    n = math.sqrt(sum(c * c for c in q))
    return tuple(c / n for c in q)


# --- the terrain of the run ---------------------------------------------------
class Terrain:
    """Height field h(x, y) with gradient, for the run's terrain kinds."""

    def __init__(self, cfg):
        self.kind = cfg["kind"]
        self.cfg = cfg

    def grad(self, x, y):
        c = self.cfg
        if self.kind == "gaussian-bumps":
            hx = hy = 0.0
            for b in c["bumps"]:
                u, v, w2 = x - b.get("x0", 0.0), y - b.get("y0", 0.0), b["width"] ** 2
                g = b["amplitude"] * math.exp(b.get("offset", 0.0) - (u * u + v * v) / w2)
                hx += -2.0 * u / w2 * g
                hy += -2.0 * v / w2 * g
            return hx, hy
        if self.kind == "inclined-plane":
            return c["slope_x"], c["slope_y"]
        if self.kind == "plane":
            return 0.0, 0.0
        if self.kind == "sinusoidal-hills":
            kx, ky = 2 * math.pi / c["wavelength_x"], 2 * math.pi / c["wavelength_y"]
            sx, cx = math.sin(kx * x + c.get("phase_x", 0.0)), math.cos(kx * x + c.get("phase_x", 0.0))
            sy, cy = math.sin(ky * y + c.get("phase_y", 0.0)), math.cos(ky * y + c.get("phase_y", 0.0))
            return c["amplitude"] * kx * cx * sy, c["amplitude"] * ky * sx * cy
        raise ValueError(f"terrain kind {self.kind!r} is not supported by this estimator")

    def height(self, x, y):
        c = self.cfg
        if self.kind == "gaussian-bumps":
            return sum(
                b["amplitude"] * math.exp(b.get("offset", 0.0) - ((x - b.get("x0", 0.0)) ** 2 + (y - b.get("y0", 0.0)) ** 2) / b["width"] ** 2)
                for b in c["bumps"]
            )
        if self.kind == "inclined-plane":
            return c["height"] + c["slope_x"] * x + c["slope_y"] * y
        if self.kind == "plane":
            return c["height"]
        kx, ky = 2 * math.pi / c["wavelength_x"], 2 * math.pi / c["wavelength_y"]
        return c["amplitude"] * math.sin(kx * x + c.get("phase_x", 0.0)) * math.sin(ky * y + c.get("phase_y", 0.0))

    def normal(self, x, y):
        hx, hy = self.grad(x, y)
        n = math.sqrt(hx * hx + hy * hy + 1.0)
        return (-hx / n, -hy / n, 1.0 / n)

    def contact_under(self, p, radius):
        """The contact point whose centre is p: fixed-point iteration on x = p − R n(x)."""
        x, y = p[0], p[1]
        for _ in range(50):
            n = self.normal(x, y)
            nx, ny = p[0] - radius * n[0], p[1] - radius * n[1]
            if abs(nx - x) + abs(ny - y) < 1e-13:
                x, y = nx, ny
                break
            x, y = nx, ny
        return x, y


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="the run file rollo up wrote (RUN.toml)")
    ap.add_argument("--id", type=int, default=2, help="estimator_id to publish")
    args = ap.parse_args()
    with open(args.run, "rb") as f:
        run = tomllib.load(f)
    prefix = run["prefix"]
    scn = run["scenario"]
    radius = scn["radius"]
    terrain = Terrain(scn["terrain"])

    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.update(now=True))
    signal.signal(signal.SIGINT, lambda *_: stop.update(now=True))

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    config = iox2.config.global_config()
    domain = "".join(c if (c.isalnum() or c == "-") else "_" for c in prefix) + "_"
    config.global_cfg.prefix = iox2.FileName.new(domain)
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)

    def pubsub(topic, t):
        return (
            node.service_builder(iox2.ServiceName.new(f"{prefix}/{topic}"))
            .publish_subscribe(t)
            .history_size(1)
            .subscriber_max_buffer_size(256)
            .max_publishers(4)
            .max_subscribers(8)
            .max_nodes(16)
            .enable_safe_overflow(True)
            .open_or_create()
        )

    def event(topic):
        return (
            node.service_builder(iox2.ServiceName.new(f"{prefix}/{topic}"))
            .event()
            .max_notifiers(4)
            .max_listeners(8)
            .max_nodes(16)
            .open_or_create()
        )

    imu_sub = pubsub("sensors/imu", ImuSample).subscriber_builder().create()
    fix_sub = pubsub("sensors/position", PositionFix).subscriber_builder().create()
    est_pub = pubsub("state/estimate", StateEstimate).publisher_builder().create()
    imu_listener = event("sensors/imu").listener_builder().create()
    est_notifier = event("state/estimate").notifier_builder().create()
    print(f"READY python-estimator {prefix}", flush=True)

    # The run's start (the scenario's initial contact point and roll, pitch,
    # yaw as nalgebra's from_euler_angles: Rz(yaw) Ry(pitch) Rx(roll)): the
    # state of the samples that come before the first fix, which are
    # answered like the others.
    r, p, y = scn["orientation0"]
    start_q = qmul(
        qmul((math.cos(y / 2), 0.0, 0.0, math.sin(y / 2)), (math.cos(p / 2), 0.0, math.sin(p / 2), 0.0)),
        (math.cos(r / 2), math.sin(r / 2), 0.0, 0.0),
    )
    start_contact = (scn["x0"], scn["y0"])

    fixes = {}
    state = None  # (t, contact_xy, q, gyro, psi)
    seq = 0
    wait_failures = 0
    while not stop["now"]:
        # Woken by the IMU event alone, no timeout: a notification that
        # comes while the subscribers are drained stays in the listener, so
        # none is lost. A signal interrupts the wait (InterruptSignal); the
        # loop's test then sees the stop its handler set.
        try:
            list(imu_listener.blocking_wait())
            wait_failures = 0
        except iox2.ListenerWaitError as e:
            if "InterruptSignal" in str(e):
                continue
            wait_failures += 1
            print(f"python-estimator: waiting for the IMU event failed: {e} ({wait_failures} in a row)", file=sys.stderr, flush=True)
            if wait_failures >= 10:
                print("python-estimator: stopping: the IMU event cannot be waited on", file=sys.stderr, flush=True)
                return 1
            continue
        while True:
            s = fix_sub.receive()
            if s is None:
                break
            f = s.payload().contents
            fixes[f.header.origin_ns] = (tuple(f.position), tuple(f.orientation), f.has_orientation)
            if len(fixes) > 8:
                fixes.pop(next(iter(fixes)))
        while True:
            s = imu_sub.receive()
            if s is None:
                break
            imu = s.payload().contents
            gyro = tuple(imu.gyro)
            t = imu.sample_time_s
            fix = fixes.pop(imu.header.origin_ns, None)
            if state is None:
                q, contact = start_q, start_contact
                if fix is not None:
                    contact = terrain.contact_under(fix[0], radius)
                    if fix[2] == 1:
                        q = qnorm(fix[1])
                psi = 0.0
            else:
                t0, contact, q, g0, psi = state
                dt = t - t0
                w0 = qrot(q, g0)
                q = qnorm(qmul(q, qexp(tuple(0.5 * (a + b) * dt for a, b in zip(g0, gyro)))))
                w1 = qrot(q, gyro)
                n = terrain.normal(*contact)
                # rolling: the centre moves at R ω × n; the contact follows it
                w = tuple(0.5 * (a + b) for a, b in zip(w0, w1))
                vx = radius * (w[1] * n[2] - w[2] * n[1])
                vy = radius * (w[2] * n[0] - w[0] * n[2])
                contact = (contact[0] + vx * dt, contact[1] + vy * dt)
                psi += sum(a * b for a, b in zip(n, w)) * dt
                if fix is not None:
                    contact = terrain.contact_under(fix[0], radius)
                    if fix[2] == 1:
                        q = qnorm(fix[1])
            omega = qrot(q, gyro)
            n = terrain.normal(*contact)
            z = terrain.height(*contact)
            state = (t, contact, q, gyro, psi)
            seq += 1
            now = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
            e = StateEstimate()
            e.header = Header(seq, now, imu.header.origin_ns)
            e.sample_time_s = t
            e.contact[:] = [contact[0], contact[1], z]
            e.centre[:] = [contact[0] + radius * n[0], contact[1] + radius * n[1], z + radius * n[2]]
            e.orientation[:] = list(q)
            e.omega[:] = list(omega)
            vx = radius * (omega[1] * n[2] - omega[2] * n[1])
            vy = radius * (omega[2] * n[0] - omega[0] * n[2])
            e.contact_velocity[:] = [vx, vy]
            e.psi = psi
            e.flags = ALL_VALID
            e.estimator_id = args.id
            sample = est_pub.loan_uninit()
            sample = sample.write_payload(e)
            sample.send()
            est_notifier.notify()
    print(f"python-estimator published {seq} estimates", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
