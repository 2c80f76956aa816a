"""The live view's page: one HTML document, inline script and style, one ``<canvas>``.

It polls ``state.json`` every ``PERIOD_MS`` (5 Hz) and draws the local NED
frame north up, east right, in metres with a grid and a scale bar: each
aircraft (a triangle along its course) and its trail, each target estimate
with its 2-sigma ellipse (the north/east block of its covariance: semi-axes
2 sqrt(lambda) of its eigenvalues) and the standoff circle around it, and the
target truth when the snapshot has one. The side panel shows each companion's
supervisor state and reason, mode, link, detection age and health warnings.

After every frame the script writes what it drew into ``<pre id="drawn">``
(JSON: frame count and times, each aircraft's and estimate's figures in metres
and pixels, the status texts), which a headless browser's DOM dump can be
checked against; with ``?probe`` in the URL it also counts the canvas pixels of
each aircraft's colour.
"""

from __future__ import annotations

PAGE_HTML = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>companion live view</title>
<style>
  html, body { margin: 0; height: 100%; font: 13px/1.35 system-ui, sans-serif; color: #222; }
  body { display: flex; }
  #map { flex: 1 1 0; min-width: 0; position: relative; }
  #view { position: absolute; inset: 0; width: 100%; height: 100%; display: block;
          background: #fff; }
  #panel { flex: 0 0 290px; padding: 8px 10px; overflow-y: auto; background: #f4f4f4;
           border-left: 1px solid #ccc; }
  h1 { font-size: 14px; margin: 0 0 4px; }
  #conn { margin-bottom: 8px; color: #555; }
  #conn.stale { color: #b00; font-weight: bold; }
  .uav { margin: 0 0 10px; padding: 6px; background: #fff; border-left: 6px solid #888; }
  .uav .name { font-weight: bold; }
  .uav .warn { color: #b00; }
  .legend { color: #555; font-size: 12px; }
  #drawn { display: none; }
</style>
</head>
<body>
<div id="map"><canvas id="view"></canvas></div>
<div id="panel">
  <h1>companion live view</h1>
  <div id="conn">connecting...</div>
  <div id="uavs"></div>
  <div class="legend">Local NED, north up, east right, metres. Triangle: aircraft along its
    course, line: its trail. Cross and shaded ellipse: target estimate and its 2-sigma
    ellipse; dashed: the standoff circle about it. Black diamond: target truth.</div>
</div>
<pre id="drawn"></pre>
<script>
"use strict";
const PERIOD_MS = 200;
const COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b",
                 "#e377c2", "#17becf"];
const PROBE = new URLSearchParams(location.search).has("probe");
const canvas = document.getElementById("view");
const ctx = canvas.getContext("2d");
let frames = 0, failures = 0;
const frameMs = [];

function finite(v) { return typeof v === "number" && isFinite(v); }
function fmt(v, digits, unit) { return finite(v) ? v.toFixed(digits) + unit : "-"; }

// 2-sigma ellipse of the 2x2 north/east covariance [[nn, ne], [ne, ee]]:
// semi-axes 2 sqrt(lambda), major axis at angle_rad from north toward east.
function ellipseAxes(c) {
  const a = c[0][0], b = c[0][1], d = c[1][1];
  const m = (a + d) / 2, r = Math.sqrt(((a - d) / 2) ** 2 + b * b);
  return {semi_major_m: 2 * Math.sqrt(Math.max(m + r, 0)),
          semi_minor_m: 2 * Math.sqrt(Math.max(m - r, 0)),
          angle_rad: 0.5 * Math.atan2(2 * b, a - d)};
}

function covFinite(c) {
  return Array.isArray(c) && c.length === 2 && c.every(
    row => Array.isArray(row) && row.length === 2 && row.every(finite));
}

function niceStep(x) {
  const p = Math.pow(10, Math.floor(Math.log10(x))), f = x / p;
  return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
}

function viewOf(snap, w, h) {
  let nMin = Infinity, nMax = -Infinity, eMin = Infinity, eMax = -Infinity;
  const add = (n, e, pad) => {
    if (!finite(n) || !finite(e)) return;
    nMin = Math.min(nMin, n - pad); nMax = Math.max(nMax, n + pad);
    eMin = Math.min(eMin, e - pad); eMax = Math.max(eMax, e + pad);
  };
  for (const a of snap.aircraft || []) {
    add(a.north_m, a.east_m, 20);
    for (const p of a.trail_ne_m || []) add(p[0], p[1], 0);
    const est = a.estimate;
    const r = finite(a.standoff_radius_m) ? a.standoff_radius_m : 0;
    if (est) add(est.north_m, est.east_m, r + 20);
  }
  if (snap.truth) add(snap.truth.north_m, snap.truth.east_m, 20);
  if (!finite(nMin)) { nMin = -300; nMax = 300; eMin = -300; eMax = 300; }
  const mPerPx = Math.max((nMax - nMin) / h, (eMax - eMin) / w, 0.05) * 1.1;
  return {n0: (nMin + nMax) / 2, e0: (eMin + eMax) / 2, mPerPx: mPerPx, w: w, h: h};
}

function toPx(v, n, e) {
  return [v.w / 2 + (e - v.e0) / v.mPerPx, v.h / 2 - (n - v.n0) / v.mPerPx];
}

function drawGrid(v) {
  const step = niceStep(100 * v.mPerPx);
  ctx.strokeStyle = "#e6e6e6"; ctx.lineWidth = 1; ctx.setLineDash([]);
  const eLo = v.e0 - v.w / 2 * v.mPerPx, eHi = v.e0 + v.w / 2 * v.mPerPx;
  const nLo = v.n0 - v.h / 2 * v.mPerPx, nHi = v.n0 + v.h / 2 * v.mPerPx;
  ctx.beginPath();
  for (let e = Math.ceil(eLo / step) * step; e <= eHi; e += step) {
    const x = toPx(v, 0, e)[0]; ctx.moveTo(x, 0); ctx.lineTo(x, v.h);
  }
  for (let n = Math.ceil(nLo / step) * step; n <= nHi; n += step) {
    const y = toPx(v, n, 0)[1]; ctx.moveTo(0, y); ctx.lineTo(v.w, y);
  }
  ctx.stroke();
  const len = step / v.mPerPx, x0 = 16, y0 = v.h - 18;  // the scale bar
  ctx.strokeStyle = "#000"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x0 + len, y0);
  ctx.moveTo(x0, y0 - 5); ctx.lineTo(x0, y0 + 5); ctx.moveTo(x0 + len, y0 - 5);
  ctx.lineTo(x0 + len, y0 + 5); ctx.stroke();
  ctx.fillStyle = "#000"; ctx.font = "12px sans-serif";
  ctx.fillText(step + " m", x0 + len / 2 - 14, y0 - 8);
  ctx.beginPath(); ctx.moveTo(24, 12); ctx.lineTo(18, 28); ctx.lineTo(30, 28); ctx.closePath();
  ctx.fill(); ctx.fillText("N", 20, 42);  // the north arrow
  return step;
}

function drawEstimate(v, a, colour, out) {
  const est = a.estimate;
  if (!est || !finite(est.north_m) || !finite(est.east_m)) return;
  const [x, y] = toPx(v, est.north_m, est.east_m);
  const item = {id: a.id, north_m: est.north_m, east_m: est.east_m, x_px: x, y_px: y,
                circle_radius_m: null, circle_radius_px: null, semi_major_m: null,
                semi_minor_m: null, angle_rad: null};
  if (finite(a.standoff_radius_m)) {
    const r = a.standoff_radius_m / v.mPerPx;
    ctx.strokeStyle = colour; ctx.lineWidth = 1; ctx.setLineDash([6, 5]);
    ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
    item.circle_radius_m = a.standoff_radius_m; item.circle_radius_px = r;
  }
  if (covFinite(est.cov_ne_m2)) {
    const ax = ellipseAxes(est.cov_ne_m2);
    const rx = Math.max(ax.semi_major_m / v.mPerPx, 0.5);
    const ry = Math.max(ax.semi_minor_m / v.mPerPx, 0.5);
    // Canvas angles run from +x (east) clockwise (y down): the major axis at angle_rad
    // from north toward east is at angle_rad - pi/2 there.
    ctx.beginPath(); ctx.ellipse(x, y, rx, ry, ax.angle_rad - Math.PI / 2, 0, 2 * Math.PI);
    ctx.globalAlpha = 0.25; ctx.fillStyle = colour; ctx.fill(); ctx.globalAlpha = 1;
    ctx.strokeStyle = colour; ctx.lineWidth = 1; ctx.stroke();
    Object.assign(item, ax);
  }
  ctx.strokeStyle = colour; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(x - 6, y - 6); ctx.lineTo(x + 6, y + 6);
  ctx.moveTo(x - 6, y + 6); ctx.lineTo(x + 6, y - 6); ctx.stroke();
  out.push(item);
}

function drawAircraft(v, a, colour, out) {
  const trail = (a.trail_ne_m || []).filter(p => finite(p[0]) && finite(p[1]));
  ctx.strokeStyle = colour; ctx.lineWidth = 1.5; ctx.setLineDash([]);
  ctx.beginPath();
  trail.forEach((p, i) => {
    const [x, y] = toPx(v, p[0], p[1]);
    if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y);
  });
  if (trail.length && finite(a.north_m) && finite(a.east_m)) {
    const [x, y] = toPx(v, a.north_m, a.east_m); ctx.lineTo(x, y);
  }
  ctx.stroke();
  if (!finite(a.north_m) || !finite(a.east_m)) return;
  const [x, y] = toPx(v, a.north_m, a.east_m);
  const c = finite(a.course_rad) ? a.course_rad : 0;
  const fx = Math.sin(c), fy = -Math.cos(c);  // along the course, on the canvas
  ctx.fillStyle = colour;
  ctx.beginPath(); ctx.moveTo(x + 14 * fx, y + 14 * fy);
  ctx.lineTo(x - 8 * fx + 7 * fy, y - 8 * fy - 7 * fx);
  ctx.lineTo(x - 8 * fx - 7 * fy, y - 8 * fy + 7 * fx); ctx.closePath(); ctx.fill();
  ctx.font = "12px sans-serif"; ctx.fillText(a.id, x + 12, y - 10);
  out.push({id: a.id, north_m: a.north_m, east_m: a.east_m, x_px: x, y_px: y,
            colour: colour, trail_points: trail.length});
}

function drawTruth(v, t) {
  if (!t || !finite(t.north_m) || !finite(t.east_m)) return null;
  const [x, y] = toPx(v, t.north_m, t.east_m);
  ctx.fillStyle = "#000";
  ctx.beginPath(); ctx.moveTo(x, y - 7); ctx.lineTo(x + 7, y); ctx.lineTo(x, y + 7);
  ctx.lineTo(x - 7, y); ctx.closePath(); ctx.fill();
  ctx.font = "12px sans-serif"; ctx.fillText("target (truth)", x + 9, y + 4);
  return {north_m: t.north_m, east_m: t.east_m, x_px: x, y_px: y};
}

function line(parent, text, cls) {
  const d = document.createElement("div");
  d.textContent = text; if (cls) d.className = cls; parent.appendChild(d); return d;
}

function statusPanel(snap) {
  const box = document.getElementById("uavs"), texts = [];
  box.replaceChildren();
  (snap.aircraft || []).forEach((a, i) => {
    const s = a.status || {}, d = document.createElement("div");
    d.className = "uav"; d.style.borderLeftColor = COLOURS[i % COLOURS.length];
    const why = s.reason ? " (" + s.reason + ")" : "";
    line(d, a.id + ": " + (s.state || "?").toUpperCase() + why, "name");
    line(d, "mode " + (s.mode || "?") + ", link " + (s.link_alive ? "ok" : "LOST") +
         " (heartbeat " + fmt(s.heartbeat_age_s, 1, " s") + " ago)");
    line(d, "detection age " + fmt(s.detection_age_s, 1, " s") + ", detections used " +
         (s.detections_used ?? "-") + ", commands sent " + (s.commands_sent ?? "-"));
    const est = a.estimate;
    if (est) {
      line(d, "estimate N " + fmt(est.north_m, 0, " m") + " E " + fmt(est.east_m, 0, " m") +
           ", " + fmt(est.speed_m_s, 1, " m/s"));
      if (covFinite(est.cov_ne_m2)) {
        const ax = ellipseAxes(est.cov_ne_m2);
        line(d, "2-sigma ellipse " + fmt(ax.semi_major_m, 1, "") + " x " +
             fmt(ax.semi_minor_m, 1, " m") + " (semi-axes)");
      }
    }
    const h = s.health;
    if (h) line(d, "late " + h.late + ", stale " + h.stale + ", dropped " + h.dropped +
                ", ticks late " + h.ticks_late);
    for (const w of s.warnings || []) {
      line(d, w.text + " (" + fmt(w.age_s, 0, " s") + " ago)", "warn");
    }
    box.appendChild(d); texts.push(d.textContent);
  });
  return texts;
}

function countColours(colours) {
  const img = ctx.getImageData(0, 0, canvas.width, canvas.height).data, counts = {};
  const rgb = colours.map(c => [parseInt(c.slice(1, 3), 16), parseInt(c.slice(3, 5), 16),
                                parseInt(c.slice(5, 7), 16)]);
  colours.forEach(c => { counts[c] = 0; });
  for (let i = 0; i < img.length; i += 4) {
    for (let k = 0; k < rgb.length; k++) {
      if (img[i] === rgb[k][0] && img[i + 1] === rgb[k][1] && img[i + 2] === rgb[k][2]) {
        counts[colours[k]]++; break;
      }
    }
  }
  return counts;
}

function draw(snap) {
  // The canvas' pixels are its box's (it is positioned absolutely in #map, so its own
  // size never feeds back into the layout): one metre is as many pixels either way.
  const box = document.getElementById("map");
  const w = Math.max(box.clientWidth, 100), h = Math.max(box.clientHeight, 100);
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, w, h);
  const v = viewOf(snap, w, h), step = drawGrid(v), aircraft = [], estimates = [];
  const list = snap.aircraft || [];
  list.forEach((a, i) => drawEstimate(v, a, COLOURS[i % COLOURS.length], estimates));
  const truth = drawTruth(v, snap.truth);
  list.forEach((a, i) => drawAircraft(v, a, COLOURS[i % COLOURS.length], aircraft));
  const status = statusPanel(snap);
  frames++;
  if (frameMs.length < 20) frameMs.push(performance.now());
  const drawn = {frames: frames, frame_ms: frameMs, t_s: snap.t_s, m_per_px: v.mPerPx,
                 canvas_px: [canvas.width, canvas.height],
                 shown_px: [canvas.clientWidth, canvas.clientHeight],
                 grid_step_m: step, aircraft: aircraft, estimates: estimates, truth: truth,
                 status: status, connected: true, failures: failures};
  if (PROBE) drawn.pixels = countColours(aircraft.map(a => a.colour));
  document.getElementById("drawn").textContent = JSON.stringify(drawn);
  const conn = document.getElementById("conn");
  conn.className = "";
  conn.textContent = (snap.source || "") + " t = " + fmt(snap.t_s, 1, " s") + ", " + list.length +
                     " aircraft, frame " + frames;
}

let lastSnap = null;
// A resized window is redrawn at once, not stretched until the next poll.
window.addEventListener("resize", () => { if (lastSnap) draw(lastSnap); });

function poll() {
  fetch("state.json", {cache: "no-store"})
    .then(r => { if (!r.ok) throw new Error("HTTP " + r.status); return r.json(); })
    .then(snap => { lastSnap = snap; draw(snap); })
    .catch(err => {
      failures++;
      const conn = document.getElementById("conn");
      conn.className = "stale"; conn.textContent = "no data (" + err.message + "), retrying";
    })
    .finally(() => setTimeout(poll, PERIOD_MS));
}
poll();
</script>
</body>
</html>
"""

PERIOD_MS = 200  # the page's poll period (it carries its own copy in the script)

__all__ = ["PAGE_HTML", "PERIOD_MS"]
