// The BalanceBot web console: live data from the viewer's /api/events (Server-Sent Events),
// commands to /api/estop and, when the viewer allows driving (--allow-drive), /api/cmd_vel and
// /api/resume; when it allows changing the arena (--allow-arena), /api/arena from clicks on
// the map. Plain JavaScript, no library, works offline.
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token");
// The server gave this page the token as an HttpOnly cookie (a token it can carry): the
// address bar drops it, and the feed's URL carries none.
const TOKEN_IN_COOKIE = TOKEN !== null && /^[A-Za-z0-9._~-]+$/.test(TOKEN);
if (TOKEN_IN_COOKIE) history.replaceState(null, "", location.pathname);
const WINDOW_S = 10;            // the plots' time span, robot time
const DRIVE_PERIOD_MS = 100;    // 10 Hz while a key is held
const DRIVE = { linear: 0.3, angular: 1.2 };  // m/s, rad/s per held key
const KEYS = {                  // key -> [linear sign, angular sign]
  w: [1, 0], ArrowUp: [1, 0], s: [-1, 0], ArrowDown: [-1, 0],
  a: [0, 1], ArrowLeft: [0, 1], d: [0, -1], ArrowRight: [0, -1],
};
const SPEED_STOPS = [[0, [51, 77, 255]], [0.5, [51, 230, 77]], [1, [255, 51, 38]]];

// What the page knows, also read by the browser test.
const bb = window.bbConsole = {
  telemetry: 0, plans: 0, rateHz: 0, robotPx: null, plotPoints: {}, cmdSent: 0,
  cmdDelivered: 0, cmdUndelivered: 0, drive: null, resumeSent: null,
  lastCmd: null, estopSent: false, state: null, v: null, lapTimes: [],
  arenaAllowed: null, arenaSent: 0, arenaResult: null, arenaHeld: [], arenaLanded: 0,
  replan: null,
};
let arenas = [];           // every scenario's arena as the viewer heard it (--allow-arena)
let share = null;          // the latest NS/robot/plan message: {plan, scenario}
let latest = null;         // the latest telemetry
const trail = [];          // true (or odometry) positions
const series = { pitch: [], v: [], omega: [] };
const arrivals = [];
let lapStart = null, lapsSeen = null, prevState = null;

function apiUrl(path) {
  return TOKEN && !TOKEN_IN_COOKIE ? `${path}?token=${encodeURIComponent(TOKEN)}` : path;
}

// A command's outcome: {ok, delivered, error}; ok only when a subscriber received it.
async function post(path, body) {
  const headers = { "Content-Type": "application/json" };
  if (TOKEN) headers["X-Balancebot-Token"] = TOKEN;
  try {
    const reply = await fetch(path, { method: "POST", headers, body: JSON.stringify(body) });
    const answer = await reply.json().catch(() => ({}));
    return { ok: reply.ok && answer.ok === true, delivered: answer.delivered === true,
             error: answer.error || `HTTP ${reply.status}` };
  } catch (error) {
    // the viewer is gone: the controller's deadman stops the robot
    return { ok: false, delivered: false, error: "the viewer does not answer" };
  }
}

// ---------- the live feed ----------
function connect() {
  const events = new EventSource(apiUrl("/api/events"));
  const link = document.getElementById("link");
  events.onopen = () => { link.textContent = "live"; link.className = "badge ok"; };
  events.onerror = () => { link.textContent = "reconnecting…"; link.className = "badge bad"; };
  events.addEventListener("plan", (e) => onPlan(JSON.parse(e.data)));
  events.addEventListener("telemetry", (e) => onTelemetry(JSON.parse(e.data)));
  events.addEventListener("log", (e) => onLog(JSON.parse(e.data)));
  events.addEventListener("status", (e) => onStatus(JSON.parse(e.data)));
  events.addEventListener("arena", (e) => onArena(JSON.parse(e.data)));
}

function onPlan(message) {
  share = message;
  bb.plans += 1;
  fit();
  gateChoices();
  arenaList();
}

