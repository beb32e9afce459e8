// Swarm dashboard: vanilla JS, canvas, no build step. Reads /api/scenarios and /api/agents,
// streams /api/telemetry over WebSocket, starts and controls missions over REST.
"use strict";

const COLORS = ["#4cc2ff", "#ff5c7a", "#3ddc97", "#ffb347", "#b48cff", "#ff8ad8", "#5ce1e6", "#d4e157", "#ff7043", "#90a4ae"];
// Points kept per agent and plot: the whole mission, thinned to every second point beyond it
// (as the service thins its history); also what the history request asks for.
const MAX_POINTS = 2000;
const $ = (id) => document.getElementById(id);
const WAYPOINTS = "waypoints"; // the scenario select's entry for a custom path

const ui = {
  catalog: null,
  mission: null,          // mission followed by the views
  missionRef: null,       // its waypoint path, when it was started here with one
  leaderOptions: "",      // member ids offered in the reform leader select
  agents: new Map(),      // id -> latest agent frame
  trails: new Map(),      // id -> [[t, x, y, z]]
  dist: new Map(),        // id -> [[t, d]]
  err: new Map(),         // id -> [[t, e]]
  frames: 0,
  dropped: 0,
  lifecycle: "idle",
  dirty: true,
};

const color = (id) => COLORS[id % COLORS.length];
const fmt = (x, digits = 3) => (x === null || x === undefined || Number.isNaN(x) ? "–" : Number(x).toFixed(digits));

function headers(json) {
  const h = {};
  if (json) h["Content-Type"] = "application/json";
  const token = $("token").value.trim();
  if (token) h["Authorization"] = "Bearer " + token;
  return h;
}

function newKey() {
  if (window.crypto && crypto.randomUUID) return crypto.randomUUID();
  return "k-" + Date.now() + "-" + Math.random().toString(16).slice(2);
}

async function api(method, path, body, extra) {
  const init = { method, headers: Object.assign(headers(body !== undefined), extra || {}) };
  if (body !== undefined) init.body = JSON.stringify(body);
  const res = await fetch(path, init);
  const text = await res.text();
  let data = null;
  try { data = text ? JSON.parse(text) : null; } catch (_) { data = { detail: text }; }
  return { ok: res.ok, status: res.status, data };
}

function problemText(r) {
  const d = r.data || {};
  return `${r.status} ${d.title || ""}\n${d.detail || ""}`.trim();
}

// ---------- form ----------

function fillSelect(sel, values, selected) {
  sel.innerHTML = "";
  for (const v of values) {
    const o = document.createElement("option");
    o.value = v; o.textContent = v;
    if (v === selected) o.selected = true;
    sel.appendChild(o);
  }
}

async function loadCatalog() {
  const r = await api("GET", "/api/scenarios");
  if (!r.ok) return;
  ui.catalog = r.data;
  fillSelect($("scenario"), r.data.scenarios.map((s) => s.name).concat([WAYPOINTS]), "path1");
  $("scenario").lastChild.textContent = "waypoints (custom path)";
  fillSelect($("circumstance"), r.data.circumstances, "nominal");
  document.body.dataset.ready = "1";
  ui.dirty = true;
}

function formationFromForm() {
  const shape = $("shape").value;
  if (!shape) return undefined;
  return { shape, spacing_m: Number($("spacing").value) };
}

// "x, y, z" per line -> [[x, y, z]]; throws a message naming the bad line.
function parseWaypoints() {
  const lines = $("waypoints").value.split("\n").map((l) => l.trim()).filter((l) => l);
  return lines.map((l, i) => {
    const p = l.split(/[\s,;]+/).map(Number);
    if (p.length !== 3 || !p.every(Number.isFinite)) throw new Error(`waypoint line ${i + 1}: expected "x, y, z", got "${l}"`);
    return p;
  });
}

function onScenarioChange() {
  $("waypoint-fields").hidden = $("scenario").value !== WAYPOINTS;
  ui.dirty = true;
}

