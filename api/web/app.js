// The CAGE inspector's pages (docs/inspector.md): a hash router over the server's JSON
// (/api/...) and its SPARQL endpoint (/sparql). When a page is drawn, <body> gets
// data-page (which page), data-ready="1" and data-render-ms (milliseconds since the page was
// asked for: since navigation start on a fresh load) — what the browser tests read.
'use strict';

const view = document.getElementById('view');
let routeStart = 0;

function esc(s) {
  return String(s).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' }[c]));
}
async function getJson(url, options) {
  const r = await fetch(url, options);
  const text = await r.text();
  if (!r.ok) throw new Error(text || r.statusText);
  return JSON.parse(text);
}
function link(id, page) {
  return `<a href="#/${page || 'node'}/${encodeURIComponent(id)}">${esc(id)}</a>`;
}
function termHtml(t) {
  if (!t) return '';
  return t.id ? link(t.id) : esc(t.literal);
}
function provHtml(p) {
  if (!p) return '';
  return `<span class="prov ${esc(p.origin)}">${esc(p.origin)}${p.source ? ', ' + esc(p.source) : ''}</span>`;
}
function factHtml(f) {
  return f ? `${termHtml(f.value)} ${provHtml(f.provenance)}` : '–';
}
function table(id, headers, rows) {
  return `<table id="${id}"><thead><tr>${headers.map((h) => `<th>${esc(h)}</th>`).join('')}</tr></thead>` +
    `<tbody>${rows.map((r) => `<tr>${r.map((c) => `<td>${c}</td>`).join('')}</tr>`).join('')}</tbody></table>`;
}
function done(page) {
  document.body.dataset.page = page;
  document.body.dataset.renderMs = (performance.now() - routeStart).toFixed(1);
  document.body.dataset.ready = '1';
}
function fail(page, e) {
  view.innerHTML += `<p class="error" id="error">${esc(e.message || e)}</p>`;
  done(page);
}

// ---- search -------------------------------------------------------------------------------
async function searchPage(q) {
  view.innerHTML = `<h1>Search the graph</h1><form id="search-form"><input type="search" id="search-box" ` +
    `placeholder="a name: mug, sg14000_obj_3, pour ..." value="${esc(q)}"> <button>search</button></form><div id="results"></div>`;
  document.getElementById('search-form').onsubmit = (ev) => {
    ev.preventDefault();
    location.hash = '#/search/' + encodeURIComponent(document.getElementById('search-box').value);
  };
  if (!q) return done('search');
  try {
    const r = await getJson('/api/search?q=' + encodeURIComponent(q));
    document.getElementById('results').innerHTML =
      `<p>${r.results.length} node${r.results.length === 1 ? '' : 's'}${r.truncated ? ' (first ones)' : ''}</p>` +
      table('search-results', ['node', 'name', 'classes'], r.results.map((n) => [link(n.id), esc(n.label),
        `<span class="classes">${n.classes.map((c) => `<span>${esc(c)}</span>`).join('')}</span>`]));
    done('search');
  } catch (e) { fail('search', e); }
}

// ---- a node's page ---------------------------------------------------------------------------
function factsTable(id, facts, total) {
  const rows = facts.map((f) => [termHtml(f.subject), termHtml(f.predicate), termHtml(f.object), provHtml(f.provenance)]);
  return table(id, ['subject', 'predicate', 'object', 'provenance'], rows) +
    (total > facts.length ? `<p>${facts.length} of ${total} shown</p>` : '');
}

function objectSections(o) {
  const parts = o.parts.map((p) => [termHtml(p.part), termHtml(p.affordance), termHtml(p.material), provHtml(p.provenance),
    p.evidence.map((e) => `${esc(e.fact)} ${provHtml(e.provenance)}`).join('<br>')]);
  const grasps = o.grasps.map((g) => [termHtml(g.grasp), g.index ? termHtml(g.index.value) : '', factHtml(g.part),
    [g.approach, g.height, g.protrusion].filter(Boolean).map(factHtml).join('<br>'), provHtml(g.provenance)]);
  const contexts = o.contexts.map((c) => [link(c.context.id, 'context'), factHtml(c.task), factHtml(c.state),
    `${c.labels.suitable} suitable, ${c.labels.neutral} neutral, ${c.labels.not_suitable} not suitable`]);
  const shape = Object.entries(o.shape).filter(([, f]) => f).map(([k, f]) => [esc(k), factHtml(f)]);
  return `<h2>Object</h2>` + table('object-facts', ['', ''], [['class', factHtml(o.class)], ['material', factHtml(o.material)]].concat(shape)) +
    `<h2>Parts</h2>` + table('parts', ['part', 'affordance', 'material', 'provenance', 'evidence'], parts) +
    `<h2>Grasps</h2>` + table('grasps', ['grasp', 'index', 'on part', 'site', 'provenance'], grasps) +
    `<h2>Contexts and labels</h2>` + table('contexts', ['context (ranked grasps)', 'task', 'state', 'labels'], contexts);
}

