// islandgp dashboard: plain JavaScript and the vendored dygraphs (static/vendor/dygraphs),
// live over SSE. Three views, each with its own URL: the job list (#/), one job
// (#/jobs/<id>) and a comparison of jobs (#/compare/<id>,<id>,...).
"use strict";
const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                "#7f7f7f", "#bcbd22", "#17becf"];
const TERMINAL = new Set(["finished", "failed", "cancelled"]);
const state = { view: null, job: null, doc: null, status: null, source: null, series: {},
                flows: {}, spec: null, best: null, path: null, anim: null, lastBest: null,
                charts: {}, hidden: new Set(), picked: new Set(), compare: null };

// The token (for submitting and cancelling, and for reading when the coordinator closes
// reads) lives in this tab's sessionStorage only.
const TOKEN_KEY = "islandgp-token";
const tokenInput = document.getElementById("token");
tokenInput.value = sessionStorage.getItem(TOKEN_KEY) || "";
function setToken(t) { tokenInput.value = t; sessionStorage.setItem(TOKEN_KEY, t); }
tokenInput.onchange = () => { setToken(tokenInput.value); route(true); };
const authHeaders = () => tokenInput.value ? { "Authorization": "Bearer " + tokenInput.value } : {};

async function getJSON(url) {
  const r = await fetch(url, { headers: authHeaders() });
  if (r.status === 401 || r.status === 403)
    throw new Error("this coordinator's reads need the token: enter it in the Token field (HTTP " + r.status + ")");
  if (!r.ok) throw new Error(url + ": HTTP " + r.status);
  return r.json();
}

// EventSource cannot send headers: the token goes as access_token (RFC 6750) when set
const streamURL = url => tokenInput.value ? url + "?access_token=" + encodeURIComponent(tokenInput.value) : url;

function el(tag, attrs, text) {
  const e = document.createElementNS(tag === "svg" || attrs && attrs.svg ? "http://www.w3.org/2000/svg" : "http://www.w3.org/1999/xhtml", tag);
  for (const [k, v] of Object.entries(attrs || {})) if (k !== "svg") e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}
const svgEl = (tag, attrs, text) => el(tag, { ...attrs, svg: true }, text);
const $ = id => document.getElementById(id);
const fmt = (v, digits = 2) => v === null || v === undefined ? "-" : Number(v).toFixed(digits);

// a time of the API as "YYYY-MM-DD HH:MM:SS UTC": from its ISO sibling (`created_at_iso`,
// ...) when it sends one, else from the epoch seconds
function when(doc, field) {
  const ms = doc[field + "_iso"] ? Date.parse(doc[field + "_iso"]) : doc[field] != null ? doc[field] * 1000 : NaN;
  if (Number.isNaN(ms)) return null;
  return new Date(ms).toISOString().replace("T", " ").replace(/\.\d+Z$/, " UTC");
}

// --- routing: one URL per view, pushState on the way in, popstate on the way back ------

function parseRoute() {
  const h = location.hash;
  let m = /^#\/jobs\/([A-Za-z0-9_-]+)/.exec(h);
  if (m) return { view: "job", id: m[1] };
  m = /^#\/compare\/([A-Za-z0-9_,-]+)/.exec(h);
  if (m) return { view: "compare", ids: m[1].split(",").filter(Boolean) };
  return { view: "list" };
}

function go(hash) {
  if (location.hash !== hash) history.pushState(null, "", hash);
  route();
}

// show the view the URL names (`again`: reload it even when it is the one shown)
function route(again) {
  const r = parseRoute();
  const key = r.view + ":" + (r.id || (r.ids || []).join(","));
  if (key === state.view && !again) return;
  state.view = key;
  $("list-view").hidden = r.view !== "list";
  $("job-view").hidden = r.view !== "job";
  $("compare-view").hidden = r.view !== "compare";
  if (r.view !== "job") closeJob();
  if (r.view !== "compare") closeCompare();
  if (r.view === "job") openJob(r.id);
  else if (r.view === "compare") openCompare(r.ids);
  else refreshJobs();
}
window.addEventListener("popstate", () => route());
window.addEventListener("hashchange", () => route());
document.addEventListener("click", ev => {  // in-page links go through pushState
  const a = ev.target.closest && ev.target.closest("a[href^='#/']");
  if (!a || ev.button !== 0 || ev.ctrlKey || ev.metaKey || ev.shiftKey) return;
  ev.preventDefault();
  go(a.getAttribute("href"));
});