function missionBody() {
  const body = {
    scenario: $("scenario").value,
    controller: $("controller").value,
    followers: Number($("followers").value),
    circumstance: $("circumstance").value,
    clock: $("clock").value,
  };
  const formation = formationFromForm();
  if (formation) body.formation = formation;
  if ($("gamma").value !== "") body.gamma = Number($("gamma").value);
  if ($("duration").value !== "") body.duration_s = Number($("duration").value);
  if (body.scenario === WAYPOINTS) {
    delete body.scenario;
    body.reference = { waypoints: parseWaypoints(), speed_mps: Number($("speed").value) };
  }
  return body;
}

function showError(text) {
  const box = $("form-error");
  box.hidden = !text;
  box.textContent = text || "";
}

async function startMission(ev) {
  ev.preventDefault();
  showError("");
  $("start").disabled = true;
  const key = newKey();
  let r, body;
  try {
    body = missionBody();
    r = await api("POST", "/api/missions", body, { "Idempotency-Key": key });
    if (r.status === 0 || r.status >= 502) r = await api("POST", "/api/missions", body, { "Idempotency-Key": key });
  } catch (e) {
    r = { ok: false, status: 0, data: { detail: String(e) } };
  } finally {
    $("start").disabled = false;
  }
  if (!r.ok) { showError(problemText(r)); return; }
  follow(r.data.id);
  ui.missionRef = body.reference ? body.reference.waypoints : null;
  showEpoch(r.data.epoch, r.data.leader);
}

function showEpoch(epoch, leader) {
  $("epoch").textContent = epoch ?? "–";
  $("leader").textContent = leader ?? "–";
}

function follow(id) {
  if (ui.mission === id) return;
  ui.mission = id;
  ui.missionRef = null;
  ui.trails.clear(); ui.dist.clear(); ui.err.clear();
  ui.lifecycle = "started";
  $("mission-id").textContent = id;
  $("stop").disabled = false;
  $("reform-fields").disabled = false;
  showEpoch(null, null);
  $("report-link").hidden = true;
  // Recorded from its first sample: the link works while the mission flies, too.
  $("recording-link").href = `/api/missions/${id}/recording.mcap`;
  $("recording-link").dataset.mission = id;
  $("recording-link").hidden = false;
  $("events").innerHTML = "";
  ui.dirty = true;
  // Joined during the mission: the header comes from the API now, not from the next event,
  // and the plots from the mission's recorded history, not from the moment the page connected.
  api("GET", `/api/missions/${id}`).then((r) => {
    if (!r.ok || ui.mission !== id) return;
    const d = r.data, c = d.coordinator;
    showEpoch(c ? c.epoch : d.epoch, c ? c.leader : d.leader);
    if (d.lifecycle) ui.lifecycle = d.lifecycle;
    ui.dirty = true;
  });
  loadHistory(id);
}

// The recorded samples go before the live ones already drawn: those older than an agent's first
// live point, so there is neither a gap (the socket was streaming before the request) nor a
// duplicate.
async function loadHistory(id) {
  const r = await api("GET", `/api/missions/${id}/history?max_points=${MAX_POINTS}`);
  if (!r.ok || ui.mission !== id) return;
  const before = (map, aid, points) => {
    const live = map.get(aid) || [];
    const t0 = live.length ? live[0][0] : Infinity;
    map.set(aid, thin(points.filter((p) => p[0] < t0).concat(live)));
  };
  const dist = (s) => s.leader_distance_m !== null && s.leader_distance_m !== undefined;
  const err = (s) => s.formation_error_m !== null && s.formation_error_m !== undefined;
  for (const a of r.data.agents) {
    before(ui.trails, a.id, a.samples.map((s) => [s.t_s, ...s.p_m]));
    before(ui.dist, a.id, a.samples.filter(dist).map((s) => [s.t_s, s.leader_distance_m]));
    before(ui.err, a.id, a.samples.filter(err).map((s) => [s.t_s, s.formation_error_m]));
  }
  ui.historyLoaded = id;
  ui.dirty = true;
}

async function stopMission() {
  if (ui.mission === null) return;
  const r = await api("POST", `/api/missions/${ui.mission}/stop`);
  message(r.ok ? `mission ${ui.mission} stopped` : problemText(r));
}

