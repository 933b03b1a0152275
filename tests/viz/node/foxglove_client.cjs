// A Foxglove client of the kind older viewers are built on: @foxglove/ws-protocol's
// FoxgloveClient, offering its own subprotocol (foxglove.websocket.v1) over the `ws` package.
// Usage: node foxglove_client.cjs URL TIMEOUT_S
// Subscribes to every advertised channel and prints one JSON object on stdout:
// {"subprotocol", "serverInfo", "channels": {topic: schemaName}, "messages": {topic: decoded},
//  "errors": [...]} once every channel has a message and /plan has a line of more than two
// points, or at the timeout (exit status 1), or when the connection fails (exit status 2).
"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const { WebSocket } = require("ws");

const [url, timeoutS] = process.argv.slice(2);
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const result = { subprotocol: null, serverInfo: null, channels: {}, messages: {}, errors: [] };
const topics = new Map();  // subscription id -> topic
const decoder = new TextDecoder();

function finish(status) {
  process.stdout.write(JSON.stringify(result) + "\n");
  ws.close();
  process.exit(status);
}

function done() {
  const plan = result.messages["/plan"];
  const points = plan?.entities?.[0]?.lines?.[0]?.points ?? [];
  const all = Object.keys(result.channels).every((topic) => topic in result.messages);
  return Object.keys(result.channels).length > 0 && all && points.length > 2;
}

setTimeout(() => finish(1), Number(timeoutS) * 1000);
client.on("open", () => { result.subprotocol = ws.protocol; });
client.on("error", (error) => { result.errors.push(String(error?.message ?? error)); });
client.on("close", () => finish(2));
client.on("serverInfo", (info) => { result.serverInfo = info; });
client.on("advertise", (channels) => {
  for (const channel of channels) {
    result.channels[channel.topic] = channel.schemaName;
    topics.set(client.subscribe(channel.id), channel.topic);
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  result.messages[topics.get(subscriptionId)] = JSON.parse(decoder.decode(bytes));
  if (done()) finish(0);
});
