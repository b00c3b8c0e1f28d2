// The studio page: controls from /api/options, live panels drawn by hand on two canvases from /api/events.
"use strict";

const $ = (id) => document.getElementById(id);
const COLORS = ["#1f5fbf", "#c0392b"];
let OPTS = null;
let job = null; // {start, runs: [{path, plan, hits, beam, ahead, now, status, live}], end}
let drawQueued = false;

// ------------------------------------------------------------------ controls
const SELECTS = [
  ["terrain", "Terrain profile"], ["planner", "Motion planning"], ["controller", "Control"],
  ["filter", "Filter"], ["mode", "Output mode"], ["flavor", "Autopilot flavor"],
  ["preset", "Airframe preset"], ["physics", "Physics"], ["noise", "Noise model"], ["start", "Start"],
];
const SLIDERS = ["clearance_m", "tilt_deg", "speed_mps", "noise_m", "distance_m", "dropout", "spike", "seed"];

function option(sel, name, doc, label) {
  const o = document.createElement("option");
  o.value = name; o.textContent = label || name; if (doc) o.title = doc;
  sel.appendChild(o);
}

function fillSelect(sel, key) {
  const keep = sel.value;
  sel.innerHTML = "";
  for (const o of OPTS[key]) option(sel, o.name, o.doc);
  if (key === "terrain") for (const u of OPTS.uploads) option(sel, u, "uploaded CSV");
  sel.value = keep || OPTS.defaults[key];
  if (!sel.value) sel.value = OPTS.defaults[key];
}

function buildControls() {
  const sl = $("sliders");
  for (const k of SLIDERS) {
    const n = OPTS.numbers[k];
    const lab = document.createElement("label");
    lab.textContent = n.label + (n.unit ? ` [${n.unit}]` : "");
    const inp = document.createElement("input");
    inp.type = "range"; inp.id = "in_" + k; inp.min = n.min; inp.step = n.step;
    inp.max = k === "seed" ? 1000 : n.max; // the seed slider covers the first 1000 seeds
    inp.value = OPTS.defaults[k];
    const out = document.createElement("output");
    out.id = "out_" + k; out.value = inp.value;
    inp.oninput = () => { out.value = inp.value; };
    lab.append(inp, out);
    sl.appendChild(lab);
  }
  for (const sw of OPTS.switches) {
    const lab = document.createElement("label");
    lab.className = "switch";
    const box = document.createElement("input");
    box.type = "checkbox"; box.id = "in_" + sw.name; box.checked = OPTS.defaults[sw.name];
    lab.append(box, " " + sw.label);
    sl.appendChild(lab);
  }
  const ch = $("choices");
  for (const [k, label] of SELECTS) {
    const lab = document.createElement("label");
    lab.textContent = label + " ";
    const sel = document.createElement("select");
    sel.id = "in_" + k;
    lab.appendChild(sel);
    ch.insertBefore(lab, ch.lastElementChild);
    fillSelect(sel, k);
  }
  $("in_controller").onchange = () => { // the position controller is the position output mode
    if ($("in_controller").value === "position") $("in_mode").value = "position";
    else if ($("in_mode").value === "position") $("in_mode").value = "attitude";
  };
  $("in_mode").onchange = () => {
    if ($("in_mode").value === "position") $("in_controller").value = "position";
    else if ($("in_controller").value === "position") $("in_controller").value = OPTS.defaults.controller;
  };
  const cmp = $("compare");
  for (const k of ["planner", "controller", "mode"]) {
    const lab = document.createElement("label");
    lab.textContent = k + " ";
    const sel = document.createElement("select");
    sel.id = "cmp_" + k;
    for (const o of OPTS[k]) option(sel, o.name, o.doc);
    lab.appendChild(sel);
    cmp.appendChild(lab);
  }
  $("cmp_planner").value = "gaussian"; $("cmp_controller").value = "pid"; $("cmp_mode").value = "attitude";
  for (const s of OPTS.animation_speeds) {
    const o = document.createElement("option");
    o.value = s; o.textContent = s ? `${s}x` : "as fast as possible";
    $("speed").appendChild(o);
  }
  $("speed").value = "0";
  fillRuns();
}

// the field: a lawnmower pattern over one of the SITL's 2-D field families
const S_SELECTS = [["field", "Field family"], ["who", "Who flies it"], ["flavor", "Autopilot flavor"],
  ["mode", "Output mode (companion)"]];

