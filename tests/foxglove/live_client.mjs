// Connects to a running set's live view as Foxglove does — the
// @foxglove/ws-protocol client over `ws` — checks what it advertises,
// subscribes to every channel for SECONDS and decodes every message with
// Foxglove's decoders: OMG IDL/CDR with @foxglove/omgidl-parser and
// @foxglove/omgidl-serialization, the protobuf SceneUpdate with protobufjs
// from the advertised FileDescriptorSet, JSON with JSON.parse.
//
//   node live_client.mjs HOST:PORT SECONDS
//
// Prints one JSON object: the advertised channels, per topic the messages
// received and decoded, the sample-time span of the decoded estimates, the
// scene's entities and primitives, the processes seen on /latency. Exits 1
// (reasons on stderr) when a channel's schema does not parse or a message
// does not decode.

import { createRequire } from "node:module";
import { parseIDL } from "@foxglove/omgidl-parser";
import { MessageReader } from "@foxglove/omgidl-serialization";
import WebSocket from "ws";

const require = createRequire(import.meta.url);
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const [addr, seconds] = [process.argv[2], Number(process.argv[3] ?? "2")];
if (!addr) {
  console.error("usage: node live_client.mjs HOST:PORT SECONDS");
  process.exit(2);
}

const failures = [];
const out = { server: null, channels: [], topics: {}, estimate_span_s: null, scene: null, latency_processes: [], errors_seen: 0 };
const decoders = new Map(); // subscription id -> { topic, decode }
// The Foxglove SDK's server speaks the ws-protocol spec under the name
// `foxglove.sdk.v1` (the app offers it beside the older name).
const client = new FoxgloveClient({
  ws: new WebSocket(`ws://${addr}`, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]),
});

function decoderFor(ch) {
  if (ch.encoding === "cdr" && ch.schemaEncoding === "omgidl") {
    const reader = new MessageReader(ch.schemaName, parseIDL(ch.schema));
    return (bytes) => reader.readMessage(bytes);
  }
  if (ch.encoding === "protobuf" && ch.schemaEncoding === "protobuf") {
    const set = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, "base64"));
    const type = protobuf.Root.fromDescriptor(set).lookupType(ch.schemaName);
    return (bytes) => type.toObject(type.decode(bytes), { defaults: true, arrays: true });
  }
  if (ch.encoding === "json") {
    JSON.parse(ch.schema); // a JSON schema
    const text = new TextDecoder();
    return (bytes) => JSON.parse(text.decode(bytes));
  }
  throw new Error(`no Foxglove decoder for ${ch.encoding}/${ch.schemaEncoding}`);
}

const estimateTimes = [];
client.on("serverInfo", (info) => {
  out.server = { name: info.name, capabilities: info.capabilities };
});
client.on("advertise", (channels) => {
  for (const ch of channels) {
    out.channels.push({ topic: ch.topic, encoding: ch.encoding, schemaName: ch.schemaName, schemaEncoding: ch.schemaEncoding });
    let decode;
    try {
      decode = decoderFor(ch);
    } catch (e) {
      failures.push(`${ch.topic}: schema ${ch.schemaName} does not parse: ${e.message}`);
      continue;
    }
    out.topics[ch.topic] = { received: 0, decoded: 0 };
    decoders.set(client.subscribe(ch.id), { topic: ch.topic, decode });
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const d = decoders.get(subscriptionId);
  if (!d) return;
  const entry = out.topics[d.topic];
  entry.received += 1;
  let m;
  try {
    m = d.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  } catch (e) {
    if (failures.length < 20) failures.push(`${d.topic}: a message does not decode: ${e.message}`);
    return;
  }
  entry.decoded += 1;
  if (d.topic === "/state/estimate") estimateTimes.push(m.sample_time_s);
  if (d.topic === "/scene") {
    const s = (out.scene ??= { updates: 0, entities: {}, arrows: 0, spheres: 0, line_points: 0, terrain_triangles: 0 });
    s.updates += 1;
    for (const e of m.entities) {
      s.entities[e.id] = (s.entities[e.id] ?? 0) + 1;
      if (e.frame_id !== "world") failures.push(`scene entity ${e.id} in frame ${e.frame_id}`);
      s.arrows = Math.max(s.arrows, e.arrows.length || s.arrows);
      s.spheres += e.spheres.length;
      for (const l of e.lines) s.line_points = Math.max(s.line_points, l.points.length);
      for (const t of e.triangles) s.terrain_triangles = Math.max(s.terrain_triangles, t.indices.length / 3);
    }
  }
  if (d.topic === "/latency" && !out.latency_processes.includes(m.process)) out.latency_processes.push(m.process);
  if (d.topic === "/errors") out.errors_seen += 1;
});
client.on("error", (e) => failures.push(`client error: ${e?.message ?? e}`));

await new Promise((resolve) => setTimeout(resolve, seconds * 1000));
client.close();
if (estimateTimes.length > 0) {
  out.estimate_span_s = Math.max(...estimateTimes) - Math.min(...estimateTimes);
}
if (failures.length > 0) console.error(failures.join("\n"));
process.stdout.write(JSON.stringify(out) + "\n");
process.exitCode = failures.length > 0 ? 1 : 0;