// ---------- changing the arena (--allow-arena) ----------
function arenaDown() {
  const name = share && share.scenario ? share.scenario.name : null;
  const mine = arenas.find((a) => a.scenario === name);
  return mine ? mine.add : [];
}

function landed(ob) {
  // An obstacle put down lands when the controller's shared world holds it.
  const have = (share && share.scenario && share.scenario.obstacles) || [];
  return have.some((o) => JSON.stringify(o.circle || o.polygon) ===
                          JSON.stringify(ob.circle || ob.polygon));
}

function onArena(message) {
  arenas = message.arenas || [];
  arenaList();
}

function gateChoices() {
  const select = document.getElementById("arena-mode");
  const gates = (share && share.scenario && share.scenario.gates) || [];
  if (select.options.length === gates.length + 1) return;
  select.replaceChildren(select.options[0], ...gates.map((g) => {
    const option = document.createElement("option");
    option.value = `gate:${g.name}`;
    option.textContent = `move gate ${g.name}`;
    return option;
  }));
}

function arenaList() {
  const down = arenaDown();
  bb.arenaHeld = down.map((ob) => ob.id);
  bb.arenaLanded = down.filter(landed).length;
  const list = document.getElementById("arena-obstacles");
  list.replaceChildren(...down.map((ob) => {
    const item = document.createElement("li");
    const where = ob.circle ? ob.circle.center.map((c) => c.toFixed(2)).join(", ") : "polygon";
    item.textContent = `${ob.id} (${where}) ${landed(ob) ? "· in the robot's world" : "· sent"} `;
    const remove = document.createElement("button");
    remove.type = "button";
    remove.textContent = "remove";
    remove.className = "remove";
    remove.dataset.id = ob.id;
    remove.addEventListener("click", () => changeArena({ remove: [ob.id] }, `remove ${ob.id}`));
    item.append(remove);
    return item;
  }));
}

async function changeArena(change, what) {
  bb.arenaSent += 1;
  const result = await post("/api/arena", change);
  bb.arenaResult = result;
  const line = document.getElementById("arena-state");
  line.textContent = result.ok ? `${what}: delivered` : `${what}: ${result.error}`;
  line.className = result.ok ? "" : "bad";
}

document.getElementById("arena").addEventListener("click", (e) => {
  if (!bb.arenaAllowed || !share || !share.scenario) return;
  const box = arena.getBoundingClientRect();
  const u = (e.clientX - box.left) * arena.width / box.width;
  const v = (e.clientY - box.top) * arena.height / box.height;
  const x = +(u / view.scale + view.x0).toFixed(3), y = +(view.y0 - v / view.scale).toFixed(3);
  const mode = document.getElementById("arena-mode").value;
  if (mode === "obstacle") {
    const radius = Number(document.getElementById("ob-radius").value) || 0.1;
    const id = `ob-${Date.now() % 1000000}`;
    changeArena({ add: [{ id, circle: { center: [x, y], radius } }] },
                `put ${id} down at (${x.toFixed(2)}, ${y.toFixed(2)})`);
    return;
  }
  const name = mode.slice("gate:".length);
  const g = (share.scenario.gates || []).find((gate) => gate.name === name);
  if (!g) return;
  const dx = x - g.center[0], dy = y - g.center[1];
  const moved = (p) => [+(p[0] + dx).toFixed(3), +(p[1] + dy).toFixed(3)];
  changeArena({ gates: [{ name, left: moved(g.left), right: moved(g.right) }] },
              `move gate ${name} to (${x.toFixed(2)}, ${y.toFixed(2)})`);
});