// --- charts (dygraphs) -----------------------------------------------------------------

// one legend line under the chart, never over the curves: names when the mouse is
// away, the generation and each series' value when it is over the chart
function legendFormatter(data) {
  const shown = data.series.filter(s => s.isVisible);
  if (data.x == null)
    return shown.map(s => `<span class="key" style="color:${s.color}">${s.dashHTML} ${s.labelHTML}</span>`).join(" ");
  const head = `<b>${data.dygraph.getOption("xlabel") || "x"} ${data.xHTML}</b>`;
  return head + " " + shown.filter(s => s.y != null).map(s =>
    `<span class="key${s.isHighlighted ? " hl" : ""}" style="color:${s.color}">${s.labelHTML}: ${s.yHTML}</span>`).join(" ");
}

// a chart in `div`, or `old` updated in place (its zoom kept, and the values under the
// mouse: a redraw clears the library's selection, so it is put back on the same generation)
function plot(old, div, rows, labels, extra) {
  if (!rows.length) return old;
  const opts = { file: rows, labels, ...extra };
  if (old) {
    const row = old.getSelection(), x = row >= 0 ? old.getValue(row, 0) : null;
    const series = old.getHighlightSeries();
    old.updateOptions(opts);
    if (x !== null) {
      const again = rows.findIndex(r => r[0] === x);
      if (again >= 0) old.setSelection(again, series);
    }
    return old;
  }
  return new Dygraph(div, rows, {
    labels, xlabel: "generation", legend: "always", labelsDiv: div.id.replace("chart-", "legend-"),
    legendFormatter, connectSeparatedPoints: true, strokeWidth: 1.6, includeZero: false,
    highlightCircleSize: 3, axisLabelFontSize: 11, xRangePad: 4, yRangePad: 8,
    highlightSeriesOpts: { strokeWidth: 2.5 }, highlightSeriesBackgroundAlpha: 0.7,
    zoomCallback() { syncZoom(this); }, ...extra,
  });
}

// a drag-zoom on one job chart zooms the others to the same generations
function syncZoom(g) {
  if (!Object.values(state.charts).includes(g)) return;  // the comparison chart zooms alone
  const win = g.isZoomed("x") ? g.xAxisRange() : null;
  for (const c of Object.values(state.charts)) if (c !== g) c.updateOptions({ dateWindow: win });
}

// what each job chart draws: series (report fields) per island, the dashed ones thinner
const JOB_CHARTS = [
  { key: "score", ylabel: "score", series: [{ field: "best_score" }] },
  { key: "mean", ylabel: "score", series: [{ field: "mean_score" }] },
  { key: "validation", ylabel: "score", optional: true,
    series: [{ field: "champion_score", name: "champion" }, { field: "validation_score", name: "this gen", dashed: true }] },
  { key: "steps", ylabel: "steps", series: [{ field: "best_steps" }] },
  { key: "size", ylabel: "nodes", series: [{ field: "mean_size", name: "mean" }, { field: "max_size", name: "max", dashed: true }] },
];

function islandList() {
  const n = state.spec ? state.spec.islands : 0;
  const seen = Object.keys(state.series).map(Number);
  return [...new Set([...Array(n).keys(), ...seen])].sort((a, b) => a - b);
}