function drawGraph(g) {
  const elements = g.nodes.map((n) => ({ data: { id: n.id, label: n.label, cls: n.class } }))
    .concat(g.edges.map((e, i) => ({ data: { id: 'e' + i, source: e.source, target: e.target, label: e.label, inferred: e.inferred ? 1 : 0 } })));
  const cy = cytoscape({
    container: document.getElementById('graph'),
    elements,
    style: [
      { selector: 'node', style: { label: 'data(label)', 'font-size': 9, 'background-color': '#5b8dbf', width: 14, height: 14 } },
      { selector: `node[id = "${g.root}"]`, style: { 'background-color': '#d9822b', width: 22, height: 22 } },
      { selector: 'node[cls = "Part"]', style: { 'background-color': '#6aa86a' } },
      { selector: 'node[cls = "Grasp"]', style: { 'background-color': '#999', width: 8, height: 8 } },
      { selector: 'edge', style: { width: 1, 'line-color': '#bbb', 'curve-style': 'haystack', label: 'data(label)', 'font-size': 7, color: '#888' } },
      { selector: 'edge[inferred = 1]', style: { 'line-style': 'dashed', 'line-color': '#e0a060' } },
    ],
    // Rings by distance from the node: deterministic and fast (a force layout took ~100 ms here).
    layout: { name: 'breadthfirst', roots: [g.root], circle: true, spacingFactor: 1.1, animate: false },
  });
  cy.on('tap', 'node', (ev) => { location.hash = '#/node/' + encodeURIComponent(ev.target.id()); });
  document.getElementById('graph').dataset.nodes = String(cy.nodes().length);
}

async function nodePage(id) {
  view.innerHTML = `<p>Loading ${esc(id)}…</p>`;
  try {
    const [n, g] = await Promise.all([getJson('/api/node?id=' + encodeURIComponent(id)),
      getJson('/api/graph?id=' + encodeURIComponent(id) + '&depth=1&max=120')]);
    view.innerHTML = `<h1 id="node-id">${esc(n.id)}</h1><p>${esc(n.label)} <span class="classes">` +
      n.classes.map((c) => `<span>${esc(c)}</span>`).join('') + '</span>' +
      (n.context ? ` — ${link(n.id, 'context')}: its grasps ranked with explanations` : '') + '</p>' +
      (n.object ? objectSections(n.object) : '') +
      `<h2>Neighbourhood</h2><div id="graph"></div><p>${g.nodes.length} nodes, ${g.edges.length} edges` +
      `${g.truncated ? ' (cut at 120 nodes)' : ''}; dashed: inferred; click a node to open it.</p>` +
      `<h2>Statements about it</h2>` + factsTable('facts', n.facts, n.facts_total) +
      `<h2>Statements mentioning it</h2>` + factsTable('mentions', n.mentions, n.mentions_total);
    drawGraph(g);
    done('node');
  } catch (e) { fail('node', e); }
}

// ---- a context's ranking -------------------------------------------------------------------
function stepText(s) {
  const spo = [s.subject, s.predicate, s.object].filter(Boolean).join(' ');
  return `${s.kind}: ${spo}${spo && s.text ? ' — ' : ''}${s.text || ''}` + (s.weight ? ` (${Number(s.weight).toFixed(3)})` : '');
}
async function contextPage(id) {
  view.innerHTML = `<p>Ranking ${esc(id)}…</p>`;
  try {
    const c = await getJson('/api/context?id=' + encodeURIComponent(id));
    let html = `<h1 id="context-id">${esc(c.id)}</h1>` + table('context-facts', ['', ''],
      [['task', factHtml(c.task)], ['state', factHtml(c.state)], ['object', factHtml(c.object)]]);
    if (c.ranking_error) {
      html += `<p class="error" id="ranking-error">${esc(c.ranking_error)}</p>`;
    } else {
      const label = (gid) => c.labels[gid] || c.labels['cage:' + gid];
      const rows = c.ranking.grasps.map((g) => {
        const l = label(g.id);
        const trace = g.trace ? `<div class="trace">${esc(g.trace.summary)}\n${g.trace.steps.map(stepText).map(esc).join('\n')}</div>` : '';
        return [String(g.rank), link(g.id.startsWith('cage:') ? g.id : 'cage:' + g.id), g.p_suitable.toFixed(3), g.p_neutral.toFixed(3),
          g.p_not_suitable.toFixed(3), l ? `<span class="label-${l.value}">${l.value}</span> ${provHtml(l.provenance)}` : '–', trace];
      });
      html += `<h2>Grasps ranked by model ${esc(c.model)}${c.ranking.rejected ? ' (context rejected)' : ''}</h2>` +
        (c.ranking.context_steps ? `<div class="trace" id="context-steps">${c.ranking.context_steps.map(stepText).map(esc).join('\n')}</div>` : '') +
        table('ranking', ['rank', 'grasp', 'p(suitable)', 'p(neutral)', 'p(not suitable)', 'stored label', 'explanation'], rows);
    }
    view.innerHTML = html;
    done('context');
  } catch (e) { fail('context', e); }
}

