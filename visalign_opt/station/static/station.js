// The operator station's page: start and abort runs, follow them over server-sent events,
// draw the cameras (with the detected ring and cross) and the traces on canvases.
// Plain JavaScript, no libraries: nothing is fetched from the internet.
"use strict";

const $ = (id) => document.getElementById(id);
const JOINTS = ["U", "V", "W", "X"];
const COLORS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd"];
const TACT_PARTS = ["capture", "vision", "planning", "motion", "settling"];
const TACT_COLORS = ["#8c9cb0", "#f0a202", "#7b4fa0", "#1f77b4", "#2ca02c"];
const LANE_STYLE = [{ x: "#1f77b4", y: "#d62728", phi: "#2ca02c" },
                    { x: "#6baed6", y: "#fc9272", phi: "#a1d99b" }];

const view = {
  run: null, source: null, lane: -1, lanes: [], samples: null, looks: [], tolerance: null,
};

function emptySamples() { return { t: [], q_ref: [], encoders: [], u: [], internal: [] }; }

// -- the form --------------------------------------------------------------------------------
function value(id) {
  const text = $(id).value.trim();
  const n = Number(text);
  return text !== "" && Number.isFinite(n) ? n : text;
}

function request() {
  return {
    world: $("world").value, seed: value("seed"), dx_um: value("dx"), dy_um: value("dy"),
    dphi_urad: value("dphi"), controller: $("controller").value,
    compare: $("compare").value === "" ? null : $("compare").value, speed: value("speed"),
  };
}

function manualInputs() {
  const manual = $("world").value === "manual";
  for (const id of ["dx", "dy", "dphi"]) { $(id).disabled = !manual; }
}

function say(text) { $("message").textContent = text || ""; }

function setStatus(text, kind) {
  const el = $("status");
  el.textContent = text;
  el.className = "status " + (kind || "");
}

async function api(method, url, body) {
  const options = { method, headers: {} };
  if (body !== undefined) {
    options.headers["Content-Type"] = "application/json";
    options.body = JSON.stringify(body);
  }
  const response = await fetch(url, options);
  let data = null;
  try { data = await response.json(); } catch (err) { data = null; }
  if (!response.ok) {
    throw new Error((data && data.error) || `${method} ${url}: HTTP ${response.status}`);
  }
  return data;
}

// -- cameras ---------------------------------------------------------------------------------
function digest(ctx, w, h) {
  // a cheap checksum of the drawn pixels (the test compares looks by it)
  const data = ctx.getImageData(0, 0, w, h).data;
  let a = 1, b = 0;
  for (let i = 0; i < data.length; i += 16) { a = (a + data[i]) % 65521; b = (b + a) % 65521; }
  return ((b << 16) | a).toString(16);
}

function drawMarks(ctx, det, s) {
  ctx.lineWidth = 2;
  if (det.circle) {
    const [cx, cy] = det.circle;
    const r = det.circle_radii ? 0.5 * (det.circle_radii[0] + det.circle_radii[1]) : 95;
    ctx.strokeStyle = "#00e5ff";
    ctx.beginPath(); ctx.arc(cx * s, cy * s, r * s, 0, 2 * Math.PI); ctx.stroke();
    ctx.beginPath(); ctx.arc(cx * s, cy * s, 3, 0, 2 * Math.PI); ctx.stroke();
  }
  if (det.cross) {
    const [x, y] = det.cross;
    const a = det.cross_angle || 0, L = 55 * s;
    ctx.strokeStyle = "#ffcc00";
    ctx.beginPath();
    for (const t of [a, a + Math.PI / 2]) {
      ctx.moveTo(x * s - L * Math.cos(t), y * s - L * Math.sin(t));
      ctx.lineTo(x * s + L * Math.cos(t), y * s + L * Math.sin(t));
    }
    ctx.stroke();
  }
}

function fmt(p) { return p ? `(${p[0].toFixed(3)}, ${p[1].toFixed(3)})` : "—"; }

const drawing = {};  // camera -> the promise of its last draw: frames are drawn in order

function showFrame(frame) {
  const previous = drawing[frame.camera] || Promise.resolve();
  drawing[frame.camera] = previous.then(() => drawFrame(frame));
}