function drawCharts() {
  const islands = islandList();
  const gens = new Set();
  for (const s of Object.values(state.series)) for (const p of s) gens.add(p.generation);
  const order = [...gens].sort((a, b) => a - b);
  const at = {};
  for (const [k, s] of Object.entries(state.series)) { at[k] = new Map(s.map(p => [p.generation, p])); }
  for (const c of JOB_CHARTS) {
    if (c.optional) {
      const any = Object.values(state.series).some(s => s.some(p => p.champion_score != null));
      $("validation-figure").hidden = !any;
      if (!any) continue;
    }
    const labels = ["generation"], colors = [], series = {}, visibility = [];
    for (const i of islands) for (const s of c.series) {
      const label = "island " + i + (s.name ? " " + s.name : "");
      labels.push(label); colors.push(COLORS[i % 10]); visibility.push(!state.hidden.has(i));
      if (s.dashed) series[label] = { strokePattern: [4, 3], strokeWidth: 1 };
    }
    const rows = order.map(g => {
      const row = [g];
      for (const i of islands) for (const s of c.series) {
        const p = at[i] && at[i].get(g);
        row.push(p && p[s.field] != null ? p[s.field] : null);
      }
      return row;
    });
    const div = $("chart-" + c.key);
    state.charts[c.key] = plot(state.charts[c.key], div, rows, labels, { colors, series, visibility, ylabel: c.ylabel });
  }
}

function drawIslandToggles() {
  const box = $("island-toggles");
  const islands = islandList();
  if (box.childElementCount === islands.length + 1) return;
  box.replaceChildren(el("span", { class: "muted" }, "Islands shown:"));
  for (const i of islands) {
    const lab = el("label", { style: "color:" + COLORS[i % 10] });
    const cb = el("input", { type: "checkbox", "data-island": i });
    cb.checked = !state.hidden.has(i);
    cb.onchange = () => { if (cb.checked) state.hidden.delete(i); else state.hidden.add(i); drawCharts(); };
    lab.append(cb, document.createTextNode(" " + i));
    box.append(lab);
  }
}

function destroyCharts() {
  for (const c of Object.values(state.charts)) c.destroy();
  state.charts = {};
}

$("reset-zoom").onclick = () => {
  for (const c of Object.values(state.charts)) c.updateOptions({ dateWindow: null, valueRange: null });
};

// --- the job list ----------------------------------------------------------------------

async function refreshJobs() {
  try {
    const h = await getJSON("/health");
    $("health").textContent = "store " + (h.store ? "ok" : "DOWN") + ", zenoh " + (h.zenoh ? "ok" : "DOWN");
    if (!$("list-view").hidden) {
      renderJobs((await getJSON("/api/v1/jobs?limit=50")).data);
      const ws = await getJSON("/api/v1/workers");
      $("workers").replaceChildren(...ws.data.filter(w => w.alive).map(w =>
        el("li", {}, w.id + (w.slots > 1 ? " (slot " + w.slot + " of " + w.slots + " on " + w.host + ")" : "") +
                     ": " + w.state + (w.job ? " (" + w.job + " island " + w.island + ")" : ""))));
    } else if (state.job && !TERMINAL.has(state.status)) {
      await refreshJob();
    }
  } catch (e) { $("health").textContent = String(e); }
}

// rows are kept (keyed by job id) and updated in place, so a tick or a click is never lost
// to a refresh
function renderJobs(jobs) {
  const body = document.querySelector("#jobs tbody");
  const old = new Map([...body.children].map(tr => [tr.dataset.job, tr]));
  const rows = jobs.map(j => {
    let tr = old.get(j.id);
    if (!tr) {
      tr = el("tr", { "data-job": j.id });
      const pick = el("input", { type: "checkbox", class: "pick", title: "compare this job" });
      pick.onchange = () => { if (pick.checked) state.picked.add(j.id); else state.picked.delete(j.id); updateCompareButton(); };
      const td = el("td"); td.append(pick);
      const link = el("td"); link.append(el("a", { href: "#/jobs/" + j.id }, j.id));
      tr.append(td, link, ...[0, 1, 2, 3, 4, 5].map(() => el("td")));
      tr.onclick = ev => { if (!ev.target.closest("input, a")) go("#/jobs/" + j.id); };
    }
    old.delete(j.id);
    const cells = tr.children;
    cells[0].firstChild.checked = state.picked.has(j.id);
    cells[2].textContent = j.name || "";
    cells[3].replaceChildren(el("span", { class: "status status-" + j.status }, j.status));
    if (j.placement && j.status === "queued") cells[3].append(el("div", { class: "placement small" }, j.placement));
    const bar = el("span", { class: "bar", style: "width:" + Math.round(60 * j.progress) + "px" });
    cells[4].replaceChildren(bar, document.createTextNode(" " + Math.round(100 * j.progress) + "%"));
    cells[5].textContent = j.best ? fmt(j.best.score) : "-";
    cells[6].textContent = String(j.spec.islands);
    cells[7].textContent = when(j, "created_at") || "";
    return tr;
  });
  for (const tr of old.values()) tr.remove();
  body.append(...rows);  // moves kept rows into order, adds new ones
  updateCompareButton();
}

