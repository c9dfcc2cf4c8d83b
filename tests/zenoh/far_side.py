#!/usr/bin/env python3
"""The far computer of rollo's two-computer test (tests/tests/gateway.rs).

Runs in its own mount namespace with a private /dev/shm, so only the TCP
link reaches the set. With eclipse-zenoh and examples/ground_station.py's
library it: tries the gateway with wrong and with no credentials, then with
good ones watches everything under rollo/**, asks the terrain, sends a path
command, sends pose fixes off the truth by a known offset, sends what the
allow-list forbids, rides out the gateway's death, and writes what it saw to
--out (JSON) for the Rust side to check against the set's own records.
"""

import argparse
import json
import struct
import sys
import time


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--connect", required=True)
    p.add_argument("--robot", default="rollo")
    p.add_argument("--user", required=True)
    p.add_argument("--password", required=True)
    p.add_argument("--library", required=True, help="folder of ground_station.py")
    p.add_argument("--duration", type=float, required=True, help="wall seconds to watch")
    p.add_argument("--out", required=True)
    p.add_argument("--map", required=True, help="a fitted map (.rmap) to send at 5 s")
    a = p.parse_args()
    sys.path.insert(0, a.library)
    import ground_station as gs
    import zenoh

    result = {}

    # The good credentials first, until the gateway is up (the set starts).
    t_open = time.monotonic()
    while True:
        try:
            session = gs.open_session(a.connect, a.user, a.password)
            robot = gs.Robot(session, a.robot, timeout=2.0)
            break
        except Exception:
            if time.monotonic() - t_open > 15:
                raise
            time.sleep(0.2)
    result["connected_after_s"] = time.monotonic() - t_open
    # Intruders: a wrong password, and no credentials at all.
    for name, user, password in [("wrong_password", a.user, a.password + "x"),
                                 ("no_credentials", None, None)]:
        entry = {"refused": False, "error": None}
        try:
            s = gs.open_session(a.connect, user, password)
            try:
                gs.query_one(s, f"rollo/{a.robot}/@topics", timeout=2.0)
            except Exception as e:  # no route to the gateway: refused
                entry["refused"], entry["error"] = True, repr(e)
            s.close()
        except Exception as e:
            entry["refused"], entry["error"] = True, repr(e)
        result[f"intruder_{name}"] = entry

    root = robot.root
    est = robot.layout(robot.out_type("state/estimate"))
    truth_l = robot.layout(robot.out_type("truth/state"))
    ref_l = robot.layout(robot.out_type("control/reference"))
    keys, estimates, latency = {}, [], []
    refs, truths, est_rows = [], [], []
    latest = {}

    def on_sample(sample):
        k = str(sample.key_expr)
        b = sample.payload.to_bytes()
        now = time.clock_gettime_ns(time.CLOCK_MONOTONIC)
        enc = str(sample.encoding)
        keys.setdefault(f"{k} {enc}", {"key": k, "encoding": enc, "count": 0})["count"] += 1
        if k == f"{root}/state/estimate":
            m = est.decode(b)
            estimates.append(b.hex())
            latency.append(now - m["header"]["publish_ns"])
            est_rows.append([m["sample_time_s"], *m["centre"], m["flags"]])
            latest["estimate"] = m
        elif k == f"{root}/truth/state":
            m = truth_l.decode(b)
            truths.append([m["sample_time_s"], *m["centre"]])
            latest["truth"] = m
        elif k == f"{root}/control/reference":
            m = ref_l.decode(b)
            refs.append([m["sample_time_s"], *m["value"]])

    sub = session.declare_subscriber(f"{root}/**", on_sample)

    def robot_time():
        e = latest.get("estimate")
        return e["sample_time_s"] if e else -1.0

    t_end = time.monotonic() + a.duration
    done = set()
    fixes_sent, fix_times = 0, []
    terrain = []
    fix_l = robot.layout("rollo.PositionFix.v1")
    while time.monotonic() < t_end:
        time.sleep(0.02)
        t = robot_time()
        if t >= 2.0 and "terrain" not in done:
            done.add("terrain")
            q_l = robot.layout("rollo.TerrainQuery.v1")
            a_l = robot.layout("rollo.TerrainAnswer.v2")
            for x, y in [(-0.5, -0.5), (1.0, 2.0), (3.0, -1.5)]:
                b = gs.query_one(session, f"{root}/terrain/jet",
                                 payload=q_l.encode({"x": x, "y": y, "radius": 0.25}))
                ans = a_l.decode(b)
                terrain.append({"x": x, "y": y, "status": ans["status"], "jet": ans["jet"]})
            # A query that is not one: an error reply, the gateway unhurt.
            try:
                gs.query_one(session, f"{root}/terrain/jet", payload=b"garbage")
                terrain.append({"garbage": "answered"})
            except RuntimeError as e:
                terrain.append({"garbage": str(e)})
        if t >= 2.0 and "path" not in done:
            done.add("path")
            start = round(t + 1.0, 3)
            session.put(robot.in_key("control/path"),
                        gs.circle_command(robot, 1.0, 0.0, 2.0, 0.5, start, command_id=7))
            result["path"] = {"start_time_s": start, "id": 7, "centre": [1.0, 0.0],
                              "radius": 2.0, "rate": 0.5}
        if t >= 2.0 and "forbidden" not in done:
            done.add("forbidden")
            # Thrust commands, wrench requests and IMU samples: never relayed
            # in. A well-formed rotor command of 99 N on every rotor, on the
            # inbound and the outbound keys.
            rotor = robot.layout(robot.out_type("actuators/rotors")).encode(
                {"sample_time_s": t, "thrust": [99.0] * 6})
            for k in ["in/actuators/rotors", "in/control/wrench", "in/sensors/imu",
                      "actuators/rotors", "control/wrench", "sensors/imu"]:
                for _ in range(20):
                    session.put(f"{root}/{k}", rotor)
            result["forbidden_sent"] = 6 * 20
        if 4.0 <= t < 4.6 and "truth" in latest:
            # 20 Hz, at the true centre carried forward to the robot's time
            # (the relayed truth is up to 20 ms old and the robot rolls at
            # 5 m/s), 5 cm standard deviation: a slow remote pose source.
            if not fix_times or t - fix_times[-1] >= 0.05:
                tr = latest["truth"]
                dt = t - tr["sample_time_s"]
                c = tr["centre"]
                v = tr["contact_velocity"]
                session.put(robot.in_key("sensors/position"), fix_l.encode({
                    "sample_time_s": t,
                    "position": [c[0] + v[0] * dt, c[1] + v[1] * dt, c[2]],
                    "orientation": [1.0, 0.0, 0.0, 0.0],
                    "position_std_m": 0.05,
                    "orientation_std_rad": 0.0,
                    "has_orientation": 0,
                }))
                fixes_sent += 1
                fix_times.append(t)
        if t >= 5.0 and "map" not in done:
            done.add("map")
            # Not a map first (refused), then the map.
            session.put(robot.in_key("terrain/map"), b"RMAP but not really")
            with open(a.map, "rb") as f:
                session.put(robot.in_key("terrain/map"), f.read())
        if t >= 6.0 and "terrain_after_map" not in done:
            done.add("terrain_after_map")
            q_l = robot.layout("rollo.TerrainQuery.v1")
            a_l = robot.layout("rollo.TerrainAnswer.v2")
            b = gs.query_one(session, f"{root}/terrain/jet",
                             payload=q_l.encode({"x": 1.0, "y": 2.0, "radius": 0.25}))
            ans = a_l.decode(b)
            result["terrain_after_map"] = {"status": ans["status"], "jet": ans["jet"],
                                           "height_std_m": ans["height_std_m"]}
        if "bad_fix" not in done and t >= 2.5:
            done.add("bad_fix")
            session.put(robot.in_key("sensors/position"), fix_l.encode({
                "sample_time_s": t, "position": [float("nan"), 0.0, 0.0],
                "orientation": [1.0, 0.0, 0.0, 0.0], "position_std_m": 0.001}))
    sub.undeclare()
    session.close()
    lat = sorted(latency)
    result.update({
        "keys": keys,
        "estimates": estimates,
        "estimate_rows": est_rows,
        "truths": truths,
        "references": refs,
        "terrain": terrain,
        "fixes_sent": fixes_sent,
        "fix_window": [fix_times[0], fix_times[-1]] if fix_times else None,
        "latency_p50_us": lat[len(lat) // 2] / 1e3 if lat else None,
        "latency_p99_us": lat[int(len(lat) * 0.99)] / 1e3 if lat else None,
        "dev_shm": sorted(__import__("os").listdir("/dev/shm")),
    })
    with open(a.out, "w") as f:
        json.dump(result, f)


if __name__ == "__main__":
    main()
