// A Foxglove client on @foxglove/ws-protocol (what Lichtblick and older Foxglove apps use):
// connects to the bridge, decodes the messages of the topics named on the command line with
// @foxglove/rosmsg2-serialization from the schema text the bridge sent, prints one JSON line
// per message, and publishes a gait command when told to (again every 2 s until the --until
// conditions hold). Usage:
//   node client.js URL DEADLINE_S [--publish TEXT] [--count TOPIC N] [--until TOPIC TEXT] TOPIC...
// It exits (code 0, after a "done" line) as soon as every condition holds: N messages of
// each --count TOPIC, and a message of each --until TOPIC whose JSON contains TEXT; with no
// condition, or when they do not all hold by DEADLINE_S, it exits at DEADLINE_S (the "done"
// line says which). It follows the protocol: a channel that is unadvertised loses its
// subscription, and a channel advertised again for that topic is subscribed.
// Give it a file, not a pipe, for stdout: it writes every line out before it exits, and a
// pipe nobody reads until it exits would hold it there.
const { FoxgloveClient } = require('@foxglove/ws-protocol');
const { parse } = require('@foxglove/rosmsg');
const { MessageReader, MessageWriter } = require('@foxglove/rosmsg2-serialization');
const WebSocket = require('ws');

const [url, deadline, ...rest] = process.argv.slice(2);
let publish = null;
const topics = [];
const counts = new Map(); // topic -> messages wanted
const untils = []; // {topic, text, seen}
for (let i = 0; i < rest.length; i++) {
  if (rest[i] === '--publish') publish = rest[++i];
  else if (rest[i] === '--count') { counts.set(rest[i + 1], Number(rest[i + 2])); i += 2; }
  else if (rest[i] === '--until') { untils.push({ topic: rest[i + 1], text: rest[i + 2],
                                                  seen: false }); i += 2; }
  else topics.push(rest[i]);
}
const json = (obj) => JSON.stringify(obj, (k, v) =>
  typeof v === 'bigint' ? Number(v) : (ArrayBuffer.isView(v) ? Array.from(v) : v));
const out = (obj) => process.stdout.write(json(obj) + '\n');
const client = new FoxgloveClient({
  ws: new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]),
});
const readers = new Map(); // subscription id -> {topic, channelId, reader}
const subscribedTopics = new Map(); // topic -> subscription id
const received = new Map(); // topic -> messages decoded
let finished = false;

function finish(reason) {
  if (finished) return;
  finished = true;
  out({ event: 'done', reason });
  client.close();
  process.stdout.write('', () => process.exit(0)); // once every line is written out
}
const timer = setTimeout(() => finish('deadline'), Number(deadline) * 1000);
function checkConditions() {
  if (counts.size === 0 && untils.length === 0) return;
  for (const [topic, n] of counts) if ((received.get(topic) || 0) < n) return;
  if (untils.some((u) => !u.seen)) return;
  clearTimeout(timer);
  finish('conditions');
}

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
    // the bridge's ROS publisher may not have matched the cpg yet (discovery takes its
    // time on a busy machine): with an --until to wait for, the command (idempotent) goes
    // again every 2 s until that is seen; without one, once
    const send = () => {
      if (finished) return;
      client.sendMessage(id, writer.writeMessage({ data: publish }));
      out({ event: 'published', data: publish });
      if (untils.some((u) => !u.seen)) setTimeout(send, 2000);
    };
    setTimeout(send, 1500);
  }
});
client.on('advertise', (channels) => {
  for (const ch of channels) {
    if (!topics.includes(ch.topic) || subscribedTopics.has(ch.topic)) continue;
    const defs = parse(ch.schema, { ros2: true });
    const subId = client.subscribe(ch.id);
    readers.set(subId, { topic: ch.topic, channelId: ch.id, reader: new MessageReader(defs) });
    subscribedTopics.set(ch.topic, subId);
    out({ event: 'subscribed', topic: ch.topic, channelId: ch.id,
          schemaName: ch.schemaName });
  }
});
client.on('unadvertise', (channelIds) => {
  for (const [subId, r] of readers) {
    if (!channelIds.includes(r.channelId)) continue;
    readers.delete(subId); // the server ends a subscription with its channel
    subscribedTopics.delete(r.topic);
    out({ event: 'unadvertised', topic: r.topic, channelId: r.channelId });
  }
});
client.on('message', ({ subscriptionId, data }) => {
  const r = readers.get(subscriptionId);
  if (!r || finished) return;
  const bytes = new Uint8Array(data.buffer, data.byteOffset, data.byteLength);
  const message = r.reader.readMessage(bytes);
  const line = json({ event: 'message', topic: r.topic, message });
  process.stdout.write(line + '\n');
  received.set(r.topic, (received.get(r.topic) || 0) + 1);
  for (const u of untils) if (!u.seen && u.topic === r.topic && line.includes(u.text)) u.seen = true;
  checkConditions();
});