function buildSurveyControls() {
  const S = OPTS.survey;
  if (!S) return;
  const ch = $("s_choices");
  for (const [k, label] of S_SELECTS) {
    const lab = document.createElement("label");
    lab.textContent = label + " ";
    const sel = document.createElement("select");
    sel.id = "sv_" + k;
    for (const o of S[k]) option(sel, o.name, o.doc);
    sel.value = S.defaults[k];
    lab.appendChild(sel);
    ch.appendChild(lab);
  }
  const sl = $("s_sliders");
  for (const [k, n] of Object.entries(S.numbers)) {
    const lab = document.createElement("label");
    lab.textContent = n.label + (n.unit ? ` [${n.unit}]` : "");
    const inp = document.createElement("input");
    inp.type = "range"; inp.id = "sv_" + k; inp.min = n.min; inp.step = n.step;
    inp.max = k === "seed" ? 1000 : n.max;
    inp.value = S.defaults[k];
    const out = document.createElement("output");
    out.id = "svo_" + k; out.value = inp.value;
    inp.oninput = () => { out.value = inp.value; };
    lab.append(inp, out);
    sl.appendChild(lab);
  }
  const lab = document.createElement("label");
  lab.className = "switch";
  const box = document.createElement("input");
  box.type = "checkbox"; box.id = "sv_turbulence"; box.checked = S.defaults.turbulence;
  lab.append(box, " Dryden turbulence in the wind");
  sl.appendChild(lab);
}

function survey() {
  const S = OPTS.survey, s = {};
  for (const [k] of S_SELECTS) s[k] = $("sv_" + k).value;
  for (const k of Object.keys(S.numbers)) s[k] = Number($("sv_" + k).value);
  s.turbulence = $("sv_turbulence").checked;
  return s;
}

async function startSurvey() {
  $("downloads").innerHTML = "";
  const r = await post("/api/survey", { survey: survey(), speed: Number($("speed").value) });
  if (r) say(`flying ${r.labels.join(", ")} over the field`);
}

function fillRuns() {
  const sel = $("runs");
  sel.innerHTML = "";
  for (const r of OPTS.runs) option(sel, r.id, "", r.title + (r.saved ? " (saved)" : ""));
}

async function refreshOptions() {
  OPTS = await (await fetch("/api/options")).json();
  for (const [k] of SELECTS) fillSelect($("in_" + k), k);
  fillRuns();
}

function scenario() {
  const s = {};
  for (const [k] of SELECTS) s[k] = $("in_" + k).value;
  for (const k of SLIDERS) s[k] = Number($("in_" + k).value);
  for (const sw of OPTS.switches) s[sw.name] = $("in_" + sw.name).checked;
  return s;
}

function say(text, error) {
  $("message").textContent = text || "";
  $("message").className = error ? "error" : "";
}

async function post(url, body, raw) {
  let r;
  try {
    r = await fetch(url, { method: "POST", body: raw ? body : JSON.stringify(body || {}),
      headers: { "Content-Type": raw ? "text/csv" : "application/json" } });
  } catch (e) {
    say("the studio server is not answering: " + e, true);
    return null;
  }
  let data = {};
  try { data = await r.json(); } catch (e) { data = { error: `server answered ${r.status}` }; }
  if (!r.ok || data.error) { say(data.error || `server answered ${r.status}`, true); return null; }
  return data;
}

async function start() {
  const body = { scenario: scenario(), speed: Number($("speed").value), compare: null };
  if ($("cmp_on").checked)
    body.compare = { planner: $("cmp_planner").value, controller: $("cmp_controller").value, mode: $("cmp_mode").value };
  $("downloads").innerHTML = "";
  const r = await post("/api/start", body);
  if (r) say(`flying ${r.labels.join(" vs ")}`);
}

async function save() {
  const r = await post("/api/save", { id: job && job.start.kind === "flight" ? job.start.id : null });
  if (!r) return;
  $("downloads").innerHTML = "";
  for (const f of r.files) {
    const a = document.createElement("a");
    a.href = f.url; a.textContent = f.name; a.download = f.name;
    $("downloads").appendChild(a);
  }
  say(`saved in ${r.dir}`);
  refreshOptions();
}

async function upload(ev) {
  const f = ev.target.files[0];
  if (!f) return;
  const r = await post("/api/upload?name=" + encodeURIComponent(f.name), await f.text(), true);
  ev.target.value = "";
  if (!r) return;
  await refreshOptions();
  $("in_terrain").value = r.terrain;
  say(`terrain ${r.terrain} uploaded`);
}

