// swarm-view page: draws what the viewer sends over /ws and sends back key presses and
// world (or playback) controls.  Plain DOM and SVG, no build step.
//
// Messages from the viewer (JSON):
//   hello  {mode: "live"|"replay", world, admin, t0?, t1?, file?}
//   state  {t, arena, cube_size, cubes, robots: [{id, hue, body, process, lcd, behavior,
//           cluster, frame_t, detections}], metrics, events, world_up, clock, rejected, replay?}
//   series {points: [[t, largest_fraction, clusters], ...]}
//   camera {id, t, shape, png, detections}
//   reply  {op, ok, message}
// Messages to the viewer: {op: "key", id, key} | {op: "pause"|"resume"} |
//   {op: "speed", speed} | {op: "seek", t}
"use strict";

const SVG = "http://www.w3.org/2000/svg";
const MARGIN = 0.06; // metres around the arena
const CAMERA_SCALE = 3;
const BEHAVIOUR_COLOURS = {
  Explorer: "#4c9be8",
  Pusher: "#f0a030",
  Avoider: "#b070e0",
  Wanderer: "#40c080",
};
const IDLE_COLOUR = "#9a9a9a";
const $ = (id) => document.getElementById(id);

const viewer = {
  hello: null,
  state: null,
  ws: null,
  cards: new Map(),
  bodies: new Map(),
  points: new Map(),
  cubes: [],
  arenaKey: "",
  seeking: false,
};
window.viewer = viewer; // for tests and for poking around in the console

function el(tag, attrs = {}, parent = null) {
  const node = document.createElementNS(SVG, tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (parent) parent.appendChild(node);
  return node;
}

function html(tag, attrs = {}, parent = null, text = "") {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) node.setAttribute(k, v);
  if (text) node.textContent = text;
  if (parent) parent.appendChild(node);
  return node;
}

function hueColour(hue, sat = 70, light = 55) {
  return `hsl(${hue}, ${sat}%, ${light}%)`;
}

function behaviourColour(name) {
  return BEHAVIOUR_COLOURS[name] || IDLE_COLOUR;
}

// connection --------------------------------------------------------------------------------
function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(`${proto}//${location.host}/ws`);
  viewer.ws = ws;
  ws.onmessage = (ev) => {
    let msg;
    try {
      msg = JSON.parse(ev.data);
    } catch (e) {
      return;
    }
    if (msg.type === "hello") onHello(msg);
    else if (msg.type === "state") onState(msg);
    else if (msg.type === "series") drawChart(msg.points);
    else if (msg.type === "camera") onCamera(msg);
    else if (msg.type === "reply") showMessage(msg);
  };
  ws.onopen = () => banner(null);
  ws.onclose = () => {
    banner("Lost the connection to swarm-view; reconnecting…");
    setTimeout(connect, 1000);
  };
}

function send(msg) {
  if (viewer.ws && viewer.ws.readyState === WebSocket.OPEN) viewer.ws.send(JSON.stringify(msg));
}

function banner(text) {
  const b = $("banner");
  b.hidden = !text;
  b.textContent = text || "";
}

let messageTimer = null;
function showMessage(msg) {
  const m = $("message");
  m.textContent = (msg.ok ? "" : "refused: ") + msg.message;
  m.style.color = msg.ok ? "#a0d8a0" : "#f0a070";
  clearTimeout(messageTimer);
  messageTimer = setTimeout(() => (m.textContent = ""), 5000);
}

