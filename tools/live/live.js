// ncs live view (docs/LIVE.md): polls /api/data about 20 times a second, appends the new points
// of every series (the server sends only points after `since`) and redraws the charts.
"use strict";
const POLL_MS = 50;      // data: 20 polls a second (status line, k, unit states)
const REDRAW_MS = 250;   // charts: at most 4 redraws a second (the browser's CPU is the loop's CPU too)
let lastDraw = 0;
const CHARTS = [
  ["x", "x(t) and the set point x_s"],
  ["u", "controller output v and u = Q2(v) (delivered, applied)"],
  ["theta", "parameter estimate theta_hat"],
  ["zq", "||z^q|| (controller's errors of the quantized state)"],
  ["latency", "sensor-to-actuator latency [us] (block maximum)"],
  ["lateness", "timing: lateness at the actuator, applied - intended [us], and the tolerance (real time)"],
  ["bits", "bits per sample on each channel"],
  ["misses", "deadline misses (sum over the loop's units)"],
  ["medium_delay", "shared medium: queueing delay of the loop's frames [ms] (block maximum)"],
  ["medium_drops", "shared medium: the loop's frames dropped"],
  ["base_speed", "base speed (bridge)"],
  ["battery", "base battery [V] (bridge)"],
];
let since = 0, failures = 0, lastOk = 0, ended = false;
const loops = {};  // name -> {el, status, units, charts: {name: {g, rows, labels, dirty}}}

function el(tag, cls, text) {
  const e = document.createElement(tag);
  if (cls) e.className = cls;
  if (text !== undefined) e.textContent = text;
  return e;
}

function makeLoop(l) {
  const box = el("section", "loop");
  box.id = "loop-" + l.name;
  const status = el("div", "loop-status");
  status.id = "status-" + l.name;
  const units = el("div", "units");
  const charts = el("div", "charts");
  box.append(status, units, charts);
  document.getElementById("loops").append(box);
  const lp = {el: box, status, units, chartsEl: charts, charts: {}};
  loops[l.name] = lp;
  return lp;
}

function ensureChart(lp, name, labels) {
  if (lp.charts[name]) return lp.charts[name];
  const def = CHARTS.find(c => c[0] === name);
  const wrap = el("div", "chart-box");
  wrap.append(el("h3", null, def ? def[1] : name));
  const div = el("div", "chart");
  wrap.append(div);
  lp.chartsEl.append(wrap);
  const c = {div, rows: [], labels: ["t"].concat(labels), g: null, dirty: true,
             merged: ["u", "bits", "medium_delay"].includes(name)};
  lp.charts[name] = c;
  return c;
}

function windowOf(c, tmax) {
  if (!document.getElementById("follow").checked || c.rows.length === 0) return null;
  const w = parseFloat(document.getElementById("window").value) || 10;
  const t0 = c.rows[0][0];
  return [Math.max(t0, tmax - w), Math.max(tmax, t0 + 1e-9)];
}

function draw(lp, tmax) {
  for (const name of Object.keys(lp.charts)) {
    const c = lp.charts[name];
    if (!c.dirty || c.rows.length === 0) continue;
    c.dirty = false;
    const opts = {file: c.rows, dateWindow: windowOf(c, tmax)};
    if (!c.g) {
      c.g = new Dygraph(c.div, c.rows, {
        labels: c.labels, connectSeparatedPoints: true, legend: "always", labelsSeparateLines: false,
        xlabel: "t [s]", drawPoints: false, strokeWidth: 1.3, dateWindow: opts.dateWindow,
        stepPlot: ["bits", "misses", "medium_drops"].includes(name), animatedZooms: false,
        includeZero: ["bits", "misses", "latency", "lateness", "medium_delay", "medium_drops"].includes(name),
        labelsDivWidth: 300, xValueParser: parseFloat,
        axes: {x: {valueFormatter: v => v.toFixed(3) + " s", axisLabelFormatter: v => +v.toFixed(3),
                   ticker: Dygraph.numericTicks}},
      });
    } else {
      c.g.updateOptions(opts);
    }
  }
}