// ------------------------------------------------------------------ events
function onEvent(ev) {
  const e = JSON.parse(ev.data);
  if (e.type === "start") {
    job = { start: e, runs: e.labels.map((l) => ({ label: l, path: [], plan: [], hits: [], terrain: [], feet: [] })), end: null };
    const sv = e.kind === "survey";
    $("panels").hidden = sv; $("metrics").hidden = sv;
    $("fieldpanels").hidden = !sv; $("smetrics").hidden = !sv;
    if (sv) job.mapImage = mapImage(e.map);
    $("beam1").hidden = e.labels.length < 2;
    for (const id of ["beam0", "beam1"]) $(id).height = e.labels.length < 2 ? 380 : 186;
    $("job").textContent = e.sources ? `${e.kind} (read-only): ${e.sources}` :
      `${e.kind}: ${e.labels.join(" vs ")} over ${e.terrain_name}` + (e.speed ? ` at ${e.speed}x` : "");
    renderMetrics();
  } else if (e.type === "frame" && job) {
    e.runs.forEach((d, i) => {
      const r = job.runs[i];
      if (!r) return;
      for (const p of d.path || []) r.path.push(p);
      for (const p of d.plan || []) r.plan.push(p);
      for (const p of d.hits || []) r.hits.push(p);
      for (const p of d.feet || []) r.feet.push(p);
      if (d.now) { r.now = d.now; if (d.now.clearance != null && d.now.leg === undefined) r.terrain.push([d.now.x, d.now.alt - d.now.clearance]); }
      if (d.beam) r.beam = d.beam;
      if (d.ahead) r.ahead = d.ahead;
      if (d.status) r.status = d.status;
      if (d.clearance_m != null) r.c = d.clearance_m;
      if ("live" in d) r.live = d.live;
    });
    renderMetrics();
  } else if (e.type === "end" && job) {
    job.end = e;
    $("job").textContent += " -- ended";
    renderMetrics();
    const bad = e.results.filter((r) => r.ok === false);
    if (e.stopped) say(e.stopped, true);
    else if (bad.length) say(bad.map((r) => `${r.label} FAILED: ${r.problems.join("; ")}`).join(" | "), true);
    else say(`${e.kind} ended`);
    refreshOptions();
  } else if (e.type === "error") {
    say(e.message, true);
  }
  if (!drawQueued) { drawQueued = true; requestAnimationFrame(draw); }
}

function fmt(v, d) { return v == null || !isFinite(v) ? "-" : Number(v).toFixed(d); }

function cell(tr, text, cls, value, id) {
  const td = document.createElement("td");
  td.textContent = text;
  if (cls) td.className = cls;
  if (id) td.id = id;
  if (value != null) td.dataset.value = value;
  tr.appendChild(td);
}

function renderMetrics() {
  if (job && job.start.kind === "survey") { renderSurvey(); return; }
  const tb = document.querySelector("#metrics tbody");
  tb.innerHTML = "";
  $("readouts").innerHTML = "";
  if (!job) return;
  job.runs.forEach((r, i) => {
    const res = job.end ? job.end.results[i] : null;
    const m = res ? res.summary : r.live;
    const tr = document.createElement("tr");
    tr.id = `run-${i}`;
    cell(tr, r.label);
    if (!res) cell(tr, "flying (live)", "", null, `m-${i}-result`);
    else if (res.ok === null) cell(tr, "shown (not judged)", "", null, `m-${i}-result`);
    else if (res.ok) cell(tr, "completed", "ok", null, `m-${i}-result`);
    else { cell(tr, "FAILED: " + res.problems.join("; "), "failed", null, `m-${i}-result`); tr.className = "failed"; }
    for (const [k, d] of [["rms_err", 3], ["min_clear", 2], ["distance_m", 1], ["mean_speed", 2], ["energy", 1]])
      cell(tr, m ? fmt(m[k], d) : "-", "", m ? m[k] : null, `m-${i}-${k}`);
    const c = res ? res.cycle_ms : m && m.cycle_ms;
    cell(tr, c ? `${fmt(c.median, 3)} / ${fmt(c.p99, 3)}` : "-", "", c ? c.median : null, `m-${i}-cycle`);
    tb.appendChild(tr);
    const n = r.now || {};
    const box = document.createElement("div");
    box.className = "run";
    box.style.borderLeft = `4px solid ${COLORS[i]}`;
    const rows = [["X-position", fmt(n.x, 1) + " m"], ["Velocity in X", fmt(n.vx, 2) + " m/s"],
      ["Pitch angle", fmt(n.pitch != null ? n.pitch * 180 / Math.PI : null, 1) + "°"],
      ["Z (altitude)", fmt(n.alt, 1) + " m"], ["Clearance", fmt(n.clearance, 1) + " m"],
      ["Angle of beam", n.tilt_deg != null ? fmt(n.tilt_deg, 0) + "°" : job.start.tilt_deg != null ? job.start.tilt_deg + "°" : "-"],
      ["t", fmt(n.t, 2) + " s"]];
    box.innerHTML = `<h3>${r.label}</h3><dl>` + rows.map(([a, b]) => `<dt>${a}</dt><dd id="ro-${i}-${a.split(" ")[0]}">${b}</dd>`).join("") +
      `</dl><small>${r.status || ""}</small>`;
    $("readouts").appendChild(box);
  });
}

