// A Foxglove client on @foxglove/ws-protocol (what Lichtblick and older Foxglove apps use):
// connects to the bridge, decodes the messages of the topics named on the command line with
// @foxglove/rosmsg2-serialization from the schema text the bridge sent, prints one JSON line
// per message, and publishes a gait command when told to. Usage:
//   node client.js URL SECONDS [--publish TEXT] TOPIC...
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const { parse } = require('@foxglove/rosmsg');
const { MessageReader, MessageWriter } = require('@foxglove/rosmsg2-serialization');
const WebSocket = require('ws');

const [url, seconds, ...rest] = process.argv.slice(2);
let publish = null;
const topics = [];
for (let i = 0; i < rest.length; i++) {
  if (rest[i] === '--publish') publish = rest[++i];
  else topics.push(rest[i]);
}
const out = (obj) => process.stdout.write(JSON.stringify(obj, (k, v) =>
  typeof v === 'bigint' ? Number(v) : (ArrayBuffer.isView(v) ? Array.from(v) : v)) + '\n');
const client = new FoxgloveClient({
  ws: new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]),
});
const readers = new Map();
const subscribed = new Set();
client.on('open', () => out({ event: 'open', subprotocol: FoxgloveClient.SUPPORTED_SUBPROTOCOL }));
client.on('error', (e) => out({ event: 'error', message: String(e && e.message || e) }));
client.on('status', (s) => out({ event: 'status', level: s.level, message: s.message }));
client.on('serverInfo', (info) => {
  out({ event: 'serverInfo', capabilities: info.capabilities });
  if (publish !== null) {
    const schema = 'string data\n';
    const writer = new MessageWriter(parse(schema, { ros2: true }));
    const id = client.advertise({ topic: '/fish/gait_command', encoding: 'cdr',
                                  schemaName: 'std_msgs/msg/String' });
    setTimeout(() => {
      client.sendMessage(id, writer.writeMessage({ data: publish }));
      out({ event: 'published', data: publish });
    }, 1500);
  }
});
client.on('advertise', (channels) => {
  for (const ch of channels) {
    if (!topics.includes(ch.topic) || subscribed.has(ch.topic)) continue;
    const defs = parse(ch.schema, { ros2: true });
    const subId = client.subscribe(ch.id);
    readers.set(subId, { topic: ch.topic, reader: new MessageReader(defs) });
    subscribed.add(ch.topic);
    out({ event: 'subscribed', topic: ch.topic, schemaName: ch.schemaName });
  }
});
client.on('message', ({ subscriptionId, data }) => {
  const r = readers.get(subscriptionId);
  if (!r) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  out({ event: 'message', topic: r.topic, message: r.reader.readMessage(bytes) });
});
setTimeout(() => { client.close(); process.exit(0); }, Number(seconds) * 1000);