// E-stop: published straight to the agents by the web service, again until each shows it no
// longer flies (200) or the service's timeout passed (202, naming those that did not); the
// roster's mode column shows each agent landing, landed (or, before that, holding).
async function estop() {
  const body = $("estop-cut").checked ? { cut: true } : {};
  const r = await api("POST", "/api/estop", body);
  if (!r.ok) { message(problemText(r)); return; }
  const missing = r.data.unacknowledged || [];
  message(`e-stop sent (${r.data.action}) to every agent: ` +
    (missing.length ? `not acknowledged by agent ${missing.join(", ")}` : "acknowledged by all"));
}

async function reform() {
  if (ui.mission === null) return;
  const body = {};
  if ($("reform-shape").value) body.formation = { shape: $("reform-shape").value, spacing_m: Number($("reform-spacing").value) };
  if ($("reform-leader").value) body.leader = Number($("reform-leader").value);
  if (!body.formation && body.leader === undefined) { message("choose a shape, a leader, or both"); return; }
  const r = await api("POST", `/api/missions/${ui.mission}/formation`, body);
  if (!r.ok) { message(problemText(r)); return; }
  showEpoch(r.data.epoch, r.data.leader);
  message(`formation applied: epoch ${r.data.epoch}, leader ${r.data.leader}`);
  $("reform-leader").value = "";
}

// The leader select offers the followed mission's members (rebuilt only when they change).
function updateLeaderOptions() {
  const ids = [...ui.agents.values()].filter((a) => a.mission === ui.mission && a.present !== false).map((a) => a.id).sort((a, b) => a - b);
  const key = ids.join(",");
  if (key === ui.leaderOptions) return;
  ui.leaderOptions = key;
  const sel = $("reform-leader"), keep = sel.value;
  sel.innerHTML = `<option value="">keep</option>` + ids.map((id) => `<option value="${id}">agent ${id}</option>`).join("");
  sel.value = ids.includes(Number(keep)) ? keep : "";
}

function message(text) {
  const m = $("control-msg");
  m.hidden = false;
  m.textContent = text;
}

// ---------- telemetry ----------

// Every second point beyond MAX_POINTS, the newest always kept.
function thin(a) {
  if (a.length <= MAX_POINTS) return a;
  return a.filter((_, i) => i % 2 === 0 || i === a.length - 1);
}

// Points are [t, ...]: one whose time is not after the newest one's is already drawn.
function push(map, id, point) {
  let a = map.get(id);
  if (!a) { a = []; map.set(id, a); }
  const last = a[a.length - 1];
  if (last && last[0] >= point[0]) return;
  a.push(point);
  if (a.length > MAX_POINTS) map.set(id, thin(a));
}

// The earliest mission time any plot of the followed mission shows (the browser test reads it).
function plotStartS() {
  let t = Infinity;
  for (const m of [ui.trails, ui.dist, ui.err]) for (const a of m.values()) if (a.length) t = Math.min(t, a[0][0]);
  return Number.isFinite(t) ? t : null;
}

function onFrame(frame) {
  ui.frames += 1;
  ui.dropped = frame.dropped;
  if (ui.mission === null && frame.agents.length) {
    const flying = frame.agents.find((a) => a.mode === "flying" || a.mode === "waiting");
    if (flying) follow(flying.mission);
  }
  for (const a of frame.agents) {
    ui.agents.set(a.id, a);
    if (a.mission !== ui.mission) continue;
    push(ui.trails, a.id, [a.time_s, ...a.p_m]);
    if (a.leader_distance_m !== null && a.leader_distance_m !== undefined) push(ui.dist, a.id, [a.time_s, a.leader_distance_m]);
    if (a.formation_error_m !== null && a.formation_error_m !== undefined) push(ui.err, a.id, [a.time_s, a.formation_error_m]);
  }
  for (const e of frame.events) onEvent(e);
  ui.dirty = true;
}

