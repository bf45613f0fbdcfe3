// The reference SPARQL engine for CAGE's SPARQL test and `cage bench sparql`: loads an N-Triples
// file (`cage graph export`) into Oxigraph (npm package `oxigraph`, installed into the build tree
// by scripts/npm_deps.sh) and runs query files against it.
//
//   node oxigraph_runner.cjs MODULES_DIR DATA.nt OUT_DIR REPEAT QUERY.rq...
//
// For each query: one warm-up run, then REPEAT timed runs (the query and the materialisation of
// every solution, as `store.query` returns them); writes OUT_DIR/<name>.srj (W3C SPARQL JSON of
// the answer) and prints "query <name> <median ms> <best ms> <rows>" on stdout. First line:
// "load <ms> <triples>". An error in a query is printed as "error <name> <message>" and the
// runner goes on; the exit status is 1 if any query failed.
'use strict';
const fs = require('fs');
const path = require('path');

const [modules, data, outDir, repeatText, ...queries] = process.argv.slice(2);
if (!modules || !data || !outDir || !repeatText) {
  console.error('usage: node oxigraph_runner.cjs MODULES_DIR DATA.nt OUT_DIR REPEAT QUERY.rq...');
  process.exit(2);
}
const oxigraph = require(path.join(modules, 'oxigraph'));
const repeat = Math.max(1, parseInt(repeatText, 10));

const store = new oxigraph.Store();
let t0 = process.hrtime.bigint();
store.load(fs.readFileSync(data, 'utf8'), { format: 'application/n-triples' });
let ms = Number(process.hrtime.bigint() - t0) / 1e6;
console.log(`load ${ms.toFixed(3)} ${store.size}`);

fs.mkdirSync(outDir, { recursive: true });
let failed = false;
for (const file of queries) {
  const name = path.basename(file).replace(/\.rq$/, '');
  const text = fs.readFileSync(file, 'utf8');
  try {
    const first = store.query(text);
    const times = [];
    for (let i = 0; i < repeat; ++i) {
      t0 = process.hrtime.bigint();
      const r = store.query(text);
      if (Array.isArray(r)) for (const row of r) row.size;  // every solution materialised
      times.push(Number(process.hrtime.bigint() - t0) / 1e6);
    }
    times.sort((a, b) => a - b);
    const json = store.query(text, { results_format: 'application/sparql-results+json' });
    fs.writeFileSync(path.join(outDir, name + '.srj'), json);
    const rows = Array.isArray(first) ? first.length : 1;
    console.log(`query ${name} ${times[Math.floor(times.length / 2)].toFixed(4)} ${times[0].toFixed(4)} ${rows}`);
  } catch (e) {
    failed = true;
    console.log(`error ${name} ${String(e.message || e).replace(/\s+/g, ' ')}`);
  }
}
process.exit(failed ? 1 : 0);
