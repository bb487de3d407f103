// islandgp dashboard: plain JavaScript, no external libraries, live over SSE.
"use strict";
const COLORS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                "#7f7f7f", "#bcbd22", "#17becf"];
const state = { job: null, source: null, series: {}, flows: {}, spec: null, rooms: [],
                best: null, path: null, anim: null, lastBest: null };

// The token (for submitting, and for reading when the coordinator closes reads) lives in
// this tab's sessionStorage only.
const tokenInput = document.getElementById("token");
tokenInput.value = sessionStorage.getItem("islandgp-token") || "";
tokenInput.onchange = () => { sessionStorage.setItem("islandgp-token", tokenInput.value); refreshJobs(); };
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

// --- jobs and workers ------------------------------------------------------------------

async function refreshJobs() {
  try {
    const h = await getJSON("/health");
    document.getElementById("health").textContent = "store " + (h.store ? "ok" : "DOWN") + ", zenoh " + (h.zenoh ? "ok" : "DOWN");
    const jobs = await getJSON("/api/v1/jobs?limit=50");
    const body = document.querySelector("#jobs tbody");
    body.replaceChildren();
    for (const j of jobs.data) {
      const tr = el("tr", { "data-job": j.id });
      if (j.id === state.job) tr.classList.add("selected");
      tr.append(el("td", {}, j.id), el("td", {}, j.name || ""), el("td", {}, j.status));
      const td = el("td");
      const bar = el("span", { class: "bar", style: "width:" + Math.round(60 * j.progress) + "px" });
      td.append(bar, document.createTextNode(" " + Math.round(100 * j.progress) + "%"));
      tr.append(td, el("td", {}, j.best ? j.best.score.toFixed(2) : "-"));
      tr.onclick = () => selectJob(j.id);
      body.append(tr);
    }
    if (!state.job && jobs.data.length) selectJob(jobs.data[0].id);
    const ws = await getJSON("/api/v1/workers");
    const ul = document.getElementById("workers");
    ul.replaceChildren(...ws.data.filter(w => w.alive).map(w =>
      el("li", {}, w.id + ": " + w.state + (w.job ? " (" + w.job + " island " + w.island + ")" : ""))));
  } catch (e) { document.getElementById("health").textContent = String(e); }
}

// --- one job ---------------------------------------------------------------------------

async function selectJob(id) {
  if (state.source) state.source.close();
  Object.assign(state, { job: id, series: {}, flows: {}, best: null, path: null, lastBest: null });
  const job = await getJSON("/api/v1/jobs/" + id);
  state.spec = job.spec;
  document.getElementById("job-panel").hidden = false;
  document.getElementById("job-title").textContent = "Job " + id + (job.name ? " (" + job.name + ")" : "");
  setStatus(job.status);
  for (const r of document.querySelectorAll("#jobs tbody tr")) r.classList.toggle("selected", r.dataset.job === id);
  state.source = new EventSource(streamURL("/api/v1/jobs/" + id + "/events"));
  state.source.addEventListener("generation", ev => onGeneration(JSON.parse(ev.data)));
  state.source.addEventListener("migration", ev => onMigration(JSON.parse(ev.data)));
  state.source.addEventListener("status", ev => { const d = JSON.parse(ev.data); setStatus(d.status); if (d.status === "finished") loadBest(true); });
  state.source.addEventListener("island", () => {});
  drawCharts(); drawFlow();
}

function setStatus(s) { document.getElementById("job-status").textContent = "status: " + s; }