function onEvent(e) {
  if (ui.mission !== null && e.mission !== ui.mission) return;
  let text = e.kind.replace(/_/g, " ");
  if (e.lifecycle) { text += ": " + e.lifecycle; ui.lifecycle = e.lifecycle; }
  if (e.kind === "formation_changed") text += `: leader ${e.agent}, followers ${(e.followers || []).join(", ") || "none"}`;
  else if (e.agent !== undefined) text += ` agent ${e.agent}`;
  if (e.old !== undefined) text += ` (was ${e.old})`;
  if (e.kind === "leader_changed" || e.kind === "formation_changed") showEpoch(e.epoch, e.agent);
  if (e.kind === "completed") {
    ui.lifecycle = "completed";
    if (e.metrics && e.metrics.formation_rmse_m !== undefined) text += ` · formation RMSE ${fmt(e.metrics.formation_rmse_m)} m`;
  }
  if (ui.lifecycle === "completed" || ui.lifecycle === "aborted") {
    const link = $("report-link");
    link.href = `/api/missions/${e.mission}/report`;
    link.hidden = false;
  }
  const li = document.createElement("li");
  li.innerHTML = `<span class="t">${fmt(e.time_s, 1)} s</span>`;
  li.appendChild(document.createTextNode(text));
  $("events").prepend(li);
}

function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  // Browsers cannot set Authorization on a WebSocket: the token travels as a subprotocol.
  const token = $("token").value.trim();
  const protocols = token ? ["swarm-telemetry", "bearer." + token] : [];
  const ws = new WebSocket(`${proto}//${location.host}/api/telemetry?hz=30`, protocols);
  ui.ws = ws;
  ws.onopen = () => { $("link").textContent = "telemetry: live"; $("link").className = "pill on"; };
  ws.onmessage = (m) => { try { onFrame(JSON.parse(m.data)); } catch (e) { console.error(e); } };
  ws.onclose = () => {
    $("link").textContent = "telemetry: reconnecting"; $("link").className = "pill off";
    setTimeout(connect, 1000);
  };
}

async function pollRoster() {
  const r = await api("GET", "/api/agents");
  if (r.ok) { ui.roster = r.data; ui.dirty = true; }
}

// ---------- drawing ----------

function bounds(points, equal, w, h) {
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const [x, y] of points) {
    if (!Number.isFinite(x) || !Number.isFinite(y)) continue;
    x0 = Math.min(x0, x); x1 = Math.max(x1, x); y0 = Math.min(y0, y); y1 = Math.max(y1, y);
  }
  if (!Number.isFinite(x0)) { x0 = -1; x1 = 1; y0 = -1; y1 = 1; }
  if (x1 - x0 < 1e-6) { x0 -= 1; x1 += 1; }
  if (y1 - y0 < 1e-6) { y0 -= 0.5; y1 += 0.5; }
  const px = (x1 - x0) * 0.08, py = (y1 - y0) * 0.08;
  x0 -= px; x1 += px; y0 -= py; y1 += py;
  if (equal) {
    const sx = (w - 60) / (x1 - x0), sy = (h - 40) / (y1 - y0);
    if (sx > sy) { const c = (x0 + x1) / 2, half = (w - 60) / sy / 2; x0 = c - half; x1 = c + half; }
    else { const c = (y0 + y1) / 2, half = (h - 40) / sx / 2; y0 = c - half; y1 = c + half; }
  }
  return { x0, x1, y0, y1 };
}

function niceStep(span) {
  const raw = span / 6, mag = Math.pow(10, Math.floor(Math.log10(raw))), n = raw / mag;
  return mag * (n < 1.5 ? 1 : n < 3.5 ? 2 : n < 7.5 ? 5 : 10);
}

function axes(ctx, b, w, h, xl, yl) {
  const L = 48, R = 12, T = 10, B = 30;
  const sx = (x) => L + (x - b.x0) / (b.x1 - b.x0) * (w - L - R);
  const sy = (y) => T + (h - T - B) - (y - b.y0) / (b.y1 - b.y0) * (h - T - B);
  ctx.fillStyle = "#0b101a"; ctx.fillRect(0, 0, w, h);
  ctx.font = "12px system-ui, sans-serif"; ctx.lineWidth = 1;
  const grid = (lo, hi, fn) => { const s = niceStep(hi - lo); for (let v = Math.ceil(lo / s) * s; v <= hi + 1e-9; v += s) fn(v, s); };
  ctx.strokeStyle = "#1d2740"; ctx.fillStyle = "#8d99b3";
  grid(b.x0, b.x1, (v, s) => { const x = sx(v); ctx.beginPath(); ctx.moveTo(x, T); ctx.lineTo(x, h - B); ctx.stroke(); ctx.textAlign = "center"; ctx.fillText(v.toFixed(s < 1 ? 1 : 0), x, h - B + 15); });
  grid(b.y0, b.y1, (v, s) => { const y = sy(v); ctx.beginPath(); ctx.moveTo(L, y); ctx.lineTo(w - R, y); ctx.stroke(); ctx.textAlign = "right"; ctx.fillText(v.toFixed(s < 1 ? 1 : 0), L - 6, y + 4); });
  ctx.textAlign = "right"; ctx.fillText(xl, w - R, h - 4);
  ctx.save(); ctx.translate(12, T + 4); ctx.rotate(-Math.PI / 2); ctx.textAlign = "right"; ctx.fillText(yl, 0, 0); ctx.restore();
  return { sx, sy };
}