function renderSurvey() {
  const tb = document.querySelector("#smetrics tbody");
  tb.innerHTML = "";
  $("sreadouts").innerHTML = "";
  job.runs.forEach((r, i) => {
    const res = job.end ? job.end.results[i] : null;
    const m = res ? res.summary : r.live;
    const tr = document.createElement("tr");
    tr.id = `srun-${i}`;
    cell(tr, r.label);
    if (!res) cell(tr, "flying (live)", "", null, `s-${i}-result`);
    else if (res.ok) cell(tr, "completed", "ok", null, `s-${i}-result`);
    else { cell(tr, "FAILED: " + res.problems.join("; "), "failed", null, `s-${i}-result`); tr.className = "failed"; }
    const v = (k) => (m ? m[k] : null);
    cell(tr, fmt(v("clearance_rms_m"), 3), "", v("clearance_rms_m"), `s-${i}-clearance_rms_m`);
    cell(tr, `${fmt(v("clearance_err_min_m"), 2)} / ${fmt(v("clearance_err_max_m"), 2)}`, "", v("clearance_err_min_m"), `s-${i}-err`);
    cell(tr, fmt(v("lowest_clearance_m"), 2), "", v("lowest_clearance_m"), `s-${i}-lowest_clearance_m`);
    cell(tr, `${fmt(v("cross_track_rms_m"), 3)} / ${fmt(v("cross_track_max_m"), 3)}`, "", v("cross_track_rms_m"), `s-${i}-cross_track_rms_m`);
    cell(tr, m ? fmt(100 * m.within_band, 1) + " %" : "-", "", v("within_band"), `s-${i}-within_band`);
    cell(tr, fmt(v("mean_speed_mps"), 2), "", v("mean_speed_mps"), `s-${i}-mean_speed_mps`);
    cell(tr, fmt(v("time_s"), 1), "", v("time_s"), `s-${i}-time_s`);
    cell(tr, m ? `${m.lines_flown} of ${m.lines}` : "-", "", v("lines_flown"), `s-${i}-lines`);
    tb.appendChild(tr);
    const n = r.now || {}, S = job.start;
    const rows = [["t", fmt(n.t, 2) + " s"], ["north x", fmt(n.x, 1) + " m"], ["east y", fmt(n.y, 1) + " m"],
      ["altitude", fmt(n.alt, 1) + " m"], ["clearance", fmt(n.clearance, 2) + " m"],
      ["speed", fmt(n.speed, 2) + " m/s"], ["heading", fmt(n.yaw != null ? ((n.yaw * 180 / Math.PI) % 360 + 360) % 360 : null, 0) + "°"],
      ["line", n.leg != null ? `${n.leg + 1} of ${S.pattern.lines.length}` : "-"],
      ["along s", fmt(n.s, 1) + " m"], ["across e", fmt(n.e, 2) + " m"],
      ["beam angle", fmt(S.tilt_deg, 0) + "°"]];
    const box = document.createElement("div");
    box.className = "run";
    box.style.borderLeft = `4px solid ${COLORS[i]}`;
    box.innerHTML = `<h3>${r.label}</h3><dl>` + rows.map(([a, b]) => `<dt>${a}</dt><dd id="sro-${i}-${a.split(" ")[0]}">${b}</dd>`).join("") +
      `</dl><small>${r.status || ""}</small>`;
    $("sreadouts").appendChild(box);
  });
}

// ------------------------------------------------------------------ the field's drawing
function groundColor(f) { // low: green, high: brown-white (a hypsometric ramp)
  const stops = [[0, [46, 120, 60]], [0.35, [140, 170, 80]], [0.65, [200, 170, 110]], [1, [245, 240, 230]]];
  f = Math.max(0, Math.min(1, f));
  for (let k = 1; k < stops.length; k++) {
    if (f <= stops[k][0]) {
      const [f0, c0] = stops[k - 1], [f1, c1] = stops[k], u = (f - f0) / (f1 - f0);
      return c0.map((c, j) => c + u * (c1[j] - c));
    }
  }
  return stops[stops.length - 1][1];
}

