// Independent MCAP check with the official TypeScript reader (@mcap/core), CRCs validated.
// Setup once: npm install --prefix /tmp/mcapjs @mcap/core @mcap/nodejs @mcap/support
// Run: cp tests/tools/mcap_independent_check.mjs /tmp/mcapjs/ && node /tmp/mcapjs/mcap_independent_check.mjs FILE.mcap...
import { McapIndexedReader, McapStreamReader } from "@mcap/core";
import { FileHandleReadable } from "@mcap/nodejs";
import { loadDecompressHandlers } from "@mcap/support";
import { open, readFile } from "node:fs/promises";
const decompressHandlers = await loadDecompressHandlers();
for (const path of process.argv.slice(2)) {
  const fh = await open(path, "r");
  try {
    const reader = await McapIndexedReader.Initialize({ readable: new FileHandleReadable(fh), decompressHandlers });
    let n = 0; const topics = new Map();
    for await (const m of reader.readMessages()) { n++; const ch = reader.channelsById.get(m.channelId); topics.set(ch.topic, (topics.get(ch.topic)||0)+1); }
    console.log(path, "indexed ok:", n, "messages; stats", reader.statistics?.messageCount, "schemas", [...reader.schemasById.values()].map(s=>s.name+"/"+s.encoding).join(","), "enc", [...reader.channelsById.values()].map(c=>c.messageEncoding)[0], Object.fromEntries(topics));
  } catch (e) { console.log(path, "indexed FAILED:", e.message); }
  await fh.close();
  const data = await readFile(path);
  const sr = new McapStreamReader({ decompressHandlers, validateCrcs: true });
  sr.append(data);
  let n = 0, rec;
  try { while ((rec = sr.nextRecord())) { if (rec.type === "Message") n++; } console.log("  stream reader (CRCs checked):", n, "messages, done:", sr.done()); }
  catch (e) { console.log("  stream reader stopped after", n, ":", e.message); }
}