// header and controls -------------------------------------------------------------------------
function onHello(msg) {
  viewer.hello = msg;
  const replay = msg.mode === "replay";
  const mode = $("mode");
  mode.textContent = msg.mode;
  mode.className = `badge ${msg.mode}`;
  $("world").textContent = replay ? `${msg.file} (world ${msg.world})` : `world ${msg.world}`;
  $("replay-controls").hidden = !replay;
  $("pause").textContent = replay ? "Pause" : "Pause world";
  $("resume").textContent = replay ? "Play" : "Resume world";
  const canAdmin = replay || msg.admin;
  for (const id of ["pause", "resume", "speed", "set-speed"]) $(id).disabled = !canAdmin;
  if (!canAdmin) $("world-controls").title = "this viewer is read-only (--read-only)";
  if (replay) {
    const seek = $("seek");
    seek.min = msg.t0;
    seek.max = msg.t1;
    seek.step = Math.max(0.01, (msg.t1 - msg.t0) / 1000);
  }
  $("footer").textContent = replay
    ? "Replay of a recording: keys do nothing; cameras are not recorded."
    : "Live: KEY1 starts a robot, KEY2 switches its LCD page, KEY4 stops it.";
}

function setupControls() {
  $("pause").onclick = () => send({ op: "pause" });
  $("resume").onclick = () => send({ op: "resume" });
  $("set-speed").onclick = () => {
    const v = parseFloat($("speed").value);
    if (Number.isFinite(v)) send({ op: "speed", speed: v });
  };
  const seek = $("seek");
  seek.oninput = () => {
    viewer.seeking = true;
    send({ op: "seek", t: parseFloat(seek.value) });
  };
  seek.onchange = () => (viewer.seeking = false);
  const legend = $("legend");
  for (const [name, colour] of [...Object.entries(BEHAVIOUR_COLOURS), ["none", IDLE_COLOUR]]) {
    const item = html("span", {}, legend);
    html("i", { style: `background:${colour}` }, item);
    item.appendChild(document.createTextNode(name));
  }
}

function fmt(x, digits = 1) {
  return x === null || x === undefined ? "–" : Number(x).toFixed(digits);
}

function drawHeader(s) {
  const c = s.clock || {};
  $("clock").textContent = `t = ${fmt(s.t)} s` + (c.paused ? " (paused)" : "");
  if (s.replay) {
    $("speed-readout").textContent = `replay rate x${c.speed}`;
    $("replay-t").textContent = `${fmt(s.replay.t)} / ${fmt(s.replay.t1)} s`;
    if (!viewer.seeking) $("seek").value = s.replay.t;
    $("resume").textContent = s.replay.playing ? "Playing" : "Play";
  } else {
    const measured = c.measured_speed === null || c.measured_speed === undefined
      ? "" : `, measured x${fmt(c.measured_speed, 2)}`;
    const lockstep = c.mode === "lockstep" ? " (lockstep: speed sets the empty-world pace)" : "";
    $("speed-readout").textContent = c.mode
      ? `${c.mode} x${fmt(c.speed, 2)}${measured}${lockstep}` : "";
  }
  if (s.world_up === false) {
    banner(`World unreachable: no world "${viewer.hello ? viewer.hello.world : ""}" answers ` +
      "on the network. Showing the last state; waiting for it to come back…");
  } else if (viewer.ws && viewer.ws.readyState === WebSocket.OPEN) {
    banner(null);
  }
}

// arena -----------------------------------------------------------------------------------------
function setupArena(s) {
  const key = JSON.stringify(s.arena) + s.cube_size;
  if (key === viewer.arenaKey) return;
  viewer.arenaKey = key;
  const svg = $("arena");
  svg.innerHTML = "";
  const { width: w, height: h } = s.arena;
  svg.setAttribute("viewBox", `${-MARGIN} ${-MARGIN} ${w + 2 * MARGIN} ${h + 2 * MARGIN}`);
  el("rect", { x: 0, y: 0, width: w, height: h, fill: "#96968c" }, svg);
  el("rect", { x: 0, y: 0, width: w, height: h, fill: "none", stroke: "#ebebeb", "stroke-width": 0.02, class: "wall" }, svg);
  for (const wall of s.arena.walls) {
    el("line", {
      x1: wall.x1, y1: h - wall.y1, x2: wall.x2, y2: h - wall.y2,
      stroke: "#ebebeb", "stroke-width": Math.max(0.01, wall.thickness), class: "wall",
    }, svg);
  }
  viewer.layers = {
    cubes: el("g", { id: "cubes" }, svg),
    links: el("g", { id: "links" }, svg),
    points: el("g", { id: "cluster-points" }, svg),
    robots: el("g", { id: "robot-bodies" }, svg),
  };
  viewer.cubes = [];
  viewer.bodies.clear();
  viewer.points.clear();
}