function updateCompareButton() {
  const n = state.picked.size;
  $("compare").disabled = n < 2;
  $("compare").textContent = "Compare selected (" + n + ")";
}
$("compare").onclick = () => go("#/compare/" + [...state.picked].join(","));

// --- one job ---------------------------------------------------------------------------

function closeJob() {
  if (state.source) state.source.close();
  if (state.anim) cancelAnimationFrame(state.anim);
  destroyCharts();
  Object.assign(state, { job: null, doc: null, status: null, source: null, series: {}, flows: {},
                         best: null, path: null, anim: null, lastBest: null, hidden: new Set() });
}

async function openJob(id) {
  closeJob();
  state.job = id;
  for (const k of ["job-title", "job-status", "job-times", "best-figures", "best-text", "action-result"]) $(k).textContent = "";
  $("best-tree").replaceChildren(); $("island-toggles").replaceChildren(); $("room").replaceChildren();
  $("flow").replaceChildren();
  $("job-title").textContent = "Job " + id;
  let job;
  try { job = await getJSON("/api/v1/jobs/" + id); } catch (e) { $("job-status").textContent = String(e); return; }
  if (state.job !== id) return;
  state.spec = job.spec;
  showJob(job);
  drawIslandToggles();
  state.source = new EventSource(streamURL("/api/v1/jobs/" + id + "/events"));
  const src = state.source;
  src.addEventListener("generation", ev => onGeneration(JSON.parse(ev.data)));
  src.addEventListener("migration", ev => onMigration(JSON.parse(ev.data)));
  src.addEventListener("status", ev => {
    const d = JSON.parse(ev.data);
    if (TERMINAL.has(d.status)) setStatus(d.status, d.error);
    scheduleJobRefresh();
  });
  src.addEventListener("island", () => {});
  // the stream ends after the job ends: then stop EventSource from reconnecting forever
  src.onerror = () => { if (TERMINAL.has(state.status)) src.close(); };
  drawFlow();
}

async function refreshJob() {
  const id = state.job;
  const job = await getJSON("/api/v1/jobs/" + id);
  if (state.job === id) showJob(job);
}
let jobTimer = null;
function scheduleJobRefresh() {
  if (!jobTimer) jobTimer = setTimeout(() => { jobTimer = null; if (state.job) refreshJob().catch(() => {}); }, 200);
}

function showJob(job) {
  state.doc = job;
  $("job-title").textContent = "Job " + job.id + (job.name ? " (" + job.name + ")" : "");
  setStatus(job.status, job.error);
  const place = $("job-placement");
  place.hidden = !(job.placement && job.status === "queued");
  place.textContent = place.hidden ? "" : "Not placed yet: " + job.placement;
  const times = [["submitted", "created_at"], ["started", "started_at"], ["ended", "finished_at"]]
    .map(([w, f]) => when(job, f) ? w + " " + when(job, f) : null).filter(Boolean);
  if (job.started_at != null && job.finished_at != null)
    times.push("ran " + (job.finished_at - job.started_at).toFixed(1) + " s");
  const gens = job.islands.map(i => i.generation);
  if (gens.length) {
    const lo = Math.max(0, Math.min(...gens)), hi = Math.max(0, ...gens);
    times.push("generation " + (lo === hi ? hi : lo + "–" + hi) + " of " + job.spec.generations);
  }
  $("job-times").textContent = times.join(" · ");
}