function onStatus(status) {
  if (bb.drive === null) {  // fixed for the viewer's life: --allow-drive
    bb.drive = status.drive === true;
    document.getElementById("drive").hidden = !bb.drive;
    document.getElementById("drive-off").hidden = bb.drive;
  }
  if (bb.arenaAllowed === null) {  // fixed for the viewer's life: --allow-arena
    bb.arenaAllowed = status.arena === true;
    document.getElementById("arena-edit").hidden = !bb.arenaAllowed;
    arena.style.cursor = bb.arenaAllowed ? "crosshair" : "";
  }
  const link = document.getElementById("link");
  link.textContent = status.controller ? "live · controller reachable" : "live · no controller";
  link.className = status.controller ? "badge ok" : "badge";
}

function onTelemetry(m) {
  latest = m;
  bb.telemetry += 1;
  bb.state = m.state;
  bb.v = m.v;
  const now = performance.now();
  arrivals.push(now);
  while (arrivals.length && arrivals[0] < now - 2000) arrivals.shift();
  bb.rateHz = arrivals.length / 2;
  const pose = m.pose_true || m.pose_odom;
  if (pose && Number.isFinite(pose.x)) {
    const last = trail[trail.length - 1];
    if (!last || Math.hypot(last[0] - pose.x, last[1] - pose.y) > 0.005) trail.push([pose.x, pose.y]);
    if (trail.length > 5000) trail.shift();
  }
  for (const name of Object.keys(series)) {
    const value = m[name];
    if (typeof value !== "number") continue;
    const s = series[name];
    s.push([m.t, value]);
    while (s.length && s[0][0] < m.t - WINDOW_S) s.shift();
    bb.plotPoints[name] = s.length;
  }
  laps(m);
  replans(m.replan);
  header(m);
}

function secs(value) {
  return typeof value === "number" ? `${value.toFixed(2)} s` : "–";
}

// The replans of a timed plan (telemetry "replan"): how many, what the last took and what
// its event lost, and what every event lost so far.
function replans(r) {
  if (r === undefined) return;  // a message that does not say: the panel keeps the last
  bb.replan = r;
  document.getElementById("replans").hidden = !r;
  if (!r) return;
  document.getElementById("replan-count").textContent =
    `${r.count} asked, ${r.used} driven${r.outstanding ? ", one out" : ""}; ` +
    `time lost ${secs(r.lost_s)}`;
  document.getElementById("replan-last").textContent = r.last_reason
    ? `last: ${r.last_reason}; took ${secs(r.last_took_s)}, lost ${secs(r.last_lost_s)}` +
      (r.last_error ? ` (${r.last_error})` : "")
    : "none yet";
}

function laps(m) {
  if (Array.isArray(m.lap_times_s)) {
    bb.lapTimes = m.lap_times_s.slice();
  } else {
    // A page opened mid-run never saw the start: the lap it joined in is shown as unknown.
    if (lapsSeen === null) lapsSeen = typeof m.laps === "number" ? m.laps : 0;
    const started = prevState !== null && prevState !== "driving" && m.state === "driving";
    if (lapStart === null && started) lapStart = m.t;
    if (typeof m.laps === "number" && m.laps > lapsSeen) {
      bb.lapTimes.push(lapStart === null ? null : m.t - lapStart);
      lapStart = m.t;
      lapsSeen = m.laps;
    }
  }
  prevState = m.state;
  const list = document.getElementById("lap-times");
  if (list.children.length !== bb.lapTimes.length) {
    list.replaceChildren(...bb.lapTimes.map((s) => {
      const item = document.createElement("li");
      item.textContent = s === null ? "– (joined during the lap)" : `${s.toFixed(2)} s`;
      return item;
    }));
  }
}

function header(m) {
  const state = document.getElementById("state");
  state.textContent = m.state;
  state.className = `badge state ${m.state}`;
  const total = share && share.scenario ? share.scenario.laps : null;
  const lap = typeof m.laps === "number" ? m.laps + 1 : "?";
  const parts = [
    total ? `lap ${Math.min(lap, total)}/${total}` : null,
    typeof m.gates_passed === "number" ? `gates ${m.gates_passed}` : null,
    m.waypoints ? `waypoint ${m.waypoint}/${m.waypoints}` : null,
    `t ${m.t.toFixed(1)} s`,
  ];
  document.getElementById("progress").textContent = parts.filter(Boolean).join(" · ");
  document.getElementById("rate").textContent = `${bb.rateHz.toFixed(0)} Hz`;
  for (const name of Object.keys(series)) {
    const value = m[name];
    document.getElementById(`now-${name}`).textContent =
      typeof value === "number" ? value.toFixed(3) : "–";
  }
}