function drawFrame(frame) {
  const canvas = $(`camera-${frame.camera}`);
  if (!canvas) { return Promise.resolve(); }
  return new Promise((resolve) => {
    const img = new Image();
    img.onerror = () => resolve();
    img.onload = () => {
      const ctx = canvas.getContext("2d");
      ctx.drawImage(img, 0, 0, canvas.width, canvas.height);
      const info = $(`camera-${frame.camera}-info`);
      if (frame.kind === "look" && frame.detection) {
        const d = frame.detection;
        const digits = digest(ctx, canvas.width, canvas.height);
        drawMarks(ctx, d, canvas.width / frame.width);
        const looks = canvas.dataset.looks ? canvas.dataset.looks.split(",") : [];
        looks.push(`${view.lane}.${frame.look}:${digits}`);
        canvas.dataset.looks = looks.join(",");
        info.textContent = `camera ${frame.camera} · look ${frame.look} · ${d.status} · ring ` +
          `${fmt(d.circle)} px · cross ${fmt(d.cross)} px · vision ${Number(d.vision_ms).toFixed(1)} ms`;
      } else if (frame.kind === "live") {
        info.textContent = `camera ${frame.camera} · live · stage time ${frame.t.toFixed(3)} s`;
      } else {
        info.textContent = `camera ${frame.camera} · ${frame.kind}: the stage at home`;
      }
      canvas.dataset.frames = String(Number(canvas.dataset.frames) + 1);
      canvas.dataset.kind = frame.kind;
      resolve();
    };
    img.src = "data:image/jpeg;base64," + frame.jpeg;
  });
}

// -- plots -----------------------------------------------------------------------------------
function niceRange(lo, hi) {
  if (!Number.isFinite(lo) || !Number.isFinite(hi)) { return [0, 1]; }
  if (hi - lo < 1e-12) { const m = Math.abs(lo) * 0.1 + 1e-3; return [lo - m, hi + m]; }
  const pad = 0.05 * (hi - lo);
  return [lo - pad, hi + pad];
}

function ticks(lo, hi, n) {
  const step0 = (hi - lo) / n, mag = Math.pow(10, Math.floor(Math.log10(step0)));
  const step = [1, 2, 5, 10].map((k) => k * mag).find((s) => s >= step0) || step0;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9 * step; v += step) { out.push(v); }
  return out;
}