// terminal states are final: a late or replayed event never turns one back
function setStatus(s, error) {
  if (TERMINAL.has(state.status) && !TERMINAL.has(s)) return;
  const was = state.status;
  state.status = s;
  const final = TERMINAL.has(s);
  const box = $("job-status");
  box.replaceChildren(el("span", { class: "status status-" + s }, s), document.createTextNode(final ? " (final)" : ""));
  if (error) box.append(el("div", { class: "error" }, error));
  $("cancel").hidden = final;
  if (final && was !== s) {
    loadBest();
    $("cancel-dialog").open && $("cancel-dialog").close();
  }
}

function onGeneration(g) {
  const s = state.series[g.island] || (state.series[g.island] = []);
  const i = s.findIndex(p => p.generation === g.generation);
  if (i >= 0) s[i] = g; else { s.push(g); if (s.length > 1 && s[s.length - 2].generation > g.generation) s.sort((a, b) => a.generation - b.generation); }
  scheduleDraw();
  if (state.lastBest === null || g.best_score > state.lastBest.score ||
      (g.best_score === state.lastBest.score && g.best_steps < state.lastBest.steps)) {
    state.lastBest = { score: g.best_score, steps: g.best_steps };
    scheduleBest();
  }
}

function onMigration(m) {
  const k = m.source + "->" + m.destination;
  state.flows[k] = (state.flows[k] || 0) + 1;
  scheduleDraw();
}

// at most a few redraws a second: a fast job sends dozens of reports a second, and a
// finished one replays its whole history at once
const DRAW_EVERY_MS = 250;
let drawPending = false, lastDraw = 0;
function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  setTimeout(() => requestAnimationFrame(() => {
    drawPending = false; lastDraw = performance.now();
    if (!state.job) return;
    drawIslandToggles(); drawCharts(); drawFlow();
  }), Math.max(0, DRAW_EVERY_MS - (performance.now() - lastDraw)));
}
let bestTimer = null;
function scheduleBest() { if (!bestTimer) bestTimer = setTimeout(() => { bestTimer = null; loadBest(); }, 700); }

function drawFlow() {
  const svg = $("flow");
  svg.replaceChildren();
  const n = state.spec ? state.spec.islands : 0;
  if (!n) return;
  const cx = 240, cy = 110, r = 80;
  const pos = i => [cx + r * Math.cos(2 * Math.PI * i / n - Math.PI / 2), cy + r * Math.sin(2 * Math.PI * i / n - Math.PI / 2)];
  let most = 1;
  for (const v of Object.values(state.flows)) most = Math.max(most, v);
  for (const [k, v] of Object.entries(state.flows)) {
    const [s, d] = k.split("->").map(Number);
    const [x1, y1] = pos(s), [x2, y2] = pos(d);
    const mx = (x1 + x2) / 2 + (y2 - y1) * 0.15, my = (y1 + y2) / 2 - (x2 - x1) * 0.15;
    const path = svgEl("path", { d: `M${x1},${y1} Q${mx},${my} ${x2},${y2}`, fill: "none", stroke: COLORS[s % 10],
                                 "stroke-width": 0.8 + 4 * v / most, opacity: 0.6, class: "flow" });
    path.append(svgEl("title", {}, `island ${s} → ${d}: ${v} batches`));
    svg.append(path);
  }
  for (let i = 0; i < n; i++) {
    const [x, y] = pos(i);
    svg.append(svgEl("circle", { cx: x, cy: y, r: 14, fill: COLORS[i % 10] }),
               svgEl("text", { x: x, y: y + 4, "text-anchor": "middle", fill: "#fff", "font-size": 11 }, String(i)));
  }
}

