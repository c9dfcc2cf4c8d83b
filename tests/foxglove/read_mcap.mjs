// Reads an MCAP recording as Foxglove does: @mcap/core's indexed reader
// (the summary, the chunk indexes, the CRCs), every schema parsed by
// @foxglove/omgidl-parser, every message decoded by
// @foxglove/omgidl-serialization's MessageReader for its channel's schema.
//
//   node read_mcap.mjs FILE.mcap
//
// Prints one JSON object on stdout: per topic the schema name, the number
// of messages and how many decoded, and, for the topics the system test
// compares with the run's CSV files, the decoded values it needs. Exits 1
// (with the reason on stderr) when any schema does not parse or any message
// does not decode.

import { open } from "node:fs/promises";
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { parseIDL } from "@foxglove/omgidl-parser";
import { MessageReader } from "@foxglove/omgidl-serialization";

const file = process.argv[2];
if (!file) {
  console.error("usage: node read_mcap.mjs FILE.mcap");
  process.exit(2);
}

const handle = await open(file, "r");
const size = (await handle.stat()).size;
const readable = {
  size: async () => BigInt(size),
  read: async (offset, length) => {
    const buf = new Uint8Array(Number(length));
    await handle.read(buf, 0, Number(length), Number(offset));
    return buf;
  },
};

const reader = await McapIndexedReader.Initialize({ readable });
const out = { library: "@mcap/core McapIndexedReader", profile: reader.header.profile, topics: {} };
const decoders = new Map();
const failures = [];
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  const entry = {
    schema: schema?.name ?? null,
    schema_encoding: schema?.encoding ?? null,
    message_encoding: channel.messageEncoding,
    messages: 0,
    decoded: 0,
  };
  out.topics[channel.topic] = entry;
  try {
    if (!schema || schema.encoding !== "omgidl" || channel.messageEncoding !== "cdr") {
      throw new Error(`not an omgidl/cdr channel: ${schema?.encoding}/${channel.messageEncoding}`);
    }
    const definitions = parseIDL(new TextDecoder().decode(schema.data));
    decoders.set(id, new MessageReader(schema.name, definitions));
  } catch (e) {
    failures.push(`${channel.topic}: schema ${schema?.name} does not parse: ${e.message}`);
  }
}

// The values the system test compares with truth.csv, estimates.csv and
// the rotor commands.
const keep = {
  "truth/state": (m) => [m.sample_time_s, ...m.centre, ...m.orientation, ...m.omega, ...m.contact_velocity],
  "state/estimate": (m) => [m.sample_time_s, ...m.centre, ...m.orientation, ...m.omega, ...m.contact_velocity],
  "actuators/rotors": (m) => [Number(m.header.seq), ...m.thrust],
};
const kept = {};
for await (const message of reader.readMessages()) {
  const channel = reader.channelsById.get(message.channelId);
  const entry = out.topics[channel.topic];
  entry.messages += 1;
  const decoder = decoders.get(message.channelId);
  if (!decoder) continue;
  let m;
  try {
    m = decoder.readMessage(message.data);
  } catch (e) {
    if (failures.length < 20) failures.push(`${channel.topic}: message ${entry.messages} does not decode: ${e.message}`);
    continue;
  }
  entry.decoded += 1;
  const suffix = Object.keys(keep).find((k) => channel.topic.endsWith("/" + k));
  if (suffix) {
    (kept[suffix] ??= []).push(keep[suffix](m));
  }
}
out.values = kept;

// The summary's statistics against what was read, and the stream reader
// (a player reading the file front to back) over the same bytes.
out.summary_message_count = Number(reader.statistics?.messageCount ?? -1n);
const stream = new McapStreamReader({ validateCrcs: true });
const bytes = new Uint8Array(size);
await handle.read(bytes, 0, size, 0);
stream.append(bytes);
let streamed = 0;
for (let r; (r = stream.nextRecord()); ) {
  if (r.type === "Message") streamed += 1;
}
out.stream_reader_messages = streamed;
out.stream_reader_done = stream.done();
await handle.close();

if (failures.length > 0) {
  console.error(failures.join("\n"));
}
// exitCode, not exit(): exit() would cut a piped stdout short.
process.stdout.write(JSON.stringify(out, (_, v) => (typeof v === "bigint" ? Number(v) : v)) + "\n");
process.exitCode = failures.length > 0 ? 1 : 0;
