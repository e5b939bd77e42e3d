// The leaderboard page: renders the JSON embedded in #data; no network, no library.
"use strict";
const DATA = JSON.parse(document.getElementById("data").textContent);
// open: the learned groups whose seeds' rows are shown
const state = { suite: null, policy: null, hidden: new Set(), open: new Set() };

function fmt(v) {
  if (v === null || v === undefined) return "\u2013";
  if (typeof v !== "number") return String(v);
  const text = Number(v.toPrecision(3)).toString();
  return text === "-0" ? "0" : text;
}
const pct = (v) => (100 * v).toFixed(1);
// errors are stored in mm and shown in um (0.29 um, not 0.00029 mm)
const UM_PER_MM = 1000;
const um = (mm) => (typeof mm === "number" ? fmt(mm * UM_PER_MM) : fmt(mm));
// a value and its interval: shown as the value over the bracket, in one cell
// (a group's row has no median or score: a dash)
const ci = (d) => (d ? [fmt(d.value), `[${fmt(d.ci95[0])}, ${fmt(d.ci95[1])}]`] : fmt(null));
const ciUm = (d) => (d ? [um(d.value), `[${um(d.ci95[0])}, ${um(d.ci95[1])}]`] : fmt(null));
const rate = (d) => [`${pct(d.value)} %`, `[${pct(d.ci95[0])}, ${pct(d.ci95[1])}]`];

function el(tag, attrs = {}, text) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text !== undefined) node.textContent = text;
  return node;
}

// a click, or Enter or Space on the focused element
function onActivate(node, action) {
  node.addEventListener("click", action);
  node.addEventListener("keydown", (event) => {
    if (event.key === "Enter" || event.key === " ") { event.preventDefault(); action(); }
  });
}

// A column: its header, whether it sorts as text, the sort value and the shown text of a row.
function column(key, label, value, show, text = false) {
  return { key, label, value, show, text };
}
function boardColumns(suite) {
  const reference = Object.values(suite.policies)[0]?.vs_reference.reference ?? "reference";
  const mean = (key) => (p) => p.metric_means[key] ?? null;
  // a group's smoothness: the mean over all its episodes, as a policy's, with the median below
  const smooth = (key) => (p) => (p.seeds ? [fmt(mean(key)(p)), `median ${fmt(p[`median_${key}`])}`]
    : fmt(mean(key)(p)));
  // timings live apart from the results (timings.json): null where none were recorded
  const predict = (p) => suite.timings?.policies?.[p.name]?.predict_us ?? null;
  return [
    column("policy", "policy", (p) => p.name,
      (p) => (p.seeds ? groupLabel(p.name, p.seeds.length) : p.name), true),
    column("family", "family", (p) => DATA.families[p.family], (p) => DATA.families[p.family], true),
    column("iqm", "IQM mean |e| [\u00b5m]", (p) => p.mu_mm.iqm.value, (p) => ciUm(p.mu_mm.iqm)),
    column("median", "median [\u00b5m]", (p) => p.mu_mm.median?.value, (p) => ciUm(p.mu_mm.median)),
    column("failure", "failures", (p) => p.failure_rate.value, (p) => rate(p.failure_rate)),
    column("limit_cycle", "limit cycles", (p) => p.limit_cycle_rate.value, (p) => rate(p.limit_cycle_rate)),
    column("score", "score", (p) => p.score?.value, (p) => ci(p.score)),
    column("ratio", `ratio vs ${reference}`, (p) => p.vs_reference.ratio,
      (p) => ci({ value: p.vs_reference.ratio, ci95: p.vs_reference.ci95 })),
    column("u_hf_rms", "u_hf_rms [-]", mean("u_hf_rms"), smooth("u_hf_rms")),
    column("u_tv_per_s", "u_tv_per_s [1/s]", mean("u_tv_per_s"), smooth("u_tv_per_s")),
    column("predict_us", "predict [\u00b5s]", predict, (p) => fmt(predict(p))),
  ];
}