function onLog(line) {
  const list = document.getElementById("log-lines");
  const item = document.createElement("li");
  item.className = `l${line.level}`;
  item.textContent = `[${line.name}] ${line.message}`;
  list.append(item);
  while (list.children.length > 100) list.firstChild.remove();
  list.scrollTop = list.scrollHeight;
}

// ---------- the top-down view ----------
const arena = document.getElementById("arena");
const ctx = arena.getContext("2d");
let view = { scale: 100, x0: 0, y0: 0 };

function fit() {
  if (!share || !share.scenario) return;
  const a = share.scenario.arena;
  const margin = 0.15;
  const w = a.xmax - a.xmin + 2 * margin, h = a.ymax - a.ymin + 2 * margin;
  view.scale = Math.min(arena.width / w, arena.height / h);
  view.x0 = a.xmin - margin;
  view.y0 = a.ymax + margin;
}

function px(x, y) {
  return [(x - view.x0) * view.scale, (view.y0 - y) * view.scale];
}

function speedColor(f) {
  f = Math.max(0, Math.min(1, f));
  for (let i = 1; i < SPEED_STOPS.length; i++) {
    const [f0, c0] = SPEED_STOPS[i - 1], [f1, c1] = SPEED_STOPS[i];
    if (f <= f1) {
      const u = (f - f0) / (f1 - f0);
      return `rgb(${c0.map((c, k) => Math.round(c + u * (c1[k] - c))).join(",")})`;
    }
  }
  return "rgb(255,51,38)";
}

function polyline(points, close) {
  ctx.beginPath();
  points.forEach(([x, y], i) => {
    const [u, v] = px(x, y);
    if (i === 0) ctx.moveTo(u, v); else ctx.lineTo(u, v);
  });
  if (close) ctx.closePath();
}

function drawScenario(s) {
  const a = s.arena;
  ctx.strokeStyle = "#8c8c99"; ctx.lineWidth = 2;
  polyline([[a.xmin, a.ymin], [a.xmax, a.ymin], [a.xmax, a.ymax], [a.xmin, a.ymax]], true);
  ctx.stroke();
  ctx.fillStyle = "#99663f"; ctx.strokeStyle = "#99663f";
  for (const ob of s.obstacles || []) {
    if (ob.circle) {
      const [u, v] = px(...ob.circle.center);
      ctx.beginPath(); ctx.arc(u, v, ob.circle.radius * view.scale, 0, 2 * Math.PI); ctx.fill();
    } else if (ob.polygon) {
      polyline(ob.polygon, true); ctx.fill();
    }
  }
  const gates = s.gates || [];
  const open = latest && typeof latest.gates_passed === "number" && gates.length
    ? latest.gates_passed % gates.length : 0;
  gates.forEach((g, i) => {
    ctx.strokeStyle = i < open ? "#33bf4d" : "#e53333";
    ctx.lineWidth = i === open ? 5 : 3;
    polyline([g.left, g.right]); ctx.stroke();
    ctx.fillStyle = "#d0d4dc";
    for (const post of [g.left, g.right]) {
      const [u, v] = px(...post);
      ctx.beginPath(); ctx.arc(u, v, Math.max(3, g.post_radius * view.scale), 0, 2 * Math.PI);
      ctx.fill();
    }
    const [cu, cv] = px(...g.center);
    const [nu, nv] = [g.normal[0], -g.normal[1]];
    ctx.strokeStyle = "#d0d4dc"; ctx.lineWidth = 1.5;
    ctx.beginPath(); ctx.moveTo(cu - nu * 12, cv - nv * 12); ctx.lineTo(cu + nu * 18, cv + nv * 18);
    ctx.stroke();
    ctx.font = "13px system-ui"; ctx.fillText(`${i + 1} ${g.name}`, cu + 8, cv - 8);
  });
}

