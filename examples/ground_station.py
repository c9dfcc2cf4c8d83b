#!/usr/bin/env python3
# /// script
# requires-python = ">=3.11"
# dependencies = ["eclipse-zenoh>=1.10,<1.11"]
# ///
"""A rollo ground station over Zenoh: watch the robot live, send it a new path.

Needs only the `eclipse-zenoh` package from PyPI (1.10):

    python3 -m venv .venv && .venv/bin/pip install "eclipse-zenoh>=1.10,<1.11"
    .venv/bin/python examples/ground_station.py --connect tcp/127.0.0.1:7447
    .venv/bin/python examples/ground_station.py --circle 0,0,3,0.5 --start-in 1

or, with uv (which reads the header's inline dependencies),
`uv run examples/ground_station.py --connect tcp/127.0.0.1:7447`.

It asks the robot's gateway what it relays (`rollo/{robot}/@topics`), reads
each message type's layout from its schema key (`rollo/{robot}/@schema/{type}`,
OMG IDL) and decodes the CDR payloads by that layout: nothing here is
compiled against rollo's types. `--circle cx,cy,r,rate` sends a path command
(`rollo.PathCommand.v1`, encoded by its schema) that the controller takes at
the robot's sample time + `--start-in` seconds.

The module is also a small library (IDL parsing, CDR decoding and encoding,
the session) for other programs: rollo's own two-computer test uses it.
"""

import argparse
import json
import math
import re
import struct
import sys
import time

CDR_LE = bytes([0x00, 0x01, 0x00, 0x00])
PRIMITIVES = {
    "double": ("d", 8),
    "float": ("f", 4),
    "uint64": ("Q", 8),
    "int64": ("q", 8),
    "uint32": ("I", 4),
    "int32": ("i", 4),
    "uint16": ("H", 2),
    "int16": ("h", 2),
    "uint8": ("B", 1),
    "int8": ("b", 1),
    "octet": ("B", 1),
    "boolean": ("?", 1),
}


class IdlError(ValueError):
    """A schema this reader cannot read (names the line)."""


def parse_idl(text):
    """Parses `module m { struct S { type name; type name[N]; ... }; ... };`.

    Returns {struct name: [(field, type, length or 0)]} in declaration order.
    """
    structs = {}
    current = None
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("//")[0].strip()
        if not line or line.startswith("module") or line in ("};", "}"):
            if line in ("};", "}"):
                current = None
            continue
        m = re.fullmatch(r"struct\s+(\w+)\s*\{", line)
        if m:
            current = m.group(1)
            structs[current] = []
            continue
        m = re.fullmatch(r"(\w+)\s+(\w+)(?:\[(\d+)\])?\s*;", line)
        if m and current is not None:
            structs[current].append((m.group(2), m.group(1), int(m.group(3) or 0)))
            continue
        raise IdlError(f"schema line {n}: cannot read `{line}`")
    return structs


class Layout:
    """A message type's layout from its IDL: decode and encode CDR (LE)."""

    def __init__(self, type_name, idl_text):
        self.type_name = type_name
        self.structs = parse_idl(idl_text)
        # rollo.StateEstimate.v2 -> StateEstimate
        self.root = type_name.split(".")[1] if "." in type_name else type_name
        if self.root not in self.structs:
            raise IdlError(f"{type_name}: no struct {self.root} in its schema")

    def _walk_decode(self, name, data, at):
        out = {}
        for field, ty, n in self.structs[name]:
            count = n or 1
            values = []
            for _ in range(count):
                if ty in PRIMITIVES:
                    code, size = PRIMITIVES[ty]
                    at += (-at) % size  # CDR aligns to the primitive's size
                    values.append(struct.unpack_from("<" + code, data, 4 + at)[0])
                    at += size
                elif ty in self.structs:
                    v, at = self._walk_decode(ty, data, at)
                    values.append(v)
                else:
                    raise IdlError(f"{self.type_name}: unknown type {ty}")
            out[field] = values if n else values[0]
        return out, at

    def decode(self, payload):
        """The message of a CDR payload, as a dict."""
        if payload[:4] != CDR_LE:
            raise ValueError("not little-endian plain CDR")
        v, _ = self._walk_decode(self.root, payload, 0)
        return v

    def _walk_encode(self, name, value, out):
        for field, ty, n in self.structs[name]:
            items = value.get(field, [0] * n if n else 0)
            for item in items if n else [items]:
                if ty in PRIMITIVES:
                    code, size = PRIMITIVES[ty]
                    out.extend(b"\0" * ((-len(out)) % size))
                    out.extend(struct.pack("<" + code, item))
                else:
                    self._walk_encode(ty, item or {}, out)

    def encode(self, value):
        """The CDR payload of a dict (missing fields are zero)."""
        out = bytearray()
        self._walk_encode(self.root, value, out)
        return CDR_LE + bytes(out)


def open_session(connect, user=None, password=None):
    """A Zenoh client session to the robot's gateway (no scouting)."""
    try:
        import zenoh
    except ModuleNotFoundError:
        sys.exit(
            f"ground_station.py needs PyPI eclipse-zenoh 1.10, which {sys.executable} does not have. Either\n"
            '  python3 -m venv .venv && .venv/bin/pip install "eclipse-zenoh>=1.10,<1.11"\n'
            "  .venv/bin/python examples/ground_station.py --connect tcp/127.0.0.1:7447\n"
            "or, with uv (which reads this file's inline dependencies):\n"
            "  uv run examples/ground_station.py --connect tcp/127.0.0.1:7447"
        )

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # The link is the network, never this machine's shared memory.
    conf.insert_json5("transport/shared_memory/enabled", "false")
    if user is not None:
        conf.insert_json5(
            "transport/auth/usrpwd", json.dumps({"user": user, "password": password})
        )
    return zenoh.open(conf)