// Fill a table with rows of objects; every cell carries its sort value in data-value.
function fillTable(table, columns, rows, onRow) {
  const head = el("tr");
  for (const c of columns) {
    const th = el("th", { "data-key": c.key, scope: "col", class: c.text ? "text" : "num" }, c.label);
    th.tabIndex = 0;
    onActivate(th, () => sortTable(table, c.key));
    head.appendChild(th);
  }
  table.tHead.replaceChildren(head);
  const body = table.tBodies[0];
  body.replaceChildren();
  for (const row of rows) {
    const tr = el("tr");
    for (const c of columns) {
      const value = c.value(row);
      const td = el("td", { "data-key": c.key, class: c.text ? "text" : "num" });
      const shown = c.show(row);
      if (Array.isArray(shown)) td.append(el("span", {}, shown[0]), " ", el("span", { class: "ci" }, shown[1]));
      else td.textContent = shown;
      if (value !== null && value !== undefined) td.dataset.value = String(value);
      if (c.cls) { const cls = c.cls(row); if (cls) td.classList.add(cls); }
      tr.appendChild(td);
    }
    if (onRow) onRow(tr, row);
    body.appendChild(tr);
  }
}

// Sort by a column: ascending on the first click, then alternating; missing values go last either way.
function sortTable(table, key) {
  const th = table.tHead.querySelector(`th[data-key="${key}"]`);
  const descending = th.getAttribute("aria-sort") === "ascending";
  for (const other of table.tHead.querySelectorAll("th")) other.removeAttribute("aria-sort");
  th.setAttribute("aria-sort", descending ? "descending" : "ascending");
  const index = [...th.parentNode.children].indexOf(th);
  const text = th.classList.contains("text");
  const rows = [...table.tBodies[0].rows];
  const keyOf = (tr) => {
    const v = tr.cells[index].dataset.value;
    return v === undefined ? null : text ? v : Number(v);
  };
  rows.sort((a, b) => {
    const x = keyOf(a), y = keyOf(b);
    if (x === null || y === null) return (x === null) - (y === null);
    const order = text ? x.localeCompare(y) : x - y;
    return descending ? -order : order;
  });
  table.tBodies[0].append(...nested(rows));
}

// Rows in order with each group's seeds right below the group, themselves in the same order.
function nested(rows) {
  const seeds = {};
  for (const tr of rows) if (tr.dataset.parent) (seeds[tr.dataset.parent] ??= []).push(tr);
  return rows.filter((tr) => !tr.dataset.parent).flatMap((tr) => [tr, ...(seeds[tr.dataset.group] ?? [])]);
}

function facts(dl, pairs) {
  dl.replaceChildren();
  for (const [k, v] of pairs) { dl.appendChild(el("dt", {}, k)); dl.appendChild(el("dd", {}, v)); }
}

function renderNav() {
  const nav = document.getElementById("suites");
  nav.replaceChildren();
  for (const s of DATA.suites) {
    const b = el("button", { type: "button", "data-suite": s.suite, "aria-current": String(s === state.suite) },
      `${s.suite} (${s.n_scenarios})`);
    b.addEventListener("click", () => go(s.suite, null));
    nav.appendChild(b);
  }
}

function renderSuite() {
  const s = state.suite;
  document.getElementById("suite-name").textContent = `suite ${s.suite}`;
  document.getElementById("suite-description").textContent = s.description;
  const env = s.training_env;
  const kwargs = Object.keys(env.kwargs).length ? ` ${JSON.stringify(env.kwargs)}` : "";
  facts(document.getElementById("suite-facts"), [
    ["sha256", s.suite_hash], ["scenarios", String(s.n_scenarios)], ["version", String(s.version)],
    ["training distribution", env.id + kwargs]]);
  document.getElementById("fail-mm").textContent = fmt(DATA.fail_mm);
  const t = s.timings;
  const seeds = ["seeds", Object.entries(s.seeds).map(([k, v]) => `${k} ${v}`).join(", ")];
  if (t) {
    const tree = t.git_dirty === null || t.git_dirty === undefined ? "unknown tree"
      : t.git_dirty ? "dirty tree (local changes)" : "clean tree";
    facts(document.getElementById("provenance-facts"), [
      ["git commit", `${t.git_commit ?? "unknown"}, ${tree}`],
      ["date", t.date ?? "not recorded"],
      ["versions", Object.entries(t.versions ?? {}).map(([k, v]) => `${k} ${v}`).join(", ")],
      seeds,
      ["evaluation wall time", `${fmt(t.wall_s)} s`]]);
  } else {
    facts(document.getElementById("provenance-facts"), [
      ["git commit", "not recorded (no timings.json entry for this suite)"], seeds]);
  }
  renderFamilies();
  renderBoard();
  const figures = document.getElementById("figures");
  figures.replaceChildren();
  // loaded at once, not lazily: a page saved from the browser keeps only the figures it has loaded
  for (const src of s.figures) figures.appendChild(el("img", { src, alt: `${s.suite}: ${src}` }));
  if (!s.figures.length) figures.appendChild(el("p", { class: "note" }, "No figures were written for this suite."));
}