function drawArena(s) {
  if (!s.arena) return;
  setupArena(s);
  const h = s.arena.height;
  const size = s.cube_size;
  const layers = viewer.layers;
  while (viewer.cubes.length < s.cubes.length) {
    viewer.cubes.push(el("rect", {
      class: "cube", x: -size / 2, y: -size / 2, width: size, height: size, fill: "#c81e1e",
    }, layers.cubes));
  }
  while (viewer.cubes.length > s.cubes.length) viewer.cubes.pop().remove();
  s.cubes.forEach(([x, y, th], i) => {
    viewer.cubes[i].setAttribute("transform", `translate(${x} ${h - y}) rotate(${(-th * 180) / Math.PI})`);
  });
  const seen = new Set();
  for (const r of s.robots) {
    if (!r.body) continue;
    seen.add(r.id);
    drawBody(r, h);
  }
  for (const [id, g] of viewer.bodies) {
    if (!seen.has(id)) {
      g.remove();
      viewer.bodies.delete(id);
    }
  }
  const pointed = new Set();
  for (const r of s.robots) {
    if (!r.body || !r.cluster || r.body.status !== "alive") continue;
    pointed.add(r.id);
    drawClusterPoint(r, h);
  }
  for (const [id, p] of viewer.points) {
    if (!pointed.has(id)) {
      p.g.remove();
      p.link.remove();
      viewer.points.delete(id);
    }
  }
}

function drawBody(r, h) {
  let g = viewer.bodies.get(r.id);
  const radius = r.body.radius;
  if (!g) {
    g = el("g", { class: "robot-body", "data-id": r.id }, viewer.layers.robots);
    el("circle", { class: "disc", r: radius, "stroke-width": 0.012 }, g);
    el("line", { class: "heading", x1: 0, y1: 0, x2: radius, y2: 0, stroke: "#141414", "stroke-width": 0.012 }, g);
    const cross = el("g", { class: "dead-mark", stroke: "#000", "stroke-width": 0.014 }, g);
    el("line", { x1: -radius * 0.6, y1: -radius * 0.6, x2: radius * 0.6, y2: radius * 0.6 }, cross);
    el("line", { x1: -radius * 0.6, y1: radius * 0.6, x2: radius * 0.6, y2: -radius * 0.6 }, cross);
    const label = el("text", { class: "label", "font-size": 0.06, fill: "#fff", "text-anchor": "middle" }, viewer.layers.robots);
    label.textContent = r.id;
    g.label = label;
    viewer.bodies.set(r.id, g);
  }
  const [x, y, th] = r.body.pose;
  const alive = r.body.status === "alive";
  g.setAttribute("transform", `translate(${x} ${h - y}) rotate(${(-th * 180) / Math.PI})`);
  g.setAttribute("data-x", x.toFixed(4));
  g.setAttribute("data-y", y.toFixed(4));
  g.setAttribute("data-status", r.body.status);
  g.setAttribute("data-behavior", r.behavior || "");
  const disc = g.querySelector(".disc");
  disc.setAttribute("fill", alive ? behaviourColour(r.behavior) : "#5a5a5a");
  disc.setAttribute("stroke", alive ? hueColour(r.hue) : "#222");
  g.querySelector(".dead-mark").style.display = alive ? "none" : "";
  g.label.setAttribute("x", x + radius * 0.9);
  g.label.setAttribute("y", h - y - radius * 0.9);
  g.label.textContent = alive ? `${r.id}` : `${r.id} †`;
}

