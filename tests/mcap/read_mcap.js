// Reads an MCAP file of the emulator with Foxglove's own libraries (@mcap/core for the container,
// @foxglove/omgidl-parser and @foxglove/omgidl-serialization for the CDR messages) and writes every
// decoded message as one JSON line: {topic, schema, sequence, log_time, publish_time, message}.
// (tests/integration/test_mcap.py compares them with the CSV rows.)
//   node read_mcap.js indexed FILE OUT.jsonl   the summary, chunk and message indexes (McapIndexedReader)
//   node read_mcap.js stream FILE OUT.jsonl    record by record from the start, as a reader recovers a file
//                                              cut short (McapStreamReader, CRCs validated); stops at the cut
// Exit 0 with a last line {"done": ...} on stdout; 1 with the error on stderr (a CRC mismatch, a schema the
// parser refuses, a message that does not decode).
"use strict";
const fs = require("fs");
const { McapIndexedReader, McapStreamReader } = require("@mcap/core");
const { parseIDL } = require("@foxglove/omgidl-parser");
const { MessageReader } = require("@foxglove/omgidl-serialization");

function plain(v) {
  if (typeof v === "bigint") return v.toString();
  if (ArrayBuffer.isView(v)) return Array.from(v, plain);
  if (Array.isArray(v)) return v.map(plain);
  if (v && typeof v === "object") {
    const o = {};
    for (const [k, x] of Object.entries(v)) o[k] = plain(x);
    return o;
  }
  return v;
}

class Decoder {
  constructor(out) {
    this.out = out;
    this.schemas = new Map();
    this.channels = new Map();
    this.readers = new Map();
    this.count = 0;
    this.topics = new Set();
  }
  schema(s) {
    this.schemas.set(s.id, s);
  }
  channel(c) {
    this.channels.set(c.id, c);
  }
  message(m) {
    const c = this.channels.get(m.channelId);
    if (!c) throw new Error(`message of unknown channel ${m.channelId}`);
    let r = this.readers.get(c.id);
    if (!r) {
      const s = this.schemas.get(c.schemaId);
      if (!s) throw new Error(`${c.topic}: unknown schema ${c.schemaId}`);
      if (s.encoding !== "omgidl") throw new Error(`${c.topic}: schema encoding ${s.encoding}, expected omgidl`);
      if (c.messageEncoding !== "cdr") {
        throw new Error(`${c.topic}: message encoding ${c.messageEncoding}, expected cdr`);
      }
      r = { reader: new MessageReader(s.name, parseIDL(new TextDecoder().decode(s.data))), schema: s.name };
      this.readers.set(c.id, r);
    }
    const message = r.reader.readMessage(m.data);
    this.topics.add(c.topic);
    this.count++;
    fs.writeSync(this.out, JSON.stringify({
      topic: c.topic, schema: r.schema, sequence: m.sequence, log_time: m.logTime.toString(),
      publish_time: m.publishTime.toString(), message: plain(message),
    }) + "\n");
  }
}

async function indexed(file, d) {
  const fd = fs.openSync(file, "r");
  const size = BigInt(fs.fstatSync(fd).size);
  const readable = {
    size: async () => size,
    read: async (offset, length) => {
      const b = Buffer.alloc(Number(length));
      fs.readSync(fd, b, 0, Number(length), Number(offset));
      return new Uint8Array(b.buffer, b.byteOffset, b.length);
    },
  };
  const t0 = process.hrtime.bigint();
  const reader = await McapIndexedReader.Initialize({ readable });
  const openMs = Number(process.hrtime.bigint() - t0) / 1e6;
  for (const s of reader.schemasById.values()) d.schema(s);
  for (const c of reader.channelsById.values()) d.channel(c);
  for await (const m of reader.readMessages({ validateCrcs: true })) d.message(m);
  const attachments = [];
  for await (const a of reader.readAttachments()) attachments.push(a.name);
  const metadata = [];
  for await (const m of reader.readMetadata()) metadata.push(m.name);
  return {
    open_ms: openMs, chunks: reader.chunkIndexes.length, attachments, metadata,
    statistics_messages: reader.statistics ? reader.statistics.messageCount.toString() : null,
  };
}

function stream(file, d) {
  const reader = new McapStreamReader({ validateCrcs: true });
  reader.append(new Uint8Array(fs.readFileSync(file)));
  let rec, footer = false;
  // Chunks are decompressed and their records returned one by one (Schema, Channel, Message ...).
  while ((rec = reader.nextRecord()) !== undefined) {
    if (rec.type === "Schema") d.schema(rec);
    else if (rec.type === "Channel") d.channel(rec);
    else if (rec.type === "Message") d.message(rec);
    else if (rec.type === "Footer") footer = true;
  }
  return { complete: reader.done(), footer };
}

async function main() {
  const [mode, file, outPath] = process.argv.slice(2);
  if (!["indexed", "stream"].includes(mode) || !file || !outPath) {
    console.error("usage: node read_mcap.js indexed|stream FILE OUT.jsonl");
    process.exit(2);
  }
  const out = fs.openSync(outPath, "w");
  const d = new Decoder(out);
  const info = mode === "indexed" ? await indexed(file, d) : stream(file, d);
  fs.closeSync(out);
  console.log(JSON.stringify({ done: true, messages: d.count, topics: [...d.topics].sort(), ...info }));
}

main().catch((e) => {
  console.error(`read_mcap.js: ${e.stack || e}`);
  process.exit(1);
});