function renderFamilies() {
  const box = document.getElementById("families");
  box.querySelectorAll("label").forEach((l) => l.remove());
  const present = new Set(Object.values(state.suite.policies).map((p) => p.family));
  for (const [key, label] of Object.entries(DATA.families)) {
    if (!present.has(key)) continue;
    const input = el("input", { type: "checkbox", value: key });
    input.checked = !state.hidden.has(key);
    input.addEventListener("change", () => {
      if (input.checked) state.hidden.delete(key); else state.hidden.add(key);
      applyFilter();
    });
    const wrap = el("label");
    wrap.append(input, ` ${label}`);
    box.appendChild(wrap);
  }
}

function applyFilter() {
  for (const tr of document.querySelectorAll("#board tbody tr")) {
    tr.hidden = state.hidden.has(tr.dataset.family) || (!!tr.dataset.parent && !state.open.has(tr.dataset.parent));
  }
}

// The learned group a policy is a seed of (null if none); a board written before groups existed has none.
function groupOf(name) {
  const found = Object.entries(state.suite.groups ?? {}).find(([, g]) => g.seeds.includes(name));
  return found ? found[0] : null;
}

const groupLabel = (name, seeds) => `${state.open.has(name) ? "\u25be" : "\u25b8"} ${name} (${seeds} seeds)`;

// A group row's state: expanded or not, in its attribute and its marker.
function markGroup(tr) {
  const name = tr.dataset.group;
  tr.setAttribute("aria-expanded", String(state.open.has(name)));
  tr.cells[0].textContent = groupLabel(name, state.suite.groups[name].seeds.length);
}

function toggleGroup(tr) {
  const name = tr.dataset.group;
  if (state.open.has(name)) state.open.delete(name); else state.open.add(name);
  markGroup(tr);
  applyFilter();
}

// One row per policy, except the learned agents: one row per group, its seeds' rows below it, shown on a click.
function renderBoard() {
  const s = state.suite;
  const policies = Object.entries(s.policies).map(([name, p]) => ({ ...p, name, parent: groupOf(name) }));
  const groups = Object.entries(s.groups ?? {}).map(([name, g]) => ({
    ...g, name, mu_mm: { iqm: g.iqm_mm }, family: s.policies[g.seeds[0]].family }));
  const iqmOf = (r) => r.mu_mm.iqm.value;
  const top = [...policies.filter((r) => !r.parent), ...groups].sort((a, b) => iqmOf(a) - iqmOf(b));
  const rows = top.flatMap((r) => (r.seeds ? [r, ...policies.filter((p) => p.parent === r.name)] : [r]));
  fillTable(document.getElementById("board"), boardColumns(s), rows, (tr, row) => {
    tr.dataset.family = row.family;
    tr.tabIndex = 0;
    if (row.seeds) {
      tr.dataset.group = row.name;
      tr.classList.add("group");
      tr.setAttribute("aria-expanded", String(state.open.has(row.name)));
      onActivate(tr, () => toggleGroup(tr));
      return;
    }
    tr.dataset.policy = row.name;
    if (row.parent) { tr.dataset.parent = row.parent; tr.classList.add("seed"); }
    tr.classList.toggle("selected", row.name === state.policy);
    onActivate(tr, () => go(s.suite, row.name));
  });
  applyFilter();
  renderDrill();
}