def query_one(session, key, payload=None, timeout=5.0):
    """The first good reply to a query, as bytes; raises on an error reply or none."""
    kwargs = {"timeout": timeout}
    if payload is not None:
        kwargs["payload"] = payload
    for reply in session.get(key, **kwargs):
        if reply.ok is not None:
            return reply.ok.payload.to_bytes()
        raise RuntimeError(f"{key}: {reply.err.payload.to_string()}")
    raise TimeoutError(f"{key}: no answer within {timeout} s")


class Robot:
    """What the robot's gateway relays, with each type's layout."""

    def __init__(self, session, robot="rollo", timeout=5.0):
        self.session = session
        self.root = f"rollo/{robot}"
        self.about = json.loads(query_one(session, f"{self.root}/@topics", timeout=timeout))
        self.layouts = {}
        for entry in self.about["out"] + self.about["in"]:
            self.layout(entry["type"])

    def layout(self, type_name):
        if type_name not in self.layouts and not type_name.endswith("MapFile.v1"):
            idl = query_one(self.session, f"{self.root}/@schema/{type_name}").decode()
            self.layouts[type_name] = Layout(type_name, idl)
        return self.layouts.get(type_name)

    def out_type(self, topic):
        return next(e["type"] for e in self.about["out"] if e["topic"] == topic)

    def in_key(self, topic):
        return next(e["key"] for e in self.about["in"] if e["topic"] == topic)


def circle_command(robot, cx, cy, radius, rate, start_time_s, command_id=1, phase=0.0):
    """A path command for a circle (`rollo.PathCommand.v1`, kind 1)."""
    layout = robot.layout("rollo.PathCommand.v1")
    return layout.encode(
        {
            "start_time_s": start_time_s,
            "kind": 1,
            "command_id": command_id,
            "parameters": [cx, cy, radius, rate, phase, 0.0],
        }
    )


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="the gateway's endpoint")
    p.add_argument("--robot", default="rollo", help="the robot's name (gateway.robot)")
    p.add_argument("--user", help="user name, when the gateway asks for credentials")
    p.add_argument("--password", help="password (with --user)")
    p.add_argument("--duration", type=float, default=0.0, help="seconds to watch (0: until Ctrl-C)")
    p.add_argument("--every", type=float, default=0.5, help="seconds between printed lines")
    p.add_argument("--circle", help="send a circle: cx,cy,r,rate (m, m, m, rad/s)")
    p.add_argument("--start-in", type=float, default=1.0, help="circle start: robot time + this (s)")
    p.add_argument("--json", action="store_true", help="print one JSON object per line")
    a = p.parse_args(argv)

    session = open_session(a.connect, a.user, a.password)
    robot = Robot(session, a.robot)
    est_layout = robot.layout(robot.out_type("state/estimate"))
    ref_type = next((e["type"] for e in robot.about["out"] if e["topic"] == "control/reference"), None)
    ref_layout = robot.layout(ref_type) if ref_type else None
    latest = {}

    def on_estimate(sample):
        latest["estimate"] = est_layout.decode(sample.payload.to_bytes())

    def on_reference(sample):
        latest["reference"] = ref_layout.decode(sample.payload.to_bytes())

    subs = [session.declare_subscriber(f"{robot.root}/state/estimate", on_estimate)]
    if ref_layout:
        subs.append(session.declare_subscriber(f"{robot.root}/control/reference", on_reference))
    if not a.json:
        print(f"connected to {a.connect}; robot `{a.robot}` relays "
              + ", ".join(e["topic"] for e in robot.about["out"]))
    sent = False
    t_end = time.monotonic() + a.duration if a.duration > 0 else math.inf
    try:
        while time.monotonic() < t_end:
            time.sleep(a.every)
            e, r = latest.get("estimate"), latest.get("reference")
            if e is None:
                continue
            if a.circle and not sent:
                cx, cy, rad, rate = (float(v) for v in a.circle.split(","))
                start = e["sample_time_s"] + a.start_in
                session.put(robot.in_key("control/path"),
                            circle_command(robot, cx, cy, rad, rate, start))
                sent = True
                if not a.json:
                    print(f"sent a circle centre ({cx}, {cy}) radius {rad} m at {rate} rad/s, "
                          f"from t = {start:.3f} s")
            line = {
                "t": e["sample_time_s"],
                "contact": e["contact"][:2],
                "psi": e["psi"],
                "valid": e["flags"] & 7 == 7,
            }
            if r is not None:
                line["target"] = r["value"][:2]
                line["error"] = [r["value"][k] - e["contact"][k] for k in range(2)]
            if a.json:
                print(json.dumps(line), flush=True)
            else:
                tgt = line.get("target")
                print(f"t {line['t']:8.3f} s  contact ({line['contact'][0]:+.3f}, "
                      f"{line['contact'][1]:+.3f}) m"
                      + (f"  target ({tgt[0]:+.3f}, {tgt[1]:+.3f}) m" if tgt else "")
                      + ("" if line["valid"] else "  [estimate not valid]"), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        for s in subs:
            s.undeclare()
        session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