function plot(canvas, series, opts) {
  // series: [{x: [], y: [], color, dash, marker ("dot"|"ring"), label}]
  const ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height, L = 58, R = 10, T = 10, B = 28;
  ctx.clearRect(0, 0, W, H);
  const log = !!opts.log;
  const tf = (v) => (log ? Math.log10(Math.max(Math.abs(v), opts.floor || 1e-3)) : v);
  let xs = [], ys = [];
  for (const s of series) {
    s.x.forEach((x, i) => {
      const y = s.y[i];
      if (x !== null && y !== null && Number.isFinite(x) && Number.isFinite(y)) { xs.push(x); ys.push(tf(y)); }
    });
  }
  for (const b of opts.bands || []) { ys.push(tf(b[0])); ys.push(tf(b[1])); }
  const [x0, x1] = opts.xrange || niceRange(Math.min(...xs), Math.max(...xs));
  const [y0, y1] = log ? [Math.floor(Math.min(...ys, -2)), Math.ceil(Math.max(...ys, 1))]
                       : niceRange(Math.min(...ys), Math.max(...ys));
  const px = (x) => L + (x - x0) / (x1 - x0 || 1) * (W - L - R);
  const py = (y) => H - B - (y - y0) / (y1 - y0 || 1) * (H - T - B);
  ctx.font = "11px system-ui, sans-serif";
  ctx.fillStyle = "#3d4650"; ctx.strokeStyle = "#e3e6ea"; ctx.lineWidth = 1;
  const yt = log ? Array.from({ length: y1 - y0 + 1 }, (_, i) => y0 + i) : ticks(y0, y1, 5);
  for (const v of yt) {
    ctx.beginPath(); ctx.moveTo(L, py(v)); ctx.lineTo(W - R, py(v)); ctx.stroke();
    const label = log ? (Math.pow(10, v) >= 1 ? Math.pow(10, v).toFixed(0) : Math.pow(10, v).toPrecision(1)) : +v.toPrecision(4);
    ctx.fillText(String(label), 2, py(v) + 4);
  }
  for (const v of opts.xticks || ticks(x0, x1, 6)) {
    ctx.fillText(String(+v.toPrecision(4)), px(v) - 8, H - 10);
  }
  if (opts.xlabel) { ctx.fillText(opts.xlabel, W - R - 70, H - 10); }
  for (const b of opts.bands || []) {
    ctx.fillStyle = b[2] || "rgba(46, 160, 67, 0.12)";
    ctx.fillRect(L, py(tf(b[1])), W - L - R, py(tf(b[0])) - py(tf(b[1])));
  }
  for (const s of series) {
    ctx.strokeStyle = s.color; ctx.fillStyle = s.color; ctx.lineWidth = s.width || 1.5;
    ctx.setLineDash(s.dash ? [5, 4] : []);
    ctx.beginPath();
    let pen = false;
    s.x.forEach((x, i) => {
      const y = s.y[i];
      if (x === null || y === null || !Number.isFinite(y)) { pen = false; return; }
      const X = px(x), Y = py(tf(y));
      if (pen) { ctx.lineTo(X, Y); } else { ctx.moveTo(X, Y); pen = true; }
    });
    ctx.stroke();
    ctx.setLineDash([]);
    if (s.marker) {
      s.x.forEach((x, i) => {
        const y = s.y[i];
        if (y === null || !Number.isFinite(y)) { return; }
        ctx.beginPath(); ctx.arc(px(x), py(tf(y)), 4, 0, 2 * Math.PI);
        if (s.marker === "dot") { ctx.fill(); } else { ctx.stroke(); }
      });
    }
  }
  let lx = L + 6;
  for (const s of series) {
    if (!s.label) { continue; }
    ctx.fillStyle = s.color; ctx.fillText(s.label, lx, T + 10);
    lx += ctx.measureText(s.label).width + 12;
  }
}

function column(rows, j) { return rows.map((r) => (r ? r[j] : null)); }

function drawTraces() {
  const s = view.samples;
  const t = s.t;
  const xr = t.length ? niceRange(t[0], t[t.length - 1]) : [0, 1];
  const joints = [];
  JOINTS.forEach((name, j) => {
    joints.push({ x: t, y: column(s.q_ref, j), color: COLORS[j], dash: true });
    joints.push({ x: t, y: column(s.encoders, j), color: COLORS[j], label: name });
  });
  plot($("joints"), joints, { xrange: xr, xlabel: "stage time [s]" });
  plot($("forces"), JOINTS.map((name, j) => ({ x: t, y: column(s.u, j), color: COLORS[j], label: name })),
       { xrange: xr, xlabel: "stage time [s]" });
  plot($("internal-force"), [{ x: t, y: s.internal, color: "#444", label: "nᵀf" }],
       { xrange: xr, xlabel: "stage time [s]" });
  $("internal-force").dataset.points = String(t.length);
}

function drawLooks() {
  const series = [];
  let points = 0;
  view.lanes.forEach((lane, k) => {
    const cycles = lane.cycles || [];
    const style = LANE_STYLE[k % LANE_STYLE.length];
    const idx = cycles.map((c) => c.index);
    const tag = view.lanes.length > 1 ? ` (${lane.controller})` : "";
    for (const [key, field, unit] of [["x", "x_um", "µm"], ["y", "y_um", "µm"], ["phi", "phi_urad", "µrad"]]) {
      series.push({ x: idx, y: cycles.map((c) => (c.measured ? Math.abs(c.measured[field]) : null)),
                    color: style[key], marker: "dot", label: `|Δ${key === "phi" ? "φ" : key}| ${unit}${tag}` });
      series.push({ x: idx, y: cycles.map((c) => Math.abs(c.true[field])), color: style[key],
                    marker: "ring", dash: true });
    }
    points = Math.max(points, cycles.filter((c) => c.measured).length);
  });
  const n = Math.max(1, ...view.lanes.map((l) => (l.cycles || []).length));
  plot($("misalignment"), series, { log: true, floor: 1e-3, xrange: [-0.3, n - 0.7],
       xticks: Array.from({ length: n }, (_, i) => i), xlabel: "look",
       bands: [[1e-3, 1, "rgba(46, 160, 67, 0.14)"], [1, 5, "rgba(46, 160, 67, 0.06)"]] });
  $("misalignment").dataset.points = String(points);
  drawTact();
}