function renderDrill() {
  const s = state.suite, name = state.policy;
  const table = document.getElementById("scenarios");
  const note = document.getElementById("drill-note");
  const title = document.getElementById("drill-title");
  table.tHead.replaceChildren();
  table.tBodies[0].replaceChildren();
  title.textContent = name ? `Per-scenario results: ${name} on ${s.suite}` : "Per-scenario results";
  if (!name) { note.textContent = "Click a policy in the table above."; return; }
  const sc = s.scenarios, res = sc?.results?.[name];
  if (!res) {
    note.textContent = `${s.suite}.json holds no per-scenario results of ${name}: rerun \`ehss-gym leaderboard\` ` +
      "to write them (it reuses the episodes saved in its runs/ folder, where there are any).";
    return;
  }
  const fails = res.failure.filter((f) => f).length, cycles = res.limit_cycle.filter((c) => c).length;
  note.textContent = `${sc.label.length} scenarios, ${fails} failed, ${cycles} with a limit cycle. ` +
    `Mean |e| as scored, in \u00b5m (failures count as ${fmt(DATA.fail_mm)} mm); parameters that vary over the ` +
    "suite, SI units. Click a header to sort.";
  const rows = sc.label.map((label, i) => ({ i, label }));
  const columns = [
    column("index", "#", (r) => r.i, (r) => String(r.i)),
    column("label", "label", (r) => r.label, (r) => r.label, true),
    column("reference", "reference", (r) => sc.reference[r.i], (r) => sc.reference[r.i], true),
    column("force", "force", (r) => sc.force[r.i], (r) => sc.force[r.i], true),
    ...Object.entries(sc.params).map(([k, values]) =>
      column(`param-${k}`, k, (r) => (typeof values[r.i] === "number" ? values[r.i] : null), (r) => fmt(values[r.i]))),
    column("mu_mm", "mean |e| [\u00b5m]", (r) => res.mu_mm[r.i], (r) => um(res.mu_mm[r.i])),
    { ...column("failure", "failure", (r) => res.failure[r.i], (r) => res.failure[r.i] || "no", true),
      cls: (r) => (res.failure[r.i] ? "bad" : "") },
    { ...column("limit_cycle", "limit cycle", (r) => (res.limit_cycle[r.i] ? 1 : 0),
      (r) => (res.limit_cycle[r.i] ? "yes" : "no")), cls: (r) => (res.limit_cycle[r.i] ? "warn" : "") },
    column("u_hf_rms", "u_hf_rms [-]", (r) => res.u_hf_rms[r.i], (r) => fmt(res.u_hf_rms[r.i])),
  ];
  // the same scenario's error of the reference of the paired ratio, where the file has it
  const reference = s.policies[name].vs_reference.reference, ref = sc.results[reference];
  if (ref && reference !== name) {
    const ratio = (r) => res.mu_mm[r.i] / ref.mu_mm[r.i];
    columns.splice(columns.length - 3, 0,
      column("ref_mu_mm", `${reference} [\u00b5m]`, (r) => ref.mu_mm[r.i], (r) => um(ref.mu_mm[r.i])),
      column("ratio", `ratio vs ${reference}`, ratio, (r) => fmt(ratio(r))));
  }
  fillTable(table, columns, rows, (tr, r) => { tr.dataset.index = String(r.i); });
}

// The view lives in the URL's hash (#suite=NAME&policy=NAME), so that a view can be linked to.
function go(suite, policy) {
  const params = new URLSearchParams({ suite });
  if (policy) params.set("policy", policy);
  location.hash = params.toString();
}
function route() {
  const params = new URLSearchParams(location.hash.slice(1));
  const named = (name) => DATA.suites.find((s) => s.suite === name);
  const suite = named(params.get("suite")) ?? named(DATA.default_suite) ?? DATA.suites[0];
  const policy = params.get("policy");
  const changed = suite !== state.suite;
  state.suite = suite;
  state.policy = policy && policy in suite.policies ? policy : null;
  // a seed named by the address is shown: its group open
  const group = state.policy ? groupOf(state.policy) : null;
  if (group) state.open.add(group);
  renderNav();
  if (changed) {
    renderSuite();
    return;
  }
  // same suite: keep the table as sorted and filtered, move the selection
  for (const tr of document.querySelectorAll("#board tbody tr")) {
    tr.classList.toggle("selected", tr.dataset.policy !== undefined && tr.dataset.policy === state.policy);
    if (tr.dataset.group) markGroup(tr);
  }
  applyFilter();
  renderDrill();
  if (state.policy) document.getElementById("drill").scrollIntoView({ block: "start" });
}
window.addEventListener("hashchange", route);
route();