// --- cancel and download ---------------------------------------------------------------

$("cancel").onclick = () => {
  $("cancel-question").textContent = "Cancel job " + state.job + "? Its islands stop after their current generation.";
  $("cancel-token").value = tokenInput.value;
  $("cancel-error").textContent = "";
  $("cancel-dialog").showModal();
  $("cancel-token").focus();
};

document.querySelector("#cancel-dialog form").onsubmit = async ev => {
  ev.preventDefault();
  const dialog = $("cancel-dialog");
  if (!ev.submitter || ev.submitter.value !== "confirm") { dialog.close(); return; }
  const token = $("cancel-token").value.trim();
  if (!token) { $("cancel-error").textContent = "the coordinator's token is needed to cancel"; return; }
  setToken(token);
  try {
    const r = await fetch("/api/v1/jobs/" + state.job + "/cancel", { method: "POST", headers: authHeaders() });
    if (r.status === 401 || r.status === 403) { $("cancel-error").textContent = "the token was refused (HTTP " + r.status + ")"; return; }
    const d = await r.json();
    dialog.close();
    $("action-result").textContent = r.ok ? "cancel sent: the islands stop after their current generation" : "HTTP " + r.status + ": " + d.detail;
    if (r.ok) showJob(d);
    scheduleJobRefresh();
  } catch (e) { $("cancel-error").textContent = String(e); }
};

// fetched with the token (closed reads need it for reads too) and saved from a blob URL
$("download").onclick = async () => {
  const id = state.job, out = $("action-result");
  out.textContent = "preparing the zip…";
  try {
    const r = await fetch("/api/v1/jobs/" + id + "/export", { headers: authHeaders() });
    if (!r.ok) { out.textContent = "download failed: HTTP " + r.status + (r.status === 401 || r.status === 403 ? " (enter the token)" : ""); return; }
    const url = URL.createObjectURL(await r.blob());
    const a = el("a", { href: url, download: id + ".zip" });
    document.body.append(a); a.click(); a.remove();
    setTimeout(() => URL.revokeObjectURL(url), 60_000);
    out.textContent = "downloaded " + id + ".zip";
  } catch (e) { out.textContent = String(e); }
};

// --- best program: text, tree, path animation ----------------------------------------

async function loadBest() {
  const id = state.job;
  if (!id) return;
  try {
    const best = await getJSON("/api/v1/jobs/" + id + "/best");
    if (state.job !== id) return;
    state.best = best;
    $("best-text").textContent = best.program;
    const where = best.validated ? "validation score " : "score ";
    let figures = where + (best.validation_score ?? best.score).toFixed(2) + ", " + best.steps + " steps, island " + best.island;
    if (best.pick_score != null) figures += ", pick score " + best.pick_score.toFixed(2);
    if (best.learning_score != null) figures += ", learning " + best.learning_score.toFixed(2);
    if (best.test_score != null) figures += ", held-out " + best.test_score.toFixed(2);
    if (best.gain) {
      const signed = v => (v >= 0 ? "+" : "") + v.toFixed(2);
      const parts = Object.entries(best.gain).map(([set, v]) => (set === "test" ? "held-out" : set) + " " + signed(v));
      figures += "; gain over the best initial program: " + parts.join(", ");
    }
    if (best.spearman && best.spearman.rho != null) figures += "; validation/held-out rank correlation " + best.spearman.rho.toFixed(2);
    $("best-figures").textContent = figures + (TERMINAL.has(state.status) ? " (final)" : " (so far)");
    $("best-tree").replaceChildren(tree(parse(best.program)));
    const sel = $("room");
    const rooms = (best.rooms || []).map(r => r.room);
    if (sel.options.length !== rooms.length) {
      sel.replaceChildren(...rooms.map(r => el("option", { value: r }, r)));
      sel.onchange = () => loadPath();
    }
    loadPath();
  } catch (e) { /* no results yet */ }
}

