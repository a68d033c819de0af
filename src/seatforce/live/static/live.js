// The operator's page of `seatforce live --serve`: polls /data about seven
// times a second (and /frame.jpg when a new frame is there) and draws the last 10 s of the twelve quantities with
// their 95 % bands on <canvas> elements, each extensor thrust shaded from its onset to its end (an open one to
// the newest row) with its peak marked and its values written.  Plain JavaScript, nothing fetched from other hosts.
"use strict";
const WINDOW_S = 10.0;
const PANELS = [
  {title: "normal forces (N)", names: ["F_aN", "F_BN", "F_CN"]},
  {title: "tangential forces (N)", names: ["F_aT", "F_BT", "F_CT"]},
  {title: "joint forces (N)", names: ["F_kx", "F_ky", "F_hx", "F_hy"]},
  {title: "joint torques (N m)", names: ["tau_k", "tau_h"]},
];
const COLOURS = {
  F_aN: "#d62728", F_BN: "#1f77b4", F_CN: "#2ca02c",
  F_aT: "#e377c2", F_BT: "#17becf", F_CT: "#bcbd22",
  F_kx: "#8c564b", F_ky: "#7f7f7f", F_hx: "#ff7f0e", F_hy: "#9467bd",
  tau_k: "#9400d3", tau_h: "#ff8c00",
};
let names = null, session = null, lastSeq = -1;
let rows = [];            // [t, x[12], lo[12], hi[12]]
let frameSeq = -1, lastOk = 0;
let thrusts = [];         // {onset_s, detected_s, peak_s, end_s, peak_F_CN, ..., open, complete}
const THRUST_FILL = "rgba(255, 165, 0, 0.16)", THRUST_LINE = "#c05800";

function hexA(hex, a) {
  const n = parseInt(hex.slice(1), 16);
  return `rgba(${n >> 16}, ${(n >> 8) & 255}, ${n & 255}, ${a})`;
}

function niceTicks(lo, hi, n) {
  const span = hi - lo, raw = span / n, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map(s => s * mag).find(s => span / s <= n) || 10 * mag;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + 1e-9 * span; v += step) out.push(v);
  return out;
}

function draw(canvas, panel) {
  const ctx = canvas.getContext("2d"), W = canvas.width, H = canvas.height;
  const L = 56, R = 8, T = 20, B = 22, pw = W - L - R, ph = H - T - B;
  ctx.clearRect(0, 0, W, H);
  ctx.font = "12px sans-serif"; ctx.fillStyle = "#333"; ctx.textBaseline = "alphabetic";
  ctx.fillText(panel.title, L, 14);
  if (!names || rows.length === 0) {
    ctx.fillStyle = "#999"; ctx.fillText("waiting for rows\u2026", L + 10, T + ph / 2); return;
  }
  const t1 = rows[rows.length - 1][0], t0 = t1 - WINDOW_S;
  const idx = panel.names.map(n => names.indexOf(n));
  let ylo = Infinity, yhi = -Infinity;
  for (const r of rows) {
    if (r[0] < t0) continue;
    for (const j of idx) for (const v of [r[1][j], r[2][j], r[3][j]])
      if (v !== null) { ylo = Math.min(ylo, v); yhi = Math.max(yhi, v); }
  }
  if (!isFinite(ylo)) { ylo = -1; yhi = 1; }
  if (yhi - ylo < 1e-6) { ylo -= 1; yhi += 1; }
  const pad = 0.06 * (yhi - ylo); ylo -= pad; yhi += pad;
  const X = t => L + (t - t0) / WINDOW_S * pw, Y = v => T + (yhi - v) / (yhi - ylo) * ph;
  ctx.strokeStyle = "#ddd"; ctx.lineWidth = 1; ctx.fillStyle = "#555"; ctx.textAlign = "right";
  for (const v of niceTicks(ylo, yhi, 4)) {
    ctx.beginPath(); ctx.moveTo(L, Y(v)); ctx.lineTo(L + pw, Y(v)); ctx.stroke();
    ctx.fillText(Math.abs(v) >= 1000 ? v.toExponential(1) : String(+v.toFixed(2)), L - 4, Y(v) + 4);
  }
  ctx.textAlign = "center";
  for (const v of niceTicks(t0, t1, 5)) ctx.fillText(v.toFixed(0) + " s", X(v), H - 6);
  ctx.strokeStyle = "#999"; ctx.strokeRect(L, T, pw, ph);
  ctx.save(); ctx.beginPath(); ctx.rect(L, T, pw, ph); ctx.clip();
  drawThrusts(ctx, X, T, ph, t0, t1, panel === PANELS[0]);
  const vis = rows.filter(r => r[0] >= t0 - 0.1);
  panel.names.forEach((name, k) => {
    const j = idx[k], col = COLOURS[name];
    // the band: a polygon over each run of rows that have one
    ctx.fillStyle = hexA(col, 0.18);
    let run = [];
    const flush = () => {
      if (run.length > 1) {
        ctx.beginPath();
        run.forEach((r, i) => i ? ctx.lineTo(X(r[0]), Y(r[3][j])) : ctx.moveTo(X(r[0]), Y(r[3][j])));
        for (let i = run.length - 1; i >= 0; i--) ctx.lineTo(X(run[i][0]), Y(run[i][2][j]));
        ctx.closePath(); ctx.fill();
      }
      run = [];
    };
    for (const r of vis) { if (r[2][j] !== null && r[3][j] !== null) run.push(r); else flush(); }
    flush();
    // the estimate: broken where a row has none (skipped or unsolved)
    ctx.strokeStyle = col; ctx.lineWidth = 2; ctx.beginPath();
    let pen = false;
    for (const r of vis) {
      const v = r[1][j];
      if (v === null) { pen = false; continue; }
      if (pen) ctx.lineTo(X(r[0]), Y(v)); else ctx.moveTo(X(r[0]), Y(v));
      pen = true;
    }
    ctx.stroke();
  });
  ctx.restore();
  // legend
  ctx.textAlign = "left";
  let x = L + 170;
  for (const name of panel.names) {
    const last = rows[rows.length - 1][1][names.indexOf(name)];
    ctx.fillStyle = hexA(COLOURS[name], 0.6); ctx.fillRect(x, 6, 14, 8);   // (only the curves are opaque)
    ctx.fillStyle = "#333";
    const label = `${name} ${last === null ? "\u2013" : last.toFixed(1)}`;
    ctx.fillText(label, x + 18, 14); x += ctx.measureText(label).width + 34;
  }
}