// ---- model versions ---------------------------------------------------------------------------
async function modelsPage() {
  view.innerHTML = '<h1>Model versions</h1>';
  try {
    const m = await getJson('/api/models');
    view.innerHTML += m.models.length === 0 ? '<p id="no-models">The store holds no model version.</p>' :
      table('models', ['version', 'trained', 'active', 'activated by', 'size', 'description'], m.models.map((v) =>
        [esc(v.id), esc(v.created), v.active ? '<b>active</b>' : '', esc(v.activated_by), `${v.size_bytes} B`, esc(v.description)]));
    done('models');
  } catch (e) { fail('models', e); }
}

// ---- SPARQL ---------------------------------------------------------------------------------------
const kExampleQuery = 'PREFIX cage: <https://w3id.org/cage/ns#>\nSELECT ?class (COUNT(?o) AS ?objects)\n' +
  'WHERE { ?o cage:instanceOf ?class }\nGROUP BY ?class ORDER BY DESC(?objects)';
function cellHtml(b) {
  if (!b) return '';
  if (b.type === 'uri') {
    const compact = b.value.startsWith('https://w3id.org/cage/ns#') ? 'cage:' + b.value.slice(25) : null;
    return compact ? link(compact) : esc('<' + b.value + '>');
  }
  return esc(b.value) + (b.datatype && !b.datatype.endsWith('#string') ? ` <span class="prov">${esc(b.datatype.replace(/.*[#/]/, ''))}</span>` : '');
}
async function runSparql(query) {
  const out = document.getElementById('sparql-out');
  const t = performance.now();
  const r = await fetch('/sparql', { method: 'POST', headers: { 'Content-Type': 'application/sparql-query', Accept: 'application/sparql-results+json' }, body: query });
  const text = await r.text();
  if (!r.ok) throw new Error(text);
  const j = JSON.parse(text);
  const ms = (performance.now() - t).toFixed(1);
  if ('boolean' in j) {
    out.innerHTML = `<p id="sparql-boolean">${j.boolean}</p>`;
  } else {
    out.innerHTML = `<p id="sparql-count">${j.results.bindings.length} rows in ${ms} ms</p>` +
      table('sparql-results', j.head.vars.map((v) => '?' + v), j.results.bindings.map((b) => j.head.vars.map((v) => cellHtml(b[v]))));
  }
}
async function sparqlPage(query) {
  view.innerHTML = `<h1>SPARQL</h1><p>SELECT or ASK (SPARQL 1.1); cage: rdf: rdfs: xsd: are predeclared.</p>` +
    `<textarea id="sparql-query" rows="8"></textarea><p><button id="sparql-run">run</button></p><div id="sparql-out"></div>`;
  const box = document.getElementById('sparql-query');
  box.value = query || kExampleQuery;
  document.getElementById('sparql-run').onclick = () => {
    location.hash = '#/sparql/' + encodeURIComponent(box.value);
  };
  if (!query) return done('sparql');
  try {
    await runSparql(query);
    done('sparql');
  } catch (e) { fail('sparql', e); }
}

// ---- router ---------------------------------------------------------------------------------
function route() {
  document.body.dataset.ready = '0';
  const [page, ...rest] = location.hash.replace(/^#\/?/, '').split('/');
  const arg = decodeURIComponent(rest.join('/'));
  if (page === 'node' && arg) return nodePage(arg);
  if (page === 'context' && arg) return contextPage(arg);
  if (page === 'models') return modelsPage();
  if (page === 'sparql') return sparqlPage(arg);
  return searchPage(page === 'search' ? arg : '');
}
window.addEventListener('hashchange', () => { routeStart = performance.now(); route(); });
getJson('/api/info').then((i) => {
  document.getElementById('store-info').textContent = `${i.store}: ${i.triples} triples${i.writable ? ' (writable)' : ''}`;
}).catch(() => {});
route();