function parse(text) {
  const tokens = text.replace(/\(/g, " ( ").replace(/\)/g, " ) ").trim().split(/\s+/);
  let i = 0;
  function node() {
    const t = tokens[i++];
    if (t !== "(") return { name: t, kids: [] };
    const n = { name: tokens[i++], kids: [] };
    while (tokens[i] !== ")") n.kids.push(node());
    i++;
    return n;
  }
  return node();
}

function tree(n) {
  const ul = el("ul");
  const li = el("li");
  li.append(el("span", { class: n.kids.length ? "fn" : "" }, n.name));
  for (const k of n.kids) li.append(tree(k));
  ul.append(li);
  return ul;
}

async function loadPath() {
  const id = state.job;
  const room = $("room").value;
  const url = "/api/v1/jobs/" + id + "/best/path" + (room ? "?room=" + encodeURIComponent(room) : "");
  const path = await getJSON(url);
  if (state.job !== id) return;
  state.path = path;
  if (state.anim) cancelAnimationFrame(state.anim);
  let step = 0;
  const total = state.path.path.length;
  const tick = () => {
    if (state.path !== path) return;
    step = Math.min(total, step + Math.max(1, Math.round(total / 240)));
    drawPath(step);
    if (step < total) state.anim = requestAnimationFrame(tick);
  };
  state.anim = requestAnimationFrame(tick);
}

function drawPath(upto) {
  const p = state.path, cv = $("path"), ctx = cv.getContext("2d");
  const g = p.grid, w = g.ncols * g.cell, h = g.nrows * g.cell;
  const s = Math.min((cv.width - 20) / w, (cv.height - 20) / h);
  const X = x => 10 + (x - g.xmin) * s, Y = y => cv.height - 10 - (y - g.ymin) * s;
  ctx.clearRect(0, 0, cv.width, cv.height);
  const seen = new Set();
  const cellOf = (x, y) => Math.floor((x - g.xmin) / g.cell) + "," + Math.floor((y - g.ymin) / g.cell);
  for (let k = 0; k < upto; k++) seen.add(cellOf(p.path[k][0], p.path[k][1]));
  for (const [i, j] of p.target_cells) {
    ctx.fillStyle = seen.has(i + "," + j) ? "#7fd17f" : (upto >= p.path.length ? "#f4a3a3" : "#dde8f5");
    ctx.fillRect(X(g.xmin + i * g.cell), Y(g.ymin + (j + 1) * g.cell), g.cell * s, g.cell * s);
  }
  ctx.strokeStyle = "#000"; ctx.lineWidth = 2.5;
  for (const [x1, y1, x2, y2] of p.walls) { ctx.beginPath(); ctx.moveTo(X(x1), Y(y1)); ctx.lineTo(X(x2), Y(y2)); ctx.stroke(); }
  ctx.strokeStyle = "#1f77b4"; ctx.lineWidth = 1.2; ctx.beginPath();
  for (let k = 0; k < upto; k++) { const [x, y] = p.path[k]; if (k) ctx.lineTo(X(x), Y(y)); else ctx.moveTo(X(x), Y(y)); }
  ctx.stroke();
  const [x, y] = p.path[Math.max(0, upto - 1)];
  ctx.fillStyle = "#ff7f0e"; ctx.beginPath(); ctx.arc(X(x), Y(y), 0.2 * s, 0, 2 * Math.PI); ctx.fill();
  cv.dataset.drawnSteps = String(upto);
}

// --- comparing jobs --------------------------------------------------------------------

const REDUCE = {  // one value per job and generation, over the islands that reported it
  best_score: vs => Math.max(...vs),
  mean_score: vs => vs.reduce((a, b) => a + b, 0) / vs.length,
  champion_score: vs => Math.max(...vs),
};

// every generation report of a job, a page at a time
async function allGenerations(id) {
  const out = [], page = 10000;
  for (let offset = 0; ; offset += page) {
    const rows = await getJSON(`/api/v1/jobs/${id}/generations?limit=${page}&offset=${offset}`);
    out.push(...rows);
    if (rows.length < page) return out;
  }
}