function mapImage(m) { // the height map as an image, north up, with a hill shade from the north-west
  const cv = document.createElement("canvas");
  cv.width = m.ny; cv.height = m.nx;
  const ctx = cv.getContext("2d"), img = ctx.createImageData(m.ny, m.nx);
  const span = Math.max(m.hi - m.lo, 1e-6);
  for (let i = 0; i < m.nx; i++) {
    for (let j = 0; j < m.ny; j++) {
      const h = m.h[i][j];
      const dn = (m.h[Math.min(i + 1, m.nx - 1)][j] - m.h[Math.max(i - 1, 0)][j]) / (2 * m.cell);
      const de = (m.h[i][Math.min(j + 1, m.ny - 1)] - m.h[i][Math.max(j - 1, 0)]) / (2 * m.cell);
      const shade = Math.max(0.55, Math.min(1.25, 1 + 0.9 * (dn * 0.7071 - de * 0.7071)));
      const c = groundColor((h - m.lo) / span), o = 4 * ((m.nx - 1 - i) * m.ny + j);
      img.data[o] = c[0] * shade; img.data[o + 1] = c[1] * shade; img.data[o + 2] = c[2] * shade; img.data[o + 3] = 255;
    }
  }
  ctx.putImageData(img, 0, 0);
  return cv;
}

function legFrame(leg, p) { // (s, e) of the point p = [north, east] in the frame of a line
  const dn = leg.b[0] - leg.a[0], de = leg.b[1] - leg.a[1], L = Math.hypot(dn, de);
  const un = dn / L, ue = de / L, x = p[0] - leg.a[0], y = p[1] - leg.a[1];
  return [x * un + y * ue, -x * ue + y * un, L];
}

function drawSurvey() {
  const S = job.start, m = S.map, r = job.runs[0], n = r.now;
  // the map: east to the right, north up, at equal scale
  const cv = $("fieldmap");
  const W = cv.width - 58, H = cv.height - 42;
  let e0 = m.y0, e1 = m.y0 + m.ny * m.cell, n0 = m.x0, n1 = m.x0 + m.nx * m.cell;
  const k = Math.max((e1 - e0) / W, (n1 - n0) / H);
  const ec = (e0 + e1) / 2, nc = (n0 + n1) / 2;
  const g = frame(cv, ec - k * W / 2, ec + k * W / 2, nc - k * H / 2, nc + k * H / 2, "east y [m]", "north x [m]");
  const c = g.ctx;
  c.imageSmoothingEnabled = true;
  job.mapRect = [g.sx(e0), g.sy(n1), g.sx(e1) - g.sx(e0), g.sy(n0) - g.sy(n1)]; // where the map is drawn [px]
  c.drawImage(job.mapImage, ...job.mapRect);
  const en = (p) => [p[1], p[0]]; // [north, east] -> the frame's [x = east, y = north]
  const cur = n && n.leg != null ? n.leg : 0;
  dots(g, r.feet.map(en), "rgba(214,39,40,0.55)", 1.6);
  line(g, r.path.map(en), COLORS[0], 2);
  S.pattern.lines.forEach((ln, i) => { // the pattern over the flown path: the path's offsets show
    line(g, [en(ln[0]), en(ln[1])], "#000", i === cur ? 1.6 : 1, [5, 4]);
    c.fillStyle = "#000"; c.font = "11px system-ui"; c.textAlign = "center";
    c.fillText(String(i + 1), g.sx(ln[0][1]), g.sy(ln[0][0]) + (ln[0][0] < ln[1][0] ? 14 : -6));
  });
  if (r.beam && n) {
    const [bx0, by0, , bx1, by1, , hit] = r.beam;
    line(g, [[by0, bx0], [by1, bx1]], hit ? "#d62728" : "#999", 1.5, hit ? [] : [6, 4]);
  }
  if (n) { // the vehicle, pointing along its heading
    const px = g.sx(n.y), py = g.sy(n.x), a = n.yaw;
    c.fillStyle = COLORS[0]; c.beginPath();
    c.moveTo(px + 9 * Math.sin(a), py - 9 * Math.cos(a));
    c.lineTo(px + 5 * Math.sin(a + 2.4), py - 5 * Math.cos(a + 2.4));
    c.lineTo(px + 5 * Math.sin(a - 2.4), py - 5 * Math.cos(a - 2.4));
    c.closePath(); c.fill();
  }
  c.restore();
  legend(g, [[`ground ${fmt(m.lo, 1)} (green) .. ${fmt(m.hi, 1)} m`, "rgb(200,170,110)"], ["pattern (current line bold)", "#000"],
    ["flown path", COLORS[0]], ["beam footprints (hits)", "rgb(214,39,40)"]]);
  drawLeg($("legprof"), S, r, cur);
}