function drawTact() {
  const canvas = $("tact"), ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height, L = 58, B = 28, T = 22;
  ctx.clearRect(0, 0, W, H);
  const bars = [];
  view.lanes.forEach((lane, k) => (lane.cycles || []).filter((c) => !c.after_hold).forEach((c) => {
    bars.push({ label: (view.lanes.length > 1 ? `${lane.controller} ` : "") + c.index, t: c.timing_ms });
  }));
  const total = (b) => TACT_PARTS.reduce((a, p) => a + (b.t[p] || 0), 0);
  const top = Math.max(10, ...bars.map(total)) * 1.1;
  const bw = Math.min(60, (W - L - 10) / Math.max(bars.length, 1) - 8);
  ctx.font = "11px system-ui, sans-serif";
  ctx.fillStyle = "#3d4650";
  for (const v of ticks(0, top, 5)) {
    const y = H - B - v / top * (H - T - B);
    ctx.fillText(String(+v.toPrecision(4)), 2, y + 4);
    ctx.strokeStyle = "#e3e6ea"; ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(W - 10, y); ctx.stroke();
  }
  bars.forEach((b, i) => {
    let y = H - B;
    const x = L + 6 + i * (bw + 8);
    TACT_PARTS.forEach((p, j) => {
      const h = (b.t[p] || 0) / top * (H - T - B);
      ctx.fillStyle = TACT_COLORS[j]; ctx.fillRect(x, y - h, bw, h); y -= h;
    });
    ctx.fillStyle = "#3d4650";
    ctx.fillText(b.label, x, H - 10);
    ctx.fillText(total(b).toFixed(0), x, y - 3);
  });
  let lx = L + 6;
  TACT_PARTS.forEach((p, j) => { ctx.fillStyle = TACT_COLORS[j]; ctx.fillText(p, lx, 12); lx += ctx.measureText(p).width + 12; });
  canvas.dataset.cycles = String(bars.length);
}

// -- results -----------------------------------------------------------------------------------
function num(v, digits) { return v === null || v === undefined ? "—" : Number(v).toFixed(digits); }

function laneRow(lane) {
  const m = lane.metrics || {};
  return [lane.label, lane.status, m.cycles ?? "—", num(m.tact_s !== undefined ? m.tact_s * 1e3 : null, 0),
          num(m.residual_xy_um, 3), num(m.residual_phi_urad, 2), num(m.peak_internal_N, 1),
          num(m.hold_final_internal_N, 2), num(lane.realtime_factor, 2),
          lane.stop ? num(lane.stop.stop_time_s * 1e3, 1) : "—"];
}

const HEAD = ["controller", "status", "moves", "tact [ms]", "true resid. xy [µm]", "true resid. φ [µrad]",
              "peak |nᵀf| [N]", "nᵀf after hold [N]", "× real time", "abort stop [ms]"];