function drawHeld() {
  // What the console's arena changes put down: a dashed outline until it lands, and its id.
  ctx.font = "12px system-ui";
  for (const ob of arenaDown()) {
    if (!ob.circle) continue;
    const [u, v] = px(...ob.circle.center);
    if (!landed(ob)) {
      ctx.strokeStyle = "#99663f"; ctx.lineWidth = 2; ctx.setLineDash([5, 4]);
      ctx.beginPath(); ctx.arc(u, v, ob.circle.radius * view.scale, 0, 2 * Math.PI); ctx.stroke();
      ctx.setLineDash([]);
    }
    ctx.fillStyle = "#d0d4dc"; ctx.fillText(ob.id, u + ob.circle.radius * view.scale + 3, v);
  }
}

function drawPlan(plan) {
  const t = plan.trajectory;
  if (t && Array.isArray(t.columns) && Array.isArray(t.samples) && t.samples.length > 1) {
    const [ix, iy, iv] = ["x", "y", "v"].map((c) => t.columns.indexOf(c));
    const top = Math.max(...t.samples.map((r) => Math.abs(r[iv]))) || 1;
    ctx.lineWidth = 3;
    for (let k = 1; k < t.samples.length; k++) {
      const p = t.samples[k - 1], q = t.samples[k];
      ctx.strokeStyle = speedColor(Math.abs(q[iv]) / top);
      polyline([[p[ix], p[iy]], [q[ix], q[iy]]]); ctx.stroke();
    }
    return;
  }
  const points = (plan.waypoints || []).map((w) => [w.x, w.y]);
  ctx.strokeStyle = "rgba(51,128,255,0.8)"; ctx.lineWidth = 2;
  polyline(points); ctx.stroke();
}

function drawRobot(pose, radius, style) {
  const [u, v] = px(pose.x, pose.y);
  const r = Math.max(4, radius * view.scale);
  ctx.beginPath(); ctx.arc(u, v, r, 0, 2 * Math.PI);
  if (style.fill) { ctx.fillStyle = style.fill; ctx.fill(); }
  ctx.strokeStyle = style.stroke; ctx.lineWidth = 2; ctx.setLineDash(style.dash || []);
  ctx.stroke(); ctx.setLineDash([]);
  ctx.beginPath(); ctx.moveTo(u, v);
  ctx.lineTo(u + Math.cos(pose.theta) * r * 1.6, v - Math.sin(pose.theta) * r * 1.6);
  ctx.stroke();
  return [u, v];
}

function drawView() {
  ctx.clearRect(0, 0, arena.width, arena.height);
  if (!share) {
    ctx.fillStyle = "#8b93a1"; ctx.font = "16px system-ui";
    ctx.fillText("waiting for the controller's plan (NS/robot/plan)…", 20, 30);
    return;
  }
  drawScenario(share.scenario);
  drawHeld();
  if (share.plan) drawPlan(share.plan);
  ctx.strokeStyle = "rgba(255,154,26,0.5)"; ctx.lineWidth = 1.5;
  if (trail.length > 1) { polyline(trail); ctx.stroke(); }
  if (!latest) return;
  const radius = share.scenario.robot.radius || 0.12;
  if (latest.pose_odom && Number.isFinite(latest.pose_odom.x)) {
    drawRobot(latest.pose_odom, radius, { stroke: "#4aa3ff", dash: [4, 3] });
  }
  if (latest.pose_true) {
    bb.robotPx = drawRobot(latest.pose_true, radius,
      { stroke: "#ff9a1a", fill: "rgba(255,154,26,0.45)" });
  } else {
    bb.robotPx = px(latest.pose_odom.x, latest.pose_odom.y);
  }
}

