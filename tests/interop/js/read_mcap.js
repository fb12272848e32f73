// Independent reader for the interop tests: reads an MCAP file with @mcap/core (indexed reader,
// zstd/lz4 chunks) and decodes every message with @foxglove/rosmsg2-serialization from the
// schema text stored in the file. Prints one JSON object: per-topic counts, schema names and
// the first and last decoded message of each topic.
"use strict";
const fs = require("fs");
const { McapIndexedReader } = require("@mcap/core");
const { parse } = require("@foxglove/rosmsg");
const { MessageReader } = require("@foxglove/rosmsg2-serialization");
const fzstd = require("fzstd");
const lz4 = require("lz4js");

function fileReadable(path) {
  const fd = fs.openSync(path, "r");
  const size = fs.fstatSync(fd).size;
  return {
    size: async () => BigInt(size),
    read: async (offset, length) => {
      const buf = Buffer.alloc(Number(length));
      fs.readSync(fd, buf, 0, Number(length), Number(offset));
      return new Uint8Array(buf.buffer, buf.byteOffset, buf.byteLength);
    },
  };
}

function plain(value) {
  if (typeof value === "bigint") return value.toString();
  if (ArrayBuffer.isView(value)) return Array.from(value.slice(0, 16), (v) => (typeof v === "bigint" ? v.toString() : v));
  if (Array.isArray(value)) return value.map(plain);
  if (value && typeof value === "object") return Object.fromEntries(Object.entries(value).map(([k, v]) => [k, plain(v)]));
  return value;
}

async function main() {
  const reader = await McapIndexedReader.Initialize({
    readable: fileReadable(process.argv[2]),
    decompressHandlers: {
      zstd: (buffer, size) => fzstd.decompress(buffer, new Uint8Array(Number(size))),
      lz4: (buffer, size) => lz4.decompress(buffer, Number(size)),
    },
  });
  const decoders = new Map();
  const topics = {};
  for (const [id, channel] of reader.channelsById) {
    const schema = reader.schemasById.get(channel.schemaId);
    const text = new TextDecoder().decode(schema.data);
    decoders.set(id, new MessageReader(parse(text, { ros2: true })));
    topics[channel.topic] = { schema: schema.name, schemaEncoding: schema.encoding,
      messageEncoding: channel.messageEncoding, count: 0, first: null, last: null };
  }
  for await (const message of reader.readMessages()) {
    const channel = reader.channelsById.get(message.channelId);
    const entry = topics[channel.topic];
    const decoded = plain(decoders.get(message.channelId).readMessage(message.data));
    if (entry.count === 0) entry.first = decoded;
    entry.last = decoded;
    entry.count += 1;
  }
  process.stdout.write(JSON.stringify({ profile: reader.header.profile, topics }) + "\n");
}

main().catch((err) => { process.stderr.write(String(err && err.stack || err) + "\n"); process.exit(1); });