function thrustLabel(e) {
  const f = v => v === null || v === undefined ? "\u2013" : v.toFixed(0);
  if (e.open) return `thrust since ${e.onset_s.toFixed(2)} s`;
  return `thrust ${e.onset_s.toFixed(2)}\u2013${e.end_s.toFixed(2)} s: F_CN ${f(e.peak_F_CN)} N, ` +
         `F_BN ${f(e.peak_F_BN)} N, tau_h ${f(e.peak_tau_h)} N m`;
}

// each thrust in view: a shaded band from onset to end (an open one to the newest row), a line at its peak;
// in the first panel its label
function drawThrusts(ctx, X, T, ph, t0, t1, label) {
  let shown = 0;            // labels of neighbouring thrusts on alternate lines
  for (const e of thrusts) {
    if (e.onset_s === null) continue;
    const a = e.onset_s, b = e.open ? t1 : e.end_s;
    if (b < t0 || a > t1) continue;
    ctx.fillStyle = THRUST_FILL;
    ctx.fillRect(X(Math.max(a, t0)), T, X(Math.min(b, t1)) - X(Math.max(a, t0)), ph);
    ctx.strokeStyle = THRUST_LINE; ctx.lineWidth = 1;
    ctx.beginPath(); ctx.moveTo(X(a), T); ctx.lineTo(X(a), T + ph); ctx.stroke();
    if (!e.open && e.peak_s !== null) {
      ctx.setLineDash([4, 3]);
      ctx.beginPath(); ctx.moveTo(X(e.peak_s), T); ctx.lineTo(X(e.peak_s), T + ph); ctx.stroke();
      ctx.setLineDash([]);
    }
    if (label) {
      ctx.fillStyle = THRUST_LINE; ctx.textAlign = "left"; ctx.font = "11px sans-serif";
      ctx.fillText(thrustLabel(e), X(Math.max(a, t0)) + 3, T + 12 + 13 * (shown++ % 2));
      ctx.font = "12px sans-serif";
    }
  }
}

function redraw() {
  PANELS.forEach((p, i) => draw(document.getElementById("p" + i), p));
}

function setCounters(d) {
  const c = d.counters || {}, el = id => document.getElementById(id);
  const last = rows.length ? rows[rows.length - 1][0] : null;
  el("c_time").textContent = last === null ? "\u2013" : last.toFixed(2) + " s";
  el("c_frames").textContent = c.frames ?? "\u2013";
  el("c_rows").textContent = c.rows ?? "\u2013";
  el("c_lost").textContent = c.lost ?? "\u2013";
  el("c_invalid").textContent = (c.invalid ?? "\u2013") + " / " + (c.malformed ?? "\u2013");
  el("c_skipped").textContent = c.skipped ?? "\u2013";
  const l = d.latency_ms || {}, f = v => v === null || v === undefined ? "\u2013" : v.toFixed(1);
  el("c_latency").textContent = `${f(l.last)} / ${f(l.p50)} / ${f(l.p99)} ms`;
  const dl = d.delay_ms || {};
  el("c_delay").textContent = `${f(dl.last)} / ${f(dl.p50)} / ${f(dl.p99)} ms`;
  const open = thrusts.find(e => e.open), done = thrusts.filter(e => !e.open);
  el("c_thrusts").textContent = `${thrusts.length}` + (open ? ` (open since ${open.onset_s.toFixed(2)} s)` : "");
  el("c_last_thrust").textContent = done.length ? thrustLabel(done[done.length - 1]) : "\u2013";
}

async function poll() {
  try {
    const resp = await fetch(`data?after=${lastSeq}`, {cache: "no-store"});
    const d = await resp.json();
    if (d.session !== session) { session = d.session; rows = []; lastSeq = -1; }
    names = d.names;
    thrusts = d.thrusts || [];
    for (const r of d.rows) { rows.push([r[1], r[3], r[4], r[5]]); lastSeq = r[0]; }
    if (rows.length) {
      const t0 = rows[rows.length - 1][0] - WINDOW_S - 1;
      let k = 0; while (k < rows.length && rows[k][0] < t0) k++;
      if (k) rows.splice(0, k);
    }
    setCounters(d);
    if (d.frame !== frameSeq && d.frame > 0) {
      frameSeq = d.frame;
      const img = new Image();
      img.onload = () => {
        const el = document.getElementById("frame");
        el.src = img.src; el.style.display = "block";
        document.getElementById("noframe").style.display = "none";
      };
      img.src = `frame.jpg?n=${frameSeq}`;
    }
    lastOk = Date.now();
    const st = document.getElementById("status");
    st.textContent = d.ended ? "session ended" : `live: ${rows.length ? rows[rows.length - 1][0].toFixed(2) : "0"} s`;
    st.className = "";
    redraw();
  } catch (e) {
    const st = document.getElementById("status");
    st.textContent = "no answer from the session"; st.className = "stale";
  }
  setTimeout(poll, 150);
}

redraw();
poll();