function drawClusterPoint(r, h) {
  let p = viewer.points.get(r.id);
  if (!p) {
    const link = el("line", { class: "cluster-link", "stroke-width": 0.006, "stroke-dasharray": "0.02 0.015", opacity: 0.8 }, viewer.layers.links);
    const g = el("g", { class: "cluster-point", "data-id": r.id, "stroke-width": 0.012 }, viewer.layers.points);
    el("line", { x1: -0.03, y1: -0.03, x2: 0.03, y2: 0.03 }, g);
    el("line", { x1: -0.03, y1: 0.03, x2: 0.03, y2: -0.03 }, g);
    el("circle", { r: 0.035, fill: "none" }, g);
    p = { g, link };
    viewer.points.set(r.id, p);
  }
  const [cx, cy] = r.cluster;
  const colour = hueColour(r.hue, 80, 65);
  p.g.setAttribute("transform", `translate(${cx} ${h - cy})`);
  p.g.setAttribute("stroke", colour);
  p.g.setAttribute("data-x", cx);
  p.g.setAttribute("data-y", cy);
  const [x, y] = r.body.pose;
  for (const [k, v] of Object.entries({ x1: x, y1: h - y, x2: cx, y2: h - cy, stroke: colour })) {
    p.link.setAttribute(k, v);
  }
}

// robot cards -------------------------------------------------------------------------------
function card(r) {
  let c = viewer.cards.get(r.id);
  if (c) return c;
  const root = html("div", { class: "robot", "data-id": r.id });
  const head = html("h3", {}, root);
  html("span", { class: "name" }, head, `Robot ${r.id}`);
  const beh = html("span", { class: "beh" }, head);
  const life = html("span", { class: "life" }, head);
  const canvas = html("canvas", { class: "camera", width: 80 * CAMERA_SCALE, height: 60 * CAMERA_SCALE }, root);
  const caption = html("div", { class: "caption" }, root, viewer.hello && viewer.hello.mode === "replay"
    ? "no camera in replays" : "camera: waiting for a frame");
  const lcd = html("pre", { class: "lcd" }, root);
  const keys = html("div", { class: "keys" }, root);
  for (const k of [1, 2, 3, 4]) {
    const b = html("button", { type: "button", "data-key": k, title: `press KEY${k} of robot ${r.id}` }, keys, `KEY${k}`);
    b.onclick = () => send({ op: "key", id: r.id, key: k });
    if (viewer.hello && viewer.hello.mode === "replay") b.disabled = true;
  }
  c = { root, beh, life, canvas, caption, lcd };
  viewer.cards.set(r.id, c);
  const list = $("robots");
  const after = [...list.children].find((n) => Number(n.dataset.id) > r.id);
  list.insertBefore(root, after || null);
  return c;
}

function drawCards(s) {
  const seen = new Set();
  for (const r of s.robots) {
    seen.add(r.id);
    const c = card(r);
    const alive = r.body && r.body.status === "alive";
    c.root.classList.toggle("dead", !!r.body && !alive);
    c.root.style.borderTopColor = hueColour(r.hue);
    c.beh.textContent = r.behavior || "";
    c.beh.style.color = behaviourColour(r.behavior);
    const life = !r.body ? "no body" : alive ? (r.body.stalled ? "stalled" : "alive") : "dead";
    c.life.textContent = r.process === false ? `${life}, process gone` : life;
    const text = (r.lcd || ["(no LCD yet)"]).join("\n");
    if (c.lcd.textContent !== text) c.lcd.textContent = text;
  }
  for (const [id, c] of viewer.cards) {
    if (!seen.has(id)) {
      c.root.remove();
      viewer.cards.delete(id);
    }
  }
}

function onCamera(msg) {
  const c = viewer.cards.get(msg.id);
  if (!c) return;
  const img = new Image();
  img.onload = () => {
    const ctx = c.canvas.getContext("2d");
    ctx.imageSmoothingEnabled = false;
    ctx.drawImage(img, 0, 0, c.canvas.width, c.canvas.height);
    const dets = msg.detections;
    ctx.strokeStyle = "#ffe000";
    ctx.lineWidth = 2;
    for (const [row, start, end] of dets || []) {
      const w = (end - start + 1) * CAMERA_SCALE;
      const bottom = (row + 1) * CAMERA_SCALE;
      ctx.strokeRect(start * CAMERA_SCALE, bottom - w, w, w);
      ctx.beginPath();
      ctx.moveTo(start * CAMERA_SCALE, bottom);
      ctx.lineTo((end + 1) * CAMERA_SCALE, bottom);
      ctx.stroke();
    }
    const what = dets === null || dets === undefined ? "SIR did not report on this frame"
      : dets.length ? `SIR: cube at row ${dets[0][0]}` : "SIR: no cube";
    c.caption.textContent = `frame t=${fmt(msg.t, 2)} s · ${what}`;
    c.canvas.dataset.t = msg.t;
  };
  img.src = `data:image/png;base64,${msg.png}`;
}