function drawLeg(cv, S, r, k) {
  const leg = S.legs[k], n = r.now, alt = S.pattern.alt_m, half = S.pattern.spacing_m / 2;
  const ter = leg.s.map((s, i) => [s, leg.h[i]]);
  const near = (pts, z) => pts.map((p) => { const [s, e] = legFrame(leg, p); return [s, p[z], e]; })
    .filter((q) => Math.abs(q[2]) < half && q[0] >= leg.s[0] && q[0] <= leg.s[leg.s.length - 1]);
  const path = near(r.path, 2), feet = near(r.feet, 2);
  let [y0, y1] = bounds(ter, Infinity, -Infinity);
  y1 += alt;
  [y0, y1] = bounds(path.concat(feet), y0, y1);
  if (n) y1 = Math.max(y1, n.alt);
  y0 -= 2; y1 += 6;
  const g = frame(cv, leg.s[0], leg.s[leg.s.length - 1], y0, y1,
    `along line ${k + 1} of ${S.pattern.lines.length}, s [m] from its start`, "altitude [m]");
  fillTerrain(g, ter, y0);
  line(g, ter.map((p) => [p[0], p[1] + alt]), "#555", 1, [5, 4]);
  dots(g, feet, "rgba(214,39,40,0.7)", 1.8);
  line(g, path, COLORS[0], 2);
  if (n && n.leg === k) {
    if (r.beam) {
      const [bx0, by0, ba0, bx1, by1, bz1, hit] = r.beam;
      const p0 = legFrame(leg, [bx0, by0]), p1 = legFrame(leg, [bx1, by1]);
      line(g, [[p0[0], ba0], [p1[0], bz1]], hit ? "#d62728" : "#999", 1.5, hit ? [] : [6, 4]);
      if (hit) dots(g, [[p1[0], bz1]], "#d62728", 4);
    }
    dots(g, [[n.s, n.alt]], COLORS[0], 5);
  }
  g.ctx.restore();
  legend(g, [["ground along the line", "#cdbb97"], ["asked height above it", "#555"], ["flown (within half a spacing)", COLORS[0]],
    ["beam, footprints", "#d62728"]], true);
}

// ------------------------------------------------------------------ drawing
function niceStep(span, n) {
  const raw = span / n, p = Math.pow(10, Math.floor(Math.log10(raw))), f = raw / p;
  return (f < 1.5 ? 1 : f < 3 ? 2 : f < 7 ? 5 : 10) * p;
}

function frame(cv, x0, x1, y0, y1, xlabel, ylabel) {
  const ctx = cv.getContext("2d");
  const L = 48, R = 10, T = 8, B = 34, W = cv.width - L - R, H = cv.height - T - B;
  ctx.clearRect(0, 0, cv.width, cv.height);
  const sx = (x) => L + (x - x0) / (x1 - x0) * W, sy = (y) => T + H - (y - y0) / (y1 - y0) * H;
  ctx.strokeStyle = "#ddd"; ctx.fillStyle = "#444"; ctx.font = "11px system-ui"; ctx.lineWidth = 1;
  const dx = niceStep(x1 - x0, 8), dy = niceStep(y1 - y0, 6);
  ctx.textAlign = "center";
  for (let x = Math.ceil(x0 / dx) * dx; x <= x1; x += dx) {
    ctx.beginPath(); ctx.moveTo(sx(x), T); ctx.lineTo(sx(x), T + H); ctx.stroke();
    ctx.fillText(+x.toFixed(6), sx(x), T + H + 13);
  }
  ctx.textAlign = "right";
  for (let y = Math.ceil(y0 / dy) * dy; y <= y1; y += dy) {
    ctx.beginPath(); ctx.moveTo(L, sy(y)); ctx.lineTo(L + W, sy(y)); ctx.stroke();
    ctx.fillText(+y.toFixed(6), L - 4, sy(y) + 4);
  }
  ctx.textAlign = "center";
  ctx.fillText(xlabel, L + W / 2, cv.height - 4);
  ctx.save(); ctx.translate(11, T + H / 2); ctx.rotate(-Math.PI / 2); ctx.fillText(ylabel, 0, 0); ctx.restore();
  ctx.strokeStyle = "#888"; ctx.strokeRect(L, T, W, H);
  ctx.save(); ctx.beginPath(); ctx.rect(L, T, W, H); ctx.clip();
  return { ctx, sx, sy, T, H, L, W };
}