// ---------- the plots ----------
function drawPlot(name) {
  const canvas = document.getElementById(`plot-${name}`);
  const g = canvas.getContext("2d");
  const w = canvas.width, h = canvas.height;
  g.clearRect(0, 0, w, h);
  const s = series[name];
  const tEnd = latest ? latest.t : WINDOW_S;
  let top = 1e-3;
  for (const [, y] of s) top = Math.max(top, Math.abs(y));
  top *= 1.15;
  g.strokeStyle = "#333a46"; g.lineWidth = 1;
  g.beginPath(); g.moveTo(0, h / 2); g.lineTo(w, h / 2); g.stroke();
  g.fillStyle = "#8b93a1"; g.font = "11px system-ui";
  g.fillText(`±${top.toPrecision(2)}`, 4, 12);
  g.fillText(`last ${WINDOW_S} s`, w - 60, h - 4);
  if (s.length < 2) return;
  g.strokeStyle = "#7fd1ff"; g.lineWidth = 1.5;
  g.beginPath();
  s.forEach(([t, y], i) => {
    const u = w - ((tEnd - t) / WINDOW_S) * w;
    const v = h / 2 - (y / top) * (h / 2);
    if (i === 0) g.moveTo(u, v); else g.lineTo(u, v);
  });
  g.stroke();
}

function frame() {
  drawView();
  for (const name of Object.keys(series)) drawPlot(name);
  requestAnimationFrame(frame);
}

// ---------- commands ----------
document.getElementById("estop").addEventListener("click", async () => {
  const button = document.getElementById("estop");
  const result = await post("/api/estop", {});
  bb.estopSent = result.ok;
  button.classList.toggle("sent", bb.estopSent);
  button.textContent = bb.estopSent ? "E-STOP SENT" : "E-STOP NOT DELIVERED";
  button.title = bb.estopSent ? "a controller received it" : result.error;
});

document.getElementById("resume").addEventListener("click", async () => {
  const result = await post("/api/resume", {});
  bb.resumeSent = result.ok;
  document.getElementById("drive-state").textContent =
    result.ok ? "resume sent: the robot drives the plan on" : `resume ${result.error}`;
});

const held = new Set();
let driveTimer = null;

function setPoint() {
  let linear = 0, angular = 0;
  for (const key of held) {
    linear += KEYS[key][0] * DRIVE.linear;
    angular += KEYS[key][1] * DRIVE.angular;
  }
  return { linear, angular };
}

async function sendSetPoint() {
  const command = setPoint();
  bb.lastCmd = command;
  bb.cmdSent += 1;
  const text = `cmd_vel ${command.linear.toFixed(2)} m/s, ${command.angular.toFixed(2)} rad/s`;
  const result = await post("/api/cmd_vel", command);
  if (result.ok) bb.cmdDelivered += 1; else bb.cmdUndelivered += 1;
  const line = document.getElementById("drive-state");
  line.textContent = result.ok ? `${text}: delivered` : `${text}: ${result.error}`;
  line.className = result.ok ? "" : "bad";
}

function keyName(e) {
  return e.key.length === 1 ? e.key.toLowerCase() : e.key;
}

window.addEventListener("keydown", (e) => {
  const key = keyName(e);
  if (!bb.drive || !(key in KEYS)) return;  // driving is off: no key sends anything
  e.preventDefault();
  if (held.has(key)) return;
  held.add(key);
  sendSetPoint();
  if (driveTimer === null) driveTimer = setInterval(sendSetPoint, DRIVE_PERIOD_MS);
});

function release(key) {
  held.delete(key);
  if (held.size === 0 && driveTimer !== null) {
    clearInterval(driveTimer);
    driveTimer = null;
    sendSetPoint();  // zero on release
  }
}

window.addEventListener("keyup", (e) => {
  const key = keyName(e);
  if (key in KEYS) { e.preventDefault(); release(key); }
});
window.addEventListener("blur", () => { for (const key of [...held]) release(key); });

connect();
requestAnimationFrame(frame);