function unitText(role, u) {
  let s = role + ": " + u.state;
  if (u.deadline_misses) s += " (misses " + u.deadline_misses + ")";
  if (u.detail && (u.state === "failed" || u.state === "stopped")) s += " - " + u.detail;
  return s;
}

function update(d) {
  document.getElementById("run-name").textContent = d.name + " (" + d.mode + ", T = " + d.period + " s, "
    + d.duration + " s)";
  const st = document.getElementById("run-status");
  let status = d.status;
  if (status === "running" && d.final) status = "finishing";
  st.textContent = "run: " + status;
  st.className = "status " + d.status;
  st.id = "run-status";
  const probs = Object.entries(d.problems || {}).map(([f, e]) => f + ": " + e).join("; ");
  document.getElementById("run-reason").textContent = (d.reason ? "reason: " + d.reason : "")
    + (probs ? (d.reason ? "\n" : "") + "unreadable rows: " + probs : "");
  ended = d.status !== "running" && d.status !== "unknown";
  if (since === 0 && ended) document.getElementById("follow").checked = false;  // a finished run: all of it
  for (const l of d.loops) {
    const lp = loops[l.name] || makeLoop(l);
    const t = l.t !== null && l.t !== undefined ? l.t : l.t_progress;
    lp.status.textContent = "loop " + l.name + "   k = " + (l.k === null ? "-" : l.k)
      + "   t = " + (t === null || t === undefined ? "-" : t.toFixed(2) + " s") + "   " + status;
    const key = JSON.stringify(l.units);
    if (key !== lp.unitsKey) {  // rebuilt only when a state changed
      lp.unitsKey = key;
      lp.units.replaceChildren();
      for (const [role, u] of Object.entries(l.units)) {
        const e = el("span", "unit " + u.state, unitText(role, u));
        e.title = u.detail || "";
        lp.units.append(e);
      }
    }
    let tmax = -Infinity;
    for (const [name, s] of Object.entries(l.series)) {
      if (!s.labels || (s.points.length === 0 && !lp.charts[name])) continue;
      if ((name === "base_speed" || name === "battery") && !l.bridge) continue;
      const c = ensureChart(lp, name, s.labels);
      for (const p of s.points) c.rows.push(p);  // null: no value here (connectSeparatedPoints bridges it)
      if (s.points.length) {
        c.dirty = true;
        if (c.merged) c.rows.sort((a, b) => a[0] - b[0]);  // rows of several files (e.g. v and u)
      }
    }
    for (const c of Object.values(lp.charts))
      if (c.rows.length) tmax = Math.max(tmax, c.rows[c.rows.length - 1][0]);
    if (tmax !== lp.tmax && document.getElementById("follow").checked)
      for (const c of Object.values(lp.charts)) c.dirty = true;
    lp.tmax = tmax;
  }
  const now = Date.now();
  if (now - lastDraw >= REDRAW_MS || d.status !== "running") {
    lastDraw = now;
    for (const lp of Object.values(loops)) draw(lp, lp.tmax);
  }
  since = d.seq;
}

async function poll() {
  try {
    const r = await fetch("/api/data?since=" + since, {cache: "no-store"});
    if (!r.ok) throw new Error("HTTP " + r.status);
    const d = await r.json();
    update(d);
    failures = 0;
    lastOk = Date.now();
    document.getElementById("conn").textContent = "";
  } catch (e) {
    failures++;
    // The launcher is gone (the run ended and it exited): the page keeps what it has.
    document.getElementById("conn").textContent = "no answer from the launcher (" + e.message + ")"
      + (ended ? ": the run has ended, the data above are complete" : ": showing the last data received");
  }
  const wait = failures === 0 ? POLL_MS : Math.min(2000, POLL_MS * 2 ** Math.min(failures, 6));
  setTimeout(poll, wait);
}

window.addEventListener("load", () => {
  document.getElementById("follow").addEventListener("change", () => {
    for (const lp of Object.values(loops)) { for (const c of Object.values(lp.charts)) c.dirty = true; draw(lp, lp.tmax); }
  });
  poll();
});