function onGeneration(g) {
  const s = state.series[g.island] || (state.series[g.island] = []);
  const i = s.findIndex(p => p.generation === g.generation);
  if (i >= 0) s[i] = g; else { s.push(g); s.sort((a, b) => a.generation - b.generation); }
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

let drawPending = false;
function scheduleDraw() {
  if (drawPending) return;
  drawPending = true;
  requestAnimationFrame(() => { drawPending = false; drawCharts(); drawFlow(); });
}
let bestTimer = null;
function scheduleBest() { if (!bestTimer) bestTimer = setTimeout(() => { bestTimer = null; loadBest(false); }, 700); }

function lineChart(svg, field, yMax) {
  svg.replaceChildren();
  const W = 480, H = 220, L = 40, B = 25, T = 8, R = 8;
  const islands = Object.keys(state.series);
  const gens = state.spec ? state.spec.generations : 1;
  let top = yMax;
  if (top === undefined) { top = 1; for (const k of islands) for (const p of state.series[k]) top = Math.max(top, p[field]); }
  const x = g => L + (W - L - R) * g / Math.max(1, gens);
  const y = v => H - B - (H - B - T) * v / top;
  svg.append(svgEl("line", { x1: L, y1: H - B, x2: W - R, y2: H - B, stroke: "#999" }),
             svgEl("line", { x1: L, y1: T, x2: L, y2: H - B, stroke: "#999" }),
             svgEl("text", { x: L - 4, y: T + 8, "text-anchor": "end", "font-size": 10 }, String(Math.round(top))),
             svgEl("text", { x: L - 4, y: H - B, "text-anchor": "end", "font-size": 10 }, "0"),
             svgEl("text", { x: W - R, y: H - 8, "text-anchor": "end", "font-size": 10 }, "generation " + gens));
  islands.forEach((k, n) => {
    const pts = state.series[k].filter(p => p[field] !== null && p[field] !== undefined)
      .map(p => x(p.generation).toFixed(1) + "," + y(p[field]).toFixed(1)).join(" ");
    svg.append(svgEl("polyline", { points: pts, fill: "none", stroke: COLORS[n % 10], "stroke-width": 1.6, class: "series", "data-island": k }));
    svg.append(svgEl("text", { x: L + 6 + 52 * n, y: T + 10, fill: COLORS[n % 10], "font-size": 10 }, "island " + k));
  });
}

function drawCharts() {
  lineChart(document.getElementById("chart-score"), "best_score", 100);
  lineChart(document.getElementById("chart-steps"), "best_steps");
  const validated = Object.values(state.series).some(s => s.some(p => p.champion_score != null));
  document.getElementById("validation-figure").hidden = !validated;
  if (validated) lineChart(document.getElementById("chart-validation"), "champion_score", 100);
}

function drawFlow() {
  const svg = document.getElementById("flow");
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
    svg.append(svgEl("path", { d: `M${x1},${y1} Q${mx},${my} ${x2},${y2}`, fill: "none", stroke: COLORS[s % 10],
                               "stroke-width": 0.8 + 4 * v / most, opacity: 0.6, class: "flow" }));
  }
  for (let i = 0; i < n; i++) {
    const [x, y] = pos(i);
    svg.append(svgEl("circle", { cx: x, cy: y, r: 14, fill: COLORS[i % 10] }),
               svgEl("text", { x: x, y: y + 4, "text-anchor": "middle", fill: "#fff", "font-size": 11 }, String(i)));
  }
}

// --- best program: text, tree, path animation ----------------------------------------

async function loadBest(final) {
  if (!state.job) return;
  try {
    const best = await getJSON("/api/v1/jobs/" + state.job + "/best");
    state.best = best;
    document.getElementById("best-text").textContent = best.program;
    const where = best.validated ? "validation score " : "score ";
    let figures = where + best.score.toFixed(2) + ", " + best.steps + " steps, island " + best.island;
    if (best.learning_score != null) figures += ", learning " + best.learning_score.toFixed(2);
    if (best.test_score != null) figures += ", held-out " + best.test_score.toFixed(2);
    document.getElementById("best-figures").textContent = figures + (final ? " (final)" : " (so far)");
    document.getElementById("best-tree").replaceChildren(tree(parse(best.program)));
    const sel = document.getElementById("room");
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
  const room = document.getElementById("room").value;
  const url = "/api/v1/jobs/" + state.job + "/best/path" + (room ? "?room=" + encodeURIComponent(room) : "");
  state.path = await getJSON(url);
  if (state.anim) cancelAnimationFrame(state.anim);
  let step = 0;
  const total = state.path.path.length;
  const tick = () => {
    step = Math.min(total, step + Math.max(1, Math.round(total / 240)));
    drawPath(step);
    if (step < total) state.anim = requestAnimationFrame(tick);
  };
  state.anim = requestAnimationFrame(tick);
}

function drawPath(upto) {
  const p = state.path, cv = document.getElementById("path"), ctx = cv.getContext("2d");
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

// --- submit ----------------------------------------------------------------------------

document.getElementById("submit").onclick = async () => {
  const out = document.getElementById("submit-result");
  try {
    const r = await fetch("/api/v1/jobs", { method: "POST", body: document.getElementById("spec").value,
      headers: { "Content-Type": "application/json", ...authHeaders() } });
    const d = await r.json();
    out.textContent = r.ok ? "submitted " + d.id : "HTTP " + r.status + ": " + JSON.stringify(d.detail);
    if (r.ok) { await refreshJobs(); selectJob(d.id); }
  } catch (e) { out.textContent = String(e); }
};

refreshJobs();
setInterval(refreshJobs, 2000);
