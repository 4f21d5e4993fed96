// Reads an ActiveVital recording with the official TypeScript MCAP reader and prints a JSON summary:
// profile, schemas (name, encoding, whether the data parses as JSON Schema), channels with their
// message counts, and the first bytes' magic of every message (the AVM1 codec).
// Usage: node read_mcap.mjs FILE.mcap
import { open } from "node:fs/promises";
import { McapIndexedReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";

const path = process.argv[2];
const handle = await open(path, "r");
const reader = await McapIndexedReader.Initialize({
  readable: new FileHandleReadable(handle),
  decompressHandlers: await loadDecompressHandlers(),
});
const schemas = {};
for (const [id, s] of reader.schemasById) {
  let title = null;
  try {
    title = JSON.parse(new TextDecoder().decode(s.data))["x-activevital-schema"]?.name ?? null;
  } catch {
    title = "UNPARSEABLE";
  }
  schemas[id] = { name: s.name, encoding: s.encoding, schema_name_in_data: title };
}
const channels = {};
for (const [id, c] of reader.channelsById) {
  channels[id] = { topic: c.topic, message_encoding: c.messageEncoding, schema: schemas[c.schemaId]?.name, messages: 0, bad_magic: 0 };
}
let total = 0;
for await (const message of reader.readMessages()) {
  const ch = channels[message.channelId];
  ch.messages += 1;
  total += 1;
  const magic = new TextDecoder().decode(message.data.subarray(0, 4));
  if (magic !== "AVM1") ch.bad_magic += 1;
}
await handle.close();
console.log(JSON.stringify({ profile: reader.header.profile, total, schemas: Object.values(schemas), channels: Object.values(channels) }));
