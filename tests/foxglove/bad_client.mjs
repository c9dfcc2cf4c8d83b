// Bad input to a running set's live view, then a good client:
//
// 1. a WebSocket client offering no protocol the server speaks (refused);
// 2. a client that sends garbage text, an unknown op, a subscription to a
//    channel that does not exist, binary garbage and a client-publish
//    advertisement the server does not offer (answered with status
//    messages or a closed connection, never a crash);
// 3. raw TCP connections cut mid-handshake and mid-frame;
// 4. a fresh @foxglove/ws-protocol client that must still receive and
//    decode estimates.
//
//   node bad_client.mjs HOST:PORT
//
// Prints one JSON object with what happened at each step.

import net from "node:net";
import { createRequire } from "node:module";
import { parseIDL } from "@foxglove/omgidl-parser";
import { MessageReader } from "@foxglove/omgidl-serialization";
import WebSocket from "ws";

const require = createRequire(import.meta.url);
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const addr = process.argv[2];
const [host, port] = [addr.slice(0, addr.lastIndexOf(":")), Number(addr.slice(addr.lastIndexOf(":") + 1))];
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const out = {};

// 1. No protocol the server speaks.
out.wrong_protocol = await new Promise((resolve) => {
  const ws = new WebSocket(`ws://${addr}`, ["not.a.protocol"]);
  ws.on("open", () => {
    ws.close();
    resolve("accepted");
  });
  ws.on("error", (e) => resolve(`refused: ${e.message}`));
});

// 2. Garbage on an open connection.
out.garbage = await new Promise((resolve) => {
  const ws = new WebSocket(`ws://${addr}`, ["foxglove.sdk.v1"]);
  const seen = { statuses: [], closed: null, server_info: false };
  ws.on("message", (data, isBinary) => {
    if (isBinary) return;
    const m = JSON.parse(data.toString());
    if (m.op === "serverInfo") seen.server_info = true;
    if (m.op === "status") seen.statuses.push({ level: m.level, message: m.message });
  });
  ws.on("close", (code) => {
    seen.closed = code;
  });
  ws.on("error", () => {});
  ws.on("open", async () => {
    ws.send("garbage{");
    ws.send(JSON.stringify({ op: "nonsense" }));
    ws.send(JSON.stringify({ op: "subscribe", subscriptions: [{ id: 1, channelId: 999999 }] }));
    ws.send(Buffer.from([0xff, 0x01, 0x02, 0x03]));
    ws.send(
      JSON.stringify({
        op: "advertise",
        channels: [{ id: 1, topic: "/actuators/rotors", encoding: "cdr", schemaName: "rollo::RotorCommand" }],
      }),
    );
    ws.send(Buffer.concat([Buffer.from([0x01]), Buffer.alloc(4), Buffer.from("thrust!")]));
    await sleep(500);
    ws.terminate();
    resolve(seen);
  });
});

// 3. Cut mid-handshake and mid-frame.
async function cut(bytes) {
  await new Promise((resolve) => {
    const s = net.connect(port, host, () => {
      s.write(bytes);
      setTimeout(() => {
        s.destroy();
        resolve();
      }, 100);
    });
    s.on("error", resolve);
  });
}
await cut("GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\n");
await cut(
  "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n" +
    "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n" +
    "Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n" +
    "\x81\xfe\x10",
);
out.cuts = 2;

// 4. A good client afterwards.
const decoded = await new Promise((resolve) => {
  const client = new FoxgloveClient({ ws: new WebSocket(`ws://${addr}`, ["foxglove.sdk.v1"]) });
  let reader = null;
  let sub = null;
  let n = 0;
  client.on("advertise", (channels) => {
    const ch = channels.find((c) => c.topic === "/state/estimate");
    if (ch && sub === null) {
      reader = new MessageReader(ch.schemaName, parseIDL(ch.schema));
      sub = client.subscribe(ch.id);
    }
  });
  client.on("message", ({ subscriptionId, data }) => {
    if (subscriptionId === sub) {
      const m = reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
      if (Number.isFinite(m.sample_time_s)) n += 1;
    }
  });
  client.on("error", () => {});
  setTimeout(() => {
    client.close();
    resolve(n);
  }, 1000);
});
out.estimates_after = decoded;
process.stdout.write(JSON.stringify(out) + "\n");