// metrics ---------------------------------------------------------------------------------------
function drawMetrics(s) {
  const m = s.metrics;
  $("metrics").textContent = m
    ? `largest cluster ${m.largest}/${m.cubes} (${fmt(100 * m.largest_fraction)}%) · ` +
      `${m.clusters} clusters · robots ${m.robots_alive} alive, ${m.robots_inert} dead` +
      (m.single_cluster ? " · ONE CLUSTER" : "") +
      (s.rejected ? ` · ignored input: ${s.rejected}` : "")
    : "no metrics yet";
  const ul = $("events");
  const items = (s.events || []).slice().reverse()
    .map((e) => `t=${fmt(e.t)} ${e.event}${e.id !== undefined ? ` (robot ${e.id})` : ""}`);
  if (ul.dataset.text !== items.join("|")) {
    ul.dataset.text = items.join("|");
    ul.innerHTML = "";
    for (const text of items) html("li", {}, ul, text);
  }
}

function drawChart(points) {
  const svg = $("chart");
  const W = svg.clientWidth || 400;
  const H = svg.clientHeight || 220;
  svg.setAttribute("viewBox", `0 0 ${W} ${H}`);
  svg.innerHTML = "";
  const L = 36, R = 36, T = 14, B = 22;
  el("rect", { x: L, y: T, width: W - L - R, height: H - T - B, fill: "none", stroke: "#555" }, svg);
  const label = (x, y, text, anchor, colour = "#9aa0a6") => {
    const t = el("text", { x, y, "font-size": 10, fill: colour, "text-anchor": anchor }, svg);
    t.textContent = text;
  };
  if (!points || points.length === 0) {
    label(W / 2, H / 2, "no metrics yet", "middle");
    return;
  }
  const t0 = points[0][0];
  const t1 = Math.max(points[points.length - 1][0], t0 + 1e-6);
  const maxClusters = Math.max(1, ...points.map((p) => p[2]));
  const x = (t) => L + ((t - t0) / (t1 - t0)) * (W - L - R);
  const yf = (f) => T + (1 - f) * (H - T - B);
  const yc = (c) => T + (1 - c / maxClusters) * (H - T - B);
  const line = (fn, colour, cls) => el("polyline", {
    points: points.map((p) => `${x(p[0]).toFixed(1)},${fn(p).toFixed(1)}`).join(" "),
    fill: "none", stroke: colour, "stroke-width": 2, class: cls,
  }, svg);
  line((p) => yf(p[1]), "#4c9be8", "series-fraction");
  line((p) => yc(p[2]), "#f0a030", "series-clusters");
  label(L - 4, T + 8, "100%", "end", "#4c9be8");
  label(L - 4, H - B, "0", "end", "#4c9be8");
  label(W - R + 4, T + 8, `${maxClusters}`, "start", "#f0a030");
  label(W - R + 4, H - B, "0", "start", "#f0a030");
  label(L, H - 6, `${fmt(t0)} s`, "start");
  label(W - R, H - 6, `${fmt(t1)} s`, "end");
  label(W / 2 - 8, H - 6, "— largest cluster / cubes", "end", "#4c9be8");
  label(W / 2 + 8, H - 6, "— clusters", "start", "#f0a030");
}

function onState(s) {
  viewer.state = s;
  drawHeader(s);
  drawArena(s);
  drawCards(s);
  drawMetrics(s);
}

setupControls();
connect();