function line(g, pts, color, width, dash) {
  if (!pts.length) return;
  const c = g.ctx;
  c.strokeStyle = color; c.lineWidth = width || 1.5; c.setLineDash(dash || []);
  c.beginPath();
  pts.forEach((p, i) => (i ? c.lineTo(g.sx(p[0]), g.sy(p[1])) : c.moveTo(g.sx(p[0]), g.sy(p[1]))));
  c.stroke(); c.setLineDash([]);
}

function dots(g, pts, color, r) {
  const c = g.ctx;
  c.fillStyle = color;
  for (const p of pts) { c.beginPath(); c.arc(g.sx(p[0]), g.sy(p[1]), r, 0, 2 * Math.PI); c.fill(); }
}

function terrainPts() {
  if (job.start.terrain) return job.start.terrain.x.map((x, i) => [x, job.start.terrain.h[i]]);
  return job.runs[0].terrain; // field view: the terrain below the flown path, as the truth log has it
}

function fillTerrain(g, pts, ybottom) {
  if (!pts.length) return;
  const c = g.ctx;
  c.fillStyle = "#cdbb97";
  c.beginPath();
  c.moveTo(g.sx(pts[0][0]), g.sy(ybottom));
  for (const p of pts) c.lineTo(g.sx(p[0]), g.sy(p[1]));
  c.lineTo(g.sx(pts[pts.length - 1][0]), g.sy(ybottom));
  c.closePath(); c.fill();
  line(g, pts, "#7a6544", 1.2);
}

function bounds(pts, lo, hi) {
  for (const p of pts) { lo = Math.min(lo, p[1]); hi = Math.max(hi, p[1]); }
  return [lo, hi];
}

function draw() {
  drawQueued = false;
  if (!job) return;
  if (job.start.kind === "survey") { drawSurvey(); return; }
  const ter = terrainPts();
  const c = job.start.clearance_m != null ? job.start.clearance_m : job.runs[0].c;
  // trajectory panel: the whole flight
  let [x0, x1] = job.start.x_range || [0, 1];
  if (job.start.distance_m != null) x1 = Math.min(x1, job.start.distance_m + 40); // the flight, not the terrain beyond
  if (!job.start.x_range) {
    const xs = job.runs[0].path.map((p) => p[0]).concat(job.runs[0].hits.map((p) => p[0]));
    if (xs.length) { x0 = Math.min(...xs) - 5; x1 = Math.max(...xs) + 20; }
  }
  let [y0, y1] = bounds(ter, Infinity, -Infinity);
  for (const r of job.runs) [y0, y1] = bounds(r.path.concat(r.hits), y0, y1);
  if (c != null) y1 = Math.max(y1, bounds(ter, Infinity, -Infinity)[1] + c);
  if (!isFinite(y0)) { y0 = 0; y1 = 50; }
  y0 = Math.min(y0, 0) - 2; y1 = y1 + 8;
  const g = frame($("traj"), x0, x1, y0, y1, "distance along track x [m]", "altitude [m]");
  fillTerrain(g, ter, y0);
  if (c != null) line(g, ter.map((p) => [p[0], p[1] + c]), "#555", 1, [5, 4]);
  job.runs.forEach((r, i) => {
    dots(g, r.hits, "rgba(40,140,60,0.5)", 1.2);
    line(g, r.plan, i ? "#e39b4f" : "#e67e22", 1.4, i ? [4, 3] : []);
    line(g, r.path, COLORS[i], 2);
    if (r.now) dots(g, [[r.now.x, r.now.alt]], COLORS[i], 4);
  });
  g.ctx.restore();
  legend(g, [["terrain h(x)", "#cdbb97"], ["desired h + c*", "#555"], ["beam hits (map)", "rgb(40,140,60)"],
    ["planned path", "#e67e22"]].concat(job.runs.map((r, i) => [`flown: ${r.label}`, COLORS[i]])));
  job.runs.forEach((r, i) => drawBeam($(`beam${i}`), r, ter, i));
}