function closeCompare() {
  const cmp = state.compare;
  state.compare = null;
  if (!cmp) return;
  clearTimeout(cmp.timer);
  if (cmp.chart) cmp.chart.destroy();
}

async function openCompare(ids) {
  closeCompare();
  const cmp = state.compare = { ids, jobs: {}, reports: {}, chart: null, timer: null };
  $("chart-compare").replaceChildren(); $("legend-compare").replaceChildren();
  document.querySelector("#compare-jobs tbody").replaceChildren();
  await refreshCompare(cmp);
}

async function refreshCompare(cmp) {
  if (state.compare !== cmp) return;
  try {
    await Promise.all(cmp.ids.map(async id => {
      const [job, reports] = await Promise.all([getJSON("/api/v1/jobs/" + id), allGenerations(id)]);
      cmp.jobs[id] = job; cmp.reports[id] = reports;
    }));
  } catch (e) { $("compare-caption").textContent = String(e); return; }
  if (state.compare !== cmp) return;
  drawCompare(cmp);
  // live while any compared job still runs
  if (cmp.ids.some(id => !TERMINAL.has(cmp.jobs[id].status)))
    cmp.timer = setTimeout(() => refreshCompare(cmp), 3000);
}

function drawCompare(cmp) {
  const field = $("compare-field").value;
  $("compare-caption").textContent = $("compare-field").selectedOptions[0].textContent.replace(/ \(.*/, "") +
    " per generation, one colour per job";
  const perJob = cmp.ids.map(id => {
    const byGen = new Map();
    for (const r of cmp.reports[id] || []) {
      if (r[field] == null) continue;
      if (!byGen.has(r.generation)) byGen.set(r.generation, []);
      byGen.get(r.generation).push(r[field]);
    }
    return new Map([...byGen].map(([g, vs]) => [g, REDUCE[field](vs)]));
  });
  const gens = [...new Set(perJob.flatMap(m => [...m.keys()]))].sort((a, b) => a - b);
  const labels = ["generation", ...cmp.ids.map(id => id + (cmp.jobs[id].name ? " " + cmp.jobs[id].name : ""))];
  const colors = cmp.ids.map((_, k) => COLORS[k % 10]);
  const rows = gens.map(g => [g, ...perJob.map(m => m.has(g) ? m.get(g) : null)]);
  const body = document.querySelector("#compare-jobs tbody");
  body.replaceChildren(...cmp.ids.map((id, k) => {
    const j = cmp.jobs[id], tr = el("tr", { "data-job": id });
    const swatch = el("td"); swatch.append(el("span", { class: "swatch", style: "background:" + colors[k] }));
    const link = el("td"); link.append(el("a", { href: "#/jobs/" + id }, id));
    tr.append(swatch, link, el("td", {}, j.name || ""), el("td", {}, j.status + (TERMINAL.has(j.status) ? " (final)" : "")),
              el("td", {}, j.best ? fmt(j.best.score) : "-"), el("td", {}, String(j.spec.generations)));
    return tr;
  }));
  if (!rows.length) { $("legend-compare").textContent = "no generation reports yet"; return; }
  cmp.chart = plot(cmp.chart, $("chart-compare"), rows, labels, { colors, ylabel: field.includes("score") ? "score" : field });
}
$("compare-field").onchange = () => { if (state.compare) drawCompare(state.compare); };

// --- submit ----------------------------------------------------------------------------

$("submit").onclick = async () => {
  const out = $("submit-result");
  try {
    const r = await fetch("/api/v1/jobs", { method: "POST", body: $("spec").value,
      headers: { "Content-Type": "application/json", ...authHeaders() } });
    const d = await r.json();
    out.textContent = r.ok ? "submitted " + d.id : "HTTP " + r.status + ": " + JSON.stringify(d.detail);
    if (r.ok) go("#/jobs/" + d.id);
  } catch (e) { out.textContent = String(e); }
};

route();
setInterval(refreshJobs, 2000);
