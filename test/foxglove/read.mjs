// Read a ROS 2 MCAP recording with the MCAP TypeScript reader Foxglove uses (@mcap/core) and
// decode every message with its ros2msg schema; print the counts as JSON.
// Setup: npm install --prefix test/foxglove; run: node test/foxglove/read.mjs run.mcap
// (test_nodes.py runs it on its recording when node and these modules are present).
import { McapIndexedReader } from '@mcap/core';
import { open } from 'node:fs/promises';
import decompressLZ4 from '@foxglove/wasm-lz4';
import { parse } from '@foxglove/rosmsg';
import { MessageReader } from '@foxglove/rosmsg2-serialization';

const path = process.argv[2];
const handle = await open(path, 'r');
const readable = {
  size: async () => BigInt((await handle.stat()).size),
  read: async (offset, length) => {
    const buffer = new Uint8Array(Number(length));
    await handle.read(buffer, 0, Number(length), Number(offset));
    return buffer;
  },
};
await decompressLZ4.isLoaded;
const reader = await McapIndexedReader.Initialize({
  readable,
  decompressHandlers: { lz4: (data, size) => decompressLZ4(data, Number(size)) },
});
const readers = new Map();
for (const [id, channel] of reader.channelsById) {
  const schema = reader.schemasById.get(channel.schemaId);
  const definitions = parse(new TextDecoder().decode(schema.data), { ros2: true });
  readers.set(id, new MessageReader(definitions));
}
const counts = {};
let total = 0;
for await (const message of reader.readMessages()) {
  const decoded = readers.get(message.channelId).readMessage(message.data);
  const topic = reader.channelsById.get(message.channelId).topic;
  counts[topic] = (counts[topic] ?? 0) + 1;
  total += 1;
  if (decoded === undefined) throw new Error('undecoded');
}
console.log(JSON.stringify({ profile: reader.header.profile, total,
  statistics: Number(reader.statistics.messageCount), counts }));