function line(ctx, pts, s, stroke, width, dash) {
  if (pts.length < 2) return;
  ctx.strokeStyle = stroke; ctx.lineWidth = width; ctx.setLineDash(dash || []);
  ctx.beginPath();
  pts.forEach(([x, y], i) => (i ? ctx.lineTo(s.sx(x), s.sy(y)) : ctx.moveTo(s.sx(x), s.sy(y))));
  ctx.stroke(); ctx.setLineDash([]);
}

function reference() {
  if (ui.missionRef) return ui.missionRef;
  if ($("scenario").value === WAYPOINTS) { try { return parseWaypoints(); } catch (_) { return []; } }
  if (!ui.catalog) return [];
  const s = ui.catalog.scenarios.find((x) => x.name === $("scenario").value);
  return s ? s.reference_m : [];
}

function drawView(id, ix, iy, xl, yl) {
  const c = $(id), ctx = c.getContext("2d"), w = c.width, h = c.height;
  const ref = reference().map((p) => [p[ix], p[iy]]);
  const all = ref.slice();
  // Trail points are [t, x, y, z].
  for (const t of ui.trails.values()) for (const p of t) all.push([p[ix + 1], p[iy + 1]]);
  const s = axes(ctx, bounds(all, true, w, h), w, h, xl, yl);
  line(ctx, ref, s, "#6b7899", 1.5, [6, 5]);
  for (const [aid, t] of ui.trails) line(ctx, t.map((p) => [p[ix + 1], p[iy + 1]]), s, color(aid), 2);
  for (const [aid, t] of ui.trails) {
    const p = t[t.length - 1], a = ui.agents.get(aid);
    if (!p) continue;
    const x = s.sx(p[ix + 1]), y = s.sy(p[iy + 1]);
    ctx.fillStyle = color(aid); ctx.beginPath();
    ctx.arc(x, y, a && a.role === "leader" ? 7 : 5, 0, Math.PI * 2); ctx.fill();
    ctx.strokeStyle = "#0b101a"; ctx.lineWidth = 2; ctx.stroke();
    ctx.fillStyle = "#e6ebf5"; ctx.textAlign = "left"; ctx.fillText(String(aid) + (a && a.role === "leader" ? " L" : ""), x + 8, y - 6);
  }
}

// A time series in metres; under 10 cm it is drawn in millimetres, so the ticks do not all
// read 0.0.
function drawSeries(id, map, name) {
  const c = $(id), ctx = c.getContext("2d"), w = c.width, h = c.height;
  let top = 0;
  for (const s of map.values()) for (const p of s) top = Math.max(top, Math.abs(p[1]));
  const mm = top > 0 && top < 0.1, k = mm ? 1000 : 1;
  const scaled = new Map([...map].map(([aid, pts]) => [aid, pts.map((p) => [p[0], p[1] * k])]));
  const all = [];
  for (const s of scaled.values()) for (const p of s) all.push(p);
  const b = bounds(all, false, w, h);
  b.y0 = Math.min(b.y0, 0);
  const s = axes(ctx, b, w, h, "t [s]", `${name} [${mm ? "mm" : "m"}]`);
  for (const [aid, pts] of scaled) line(ctx, pts, s, color(aid), 2);
}