function legend(g, items, bottomRight) {
  const c = g.ctx;
  c.font = "11px system-ui"; c.textAlign = "left";
  const w = Math.max(...items.map(([t]) => c.measureText(t).width)) + 34, h = items.length * 14 + 4;
  const x = bottomRight ? g.L + g.W - w - 4 : g.L + 4, top = bottomRight ? g.T + g.H - h - 3 : g.T + 3;
  c.fillStyle = "rgba(255,255,255,0.85)";
  c.fillRect(x, top, w, h);
  let y = top + 13;
  for (const [t, col] of items) {
    c.fillStyle = col; c.fillRect(x + 4, y - 8, 14, 4);
    c.fillStyle = "#222"; c.fillText(t, x + 22, y - 3);
    y += 14;
  }
}

function drawBeam(cv, r, ter, i) {
  const n = r.now;
  if (!n) return;
  // equal scale on both axes, so the beam's angle is true; tall enough for the vehicle, the terrain below
  // it and where the beam meets it, at least 80 m wide, the vehicle at a fifth of the width
  const W = cv.width - 58, Hpx = cv.height - 42;
  let lo = n.alt - 5;
  for (const p of ter) if (p[0] >= n.x - 20 && p[0] <= n.x + 100) lo = Math.min(lo, p[1]);
  if (r.beam) lo = Math.min(lo, r.beam[3]);
  lo -= 5;
  const spanX = Math.max(80, (n.alt + 18 - lo) * W / Hpx), spanY = spanX * Hpx / W;
  const x0 = n.x - 0.2 * spanX, x1 = x0 + spanX, y0 = lo, y1 = lo + spanY;
  const g = frame(cv, x0, x1, y0, y1, `x [m] -- ${r.label}`, "altitude [m]");
  fillTerrain(g, ter.filter((p) => p[0] >= x0 - 30 && p[0] <= x1 + 30), y0);
  dots(g, r.hits.filter((p) => p[0] >= x0), "rgba(40,140,60,0.7)", 1.5);
  line(g, r.path.filter((p) => p[0] >= x0 - 1), COLORS[i], 2);
  if (r.ahead && r.ahead.s.length) {
    const pts = r.ahead.s.map((s, k) => [s, r.ahead.alt[k]]);
    line(g, pts, "#e67e22", 1.5);
    dots(g, pts, "#e67e22", 2.2); // the planner's knots / samples ahead
  }
  if (r.beam) {
    const [bx0, ba0, bx1, ba1, hit] = r.beam;
    line(g, [[bx0, ba0], [bx1, ba1]], hit ? "#d62728" : "#999", 1.5, hit ? [] : [6, 4]);
    if (hit) dots(g, [[bx1, ba1]], "#d62728", 4);
  }
  dots(g, [[n.x, n.alt]], COLORS[i], 5);
  g.ctx.restore();
  legend(g, [["beam, hit point", "#d62728"], ["plan ahead (knots)", "#e67e22"], ["map hits", "rgb(40,140,60)"]], true);
}

// ------------------------------------------------------------------ wiring
async function main() {
  try {
    OPTS = await (await fetch("/api/options")).json();
  } catch (e) {
    say("cannot read the options from the studio server: " + e, true);
    return;
  }
  buildControls();
  buildSurveyControls();
  $("survey_btn").onclick = startSurvey;
  $("start").onclick = start;
  $("stop").onclick = async () => { const r = await post("/api/stop", {}); if (r && !r.stopped) say(r.message); };
  $("save").onclick = save;
  $("upload").onchange = upload;
  $("replay_btn").onclick = async () => {
    const r = await post("/api/replay", { id: $("runs").value, speed: Number($("speed").value) });
    if (r) say(`replaying ${r.labels.join(" vs ")}`);
  };
  $("replay_files").onclick = async () => {
    const r = await post("/api/replay", { companion_log: $("f_comp").value, truth_log: $("f_truth").value, speed: Number($("speed").value) });
    if (r) say(`replaying ${r.labels.join(", ")}`);
  };
  $("attach").onclick = async () => {
    const r = await post("/api/field", { companion_log: $("f_comp").value, truth_log: $("f_truth").value, udp: $("f_udp").value });
    if (r) say(`attached: ${r.labels.join(", ")}`);
  };
  const es = new EventSource("/api/events");
  es.onmessage = onEvent;
  es.onerror = () => say("lost the connection to the studio server; retrying", true);
  es.onopen = () => { if ($("message").textContent.startsWith("lost the connection")) say(""); };
  document.body.dataset.ready = "1";
}
main();