function table(rows) {
  const esc = (s) => String(s).replace(/[&<>]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;" })[c]);
  return "<table><tr>" + HEAD.map((h) => `<th>${esc(h)}</th>`).join("") + "</tr>" +
    rows.map((r) => "<tr>" + r.map((c) => `<td>${esc(c)}</td>`).join("") + "</tr>").join("") + "</table>";
}

function drawResult() {
  const done = view.lanes.filter((l) => ["aligned", "failed", "aborted", "error"].includes(l.status));
  $("result").innerHTML = done.length ? table(done.map(laneRow)) : "running…";
  $("compare-table").textContent = view.lanes.length > 1 ?
    "side-by-side: both controllers ran on the same world (same seed, same simulated hardware)" : "";
}

// -- the run ---------------------------------------------------------------------------------
function statusText(u) {
  const lane = view.lanes[view.lane];
  if (!u.done) {
    const what = lane ? `${lane.label}${lane.phase ? " · " + lane.phase : ""}` : "";
    return [`${u.status} — ${what}`, u.status];
  }
  const parts = view.lanes.map((l) => `${l.label}: ${l.status}${l.message ? " (" + l.message + ")" : ""}`);
  return [`${u.status} — ${parts.join("; ")}`, u.status];
}

function onUpdate(u) {
  if (u.lane !== view.lane) {
    view.lane = u.lane;
    view.samples = emptySamples();
  }
  if (u.lanes) { view.lanes = u.lanes; drawLooks(); drawResult(); }
  if (u.samples) {
    const s = view.samples;
    if (u.samples.start === s.t.length) {
      for (const k of Object.keys(s)) { Array.prototype.push.apply(s[k], u.samples[k]); }
    }
    drawTraces();
  }
  for (const f of u.frames || []) { showFrame(f); }
  for (const line of u.log || []) {
    const t = line.t === null || line.t === undefined ? "" : `[${line.t.toFixed(4)} s] `;
    $("log").textContent += `${t}${line.text}\n`;
    $("log").scrollTop = $("log").scrollHeight;
  }
  const [text, kind] = statusText(u);
  setStatus(text, kind);
  if (u.done) { finish(); }
}

function finish() {
  if (view.source) { view.source.close(); view.source = null; }
  $("start").disabled = false;
  $("abort").disabled = true;
}

function follow(run) {
  view.run = run;
  view.lane = -1;
  view.lanes = [];
  view.samples = emptySamples();
  for (const c of [1, 2]) { $(`camera-${c}`).dataset.looks = ""; }
  $("log").textContent = "";
  const source = new EventSource(run.links.events);
  view.source = source;
  source.addEventListener("update", (ev) => onUpdate(JSON.parse(ev.data)));
  source.addEventListener("end", () => finish());
  source.onerror = () => {
    // the stream broke (server stopped): read the state once and stop following
    if (view.source !== source) { return; }
    source.close();
    view.source = null;
    api("GET", run.links.state).then((state) => {
      view.lanes = state.lanes; drawLooks(); drawResult();
      setStatus(`${state.status}`, state.status);
      if (state.done) { finish(); }
    }).catch((err) => say(err.message));
  };
}

async function checked() {
  // ask the server whether the form is a valid run (a 200 either way: no failed request)
  const verdict = await api("POST", "/api/check", request());
  if (!verdict.ok) { say(verdict.error); }
  return verdict.ok;
}

async function start() {
  say("");
  $("start").disabled = true;
  try {
    if (!(await checked())) { $("start").disabled = false; return; }
    const run = await api("POST", "/api/runs", request());
    $("abort").disabled = false;
    setStatus("preparing", "preparing");
    follow(run);
  } catch (err) {
    say(err.message);
    $("start").disabled = false;
  }
}

async function abort() {
  if (!view.run) { return; }
  try { await api("POST", view.run.links.abort); } catch (err) { say(err.message); }
}

async function preview() {
  if (view.source) { return; }
  try {
    if (!(await checked())) { return; }
    const data = await api("POST", "/api/preview", request());
    data.frames.forEach(showFrame);
    say("");
  } catch (err) { say(err.message); }
}

async function warmth() {
  try {
    const h = await api("GET", "/api/health");
    $("warm").textContent = h.warm ? "" : "building the compiled kernels (first start only)…";
    if (!h.warm) { setTimeout(warmth, 1000); }
  } catch (err) { $("warm").textContent = ""; }
}

async function defaults() {
  // the manual world starts from the server's defaults (the paper's Fig. 14 start)
  try {
    const o = await api("GET", "/api/options");
    $("dx").value = +o.defaults.dx_um.toPrecision(6);
    $("dy").value = +o.defaults.dy_um.toPrecision(6);
    $("dphi").value = +o.defaults.dphi_urad.toPrecision(6);
  } catch (err) { say(err.message); }
}

function init() {
  $("start").addEventListener("click", start);
  $("abort").addEventListener("click", abort);
  $("world").addEventListener("change", () => { manualInputs(); preview(); });
  for (const id of ["seed", "dx", "dy", "dphi"]) { $(id).addEventListener("change", preview); }
  manualInputs();
  view.samples = emptySamples();
  drawTraces();
  drawLooks();
  preview();
  warmth();
  defaults();
}

init();