function drawRoster() {
  const ids = new Set([...ui.agents.keys(), ...(ui.roster || []).map((r) => r.id)]);
  const present = new Map((ui.roster || []).map((r) => [r.id, r]));
  const rows = [...ids].sort((a, b) => a - b).map((id) => {
    const a = ui.agents.get(id) || {}, r = present.get(id) || {};
    const h = a.health || r.health || {};
    const mode = a.mode || r.mode || "–";
    const absent = r.present === false ? " class=\"absent\"" : "";
    return `<tr${absent}><td><i style="display:inline-block;width:10px;height:10px;border-radius:2px;background:${color(id)};margin-right:6px"></i>${id}</td>` +
      `<td>${a.role || r.role || "–"}</td><td><span class="badge mode-${mode}">${mode}</span></td><td>${a.mission ?? r.mission ?? "–"}</td>` +
      `<td>${fmt(a.formation_error_m)}</td><td>${fmt(a.leader_distance_m)}</td><td>${h.leader_age_ms ?? "–"}</td>` +
      `<td>${h.decode_errors ?? "–"}</td><td>${h.missed_deadlines ?? "–"}</td><td>${r.last_seen_ms ?? a.age_ms ?? "–"}</td></tr>`;
  });
  $("roster").querySelector("tbody").innerHTML = rows.join("");
  $("legend").innerHTML = [...ui.trails.keys()].map((id) => {
    const a = ui.agents.get(id);
    return `<span><i style="background:${color(id)}"></i>agent ${id}${a && a.role === "leader" ? " (leader)" : ""}</span>`;
  }).join("") + `<span><i style="background:#6b7899"></i>reference (dashed)</span>`;
}

// Link health: one row per agent with a state, from its frame's health and link fields.
function drawLinkHealth() {
  const rows = [...ui.agents.values()].sort((a, b) => a.id - b.id).map((a) => {
    const h = a.health || {}, l = a.link || {};
    const loss = l.loss_rate == null ? "–" : (100 * l.loss_rate).toFixed(1);
    return `<tr><td>${a.id}</td><td>${a.role || "–"}</td><td>${h.leader_age_ms ?? "–"}</td>` +
      `<td>${loss}</td><td>${l.lost ?? "–"} / ${l.received ?? "–"}</td></tr>`;
  });
  $("link-health").querySelector("tbody").innerHTML = rows.join("");
}

function render() {
  if (ui.dirty) {
    ui.dirty = false;
    drawView("top", 0, 1, "x [m]", "y [m]");
    drawView("side", 0, 2, "x [m]", "z [m]");
    drawSeries("dist", ui.dist, "d");
    drawSeries("err", ui.err, "e");
    drawRoster();
    drawLinkHealth();
    updateLeaderOptions();
    const mine = [...ui.agents.values()].filter((a) => a.mission === ui.mission);
    const t = mine.reduce((m, a) => Math.max(m, a.time_s), 0);
    $("sim-time").textContent = t.toFixed(1);
    $("agent-count").textContent = mine.length;
    $("frame-count").textContent = ui.frames;
    $("dropped-count").textContent = ui.dropped;
    $("mission-state").textContent = ui.lifecycle;
  }
  requestAnimationFrame(render);
}

$("mission-form").addEventListener("submit", startMission);
$("stop").addEventListener("click", stopMission);
$("estop").addEventListener("click", estop);
$("reform").addEventListener("click", reform);
$("scenario").addEventListener("change", onScenarioChange);
$("waypoints").addEventListener("input", () => { ui.dirty = true; });
// With a token the download must carry it: a plain link cannot set Authorization.
$("recording-link").addEventListener("click", async (ev) => {
  if (!$("token").value.trim()) return;
  ev.preventDefault();
  const id = ev.currentTarget.dataset.mission;
  const res = await fetch(`/api/missions/${id}/recording.mcap`, { headers: headers(false) });
  if (!res.ok) return;
  const url = URL.createObjectURL(await res.blob());
  const a = Object.assign(document.createElement("a"), { href: url, download: `mission-${id}.mcap` });
  a.click();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
});

const saved = localStorage.getItem("swarm-token");
if (saved) $("token").value = saved;
$("token").addEventListener("change", () => {
  localStorage.setItem("swarm-token", $("token").value);
  if (ui.ws) ui.ws.close(); // reconnects with the new token
});
loadCatalog();
connect();
pollRoster();
setInterval(pollRoster, 2000);
requestAnimationFrame(render);
