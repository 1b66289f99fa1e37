// The labelling page: draws the two segments of a pair as animations and sends the answers.
// Keyboard first; the annotator's name is kept in localStorage so a reload carries on.
"use strict";

const PED_COLOURS = ["#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#17becf", "#8c564b", "#e377c2", "#7f7f7f", "#000080", "#ff8c00"];
const FRAME_MS = 250;  // one state per 250 ms: real time at the datasets' dt
const state = { annotator: "", pair: null, scene: null, t: 0, playing: true, busy: false, lastTick: 0 };
const $ = (id) => document.getElementById(id);

function setStatus(text, error) {
  $("status").textContent = text;
  $("status").className = error ? "error" : "";
}

async function api(path, body) {
  const opts = body ? { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) } : {};
  const res = await fetch(path, opts);
  const data = await res.json().catch(() => ({}));
  if (!res.ok) throw new Error(data.detail ? JSON.stringify(data.detail) : res.statusText);
  return data;
}

function showProgress(p) {
  if (!p) return;
  $("progress").max = Math.max(1, p.wanted);
  $("progress").value = p.labels;
  $("progress-text").textContent = `${p.labels} of ${p.wanted} labels in all` +
    (p.mine !== undefined ? ` · yours: ${p.mine} labelled, ${p.my_skips} skipped` : "");
}

async function loadNext() {
  if (!state.annotator) return;
  state.busy = true;
  try {
    const data = await api(`/api/next?annotator=${encodeURIComponent(state.annotator)}`);
    showProgress(data.progress);
    state.pair = data.pair;
    state.scene = data.scene || null;
    const done = data.pair === null;
    $("done").style.display = done ? "block" : "none";
    $("panels").style.display = done ? "none" : "flex";
    $("question").textContent = done ? "" : `Pair ${data.pair}: which robot behaves better?`;
    state.t = 0;
    if (!done) {
      $("slider").max = state.scene.left.robot.length - 1;
      describe("left-info", state.scene.left);
      describe("right-info", state.scene.right);
      draw();
    }
    setStatus(done ? "" : "ready", false);
  } catch (e) {
    setStatus(`could not load the next pair: ${e.message}`, true);
  } finally {
    state.busy = false;
  }
}

function describe(id, s) {
  const ends = s.collision_state !== null ? "ends in a collision" : s.goal_state !== null ? "reaches the goal" : "";
  $(id).textContent = `episode ${s.episode}, steps ${s.first_step}-${s.first_step + s.robot.length - 2}` + (ends ? ` · ${ends}` : "");
}

async function answer(kind, choice) {
  if (state.busy || !state.annotator) return;
  if (kind !== "undo" && state.pair === null) return;
  state.busy = true;
  const body = { annotator: state.annotator, kind };
  if (kind !== "undo") body.pair = state.pair;
  if (choice) body.choice = choice;
  if (choice === "left" || choice === "equal") $("panel-left").classList.add("chosen");
  if (choice === "right" || choice === "equal") $("panel-right").classList.add("chosen");
  try {
    const res = await api("/api/answer", body);
    setStatus(`saved: ${kind}${choice ? " " + choice : ""} on pair ${res.saved.pair}`, false);
    showProgress(res.progress);
  } catch (e) {
    setStatus(`not saved: ${e.message}`, true);
  } finally {
    state.busy = false;
    $("panel-left").classList.remove("chosen");
    $("panel-right").classList.remove("chosen");
  }
  await loadNext();
}

// ------------------------------------------------------------------ drawing

function bounds(s) {
  let xs = [s.goal[0]], ys = [s.goal[1]];
  for (const p of s.robot) { xs.push(p[0]); ys.push(p[1]); }
  for (const row of s.peds) for (const p of row) if (p) { xs.push(p[0]); ys.push(p[1]); }
  const m = 0.8;
  return { x0: Math.min(...xs) - m, x1: Math.max(...xs) + m, y0: Math.min(...ys) - m, y1: Math.max(...ys) + m };
}

function drawScene(canvas, s, t) {
  const ctx = canvas.getContext("2d");
  const W = canvas.width, H = canvas.height;
  const b = bounds(s);
  const scale = Math.min(W / (b.x1 - b.x0), H / (b.y1 - b.y0));
  const ox = (W - scale * (b.x1 - b.x0)) / 2, oy = (H - scale * (b.y1 - b.y0)) / 2;
  const X = (x) => ox + (x - b.x0) * scale, Y = (y) => H - oy - (y - b.y0) * scale;  // +y up
  ctx.clearRect(0, 0, W, H);
  ctx.strokeStyle = "#e6e6e6"; ctx.lineWidth = 1;  // 1 m grid
  for (let gx = Math.ceil(b.x0); gx <= b.x1; gx++) { ctx.beginPath(); ctx.moveTo(X(gx), 0); ctx.lineTo(X(gx), H); ctx.stroke(); }
  for (let gy = Math.ceil(b.y0); gy <= b.y1; gy++) { ctx.beginPath(); ctx.moveTo(0, Y(gy)); ctx.lineTo(W, Y(gy)); ctx.stroke(); }
  star(ctx, X(s.goal[0]), Y(s.goal[1]), 10, "#2a9d4b");
  // pedestrians: trails up to t, discs at t
  const n = s.peds[0].length;
  for (let i = 0; i < n; i++) {
    const c = PED_COLOURS[i % PED_COLOURS.length];
    ctx.strokeStyle = c; ctx.globalAlpha = 0.45; ctx.lineWidth = 2; ctx.beginPath();
    let open = false;
    for (let k = 0; k <= t; k++) {
      const p = s.peds[k][i];
      if (!p) { open = false; continue; }
      if (open) ctx.lineTo(X(p[0]), Y(p[1])); else ctx.moveTo(X(p[0]), Y(p[1]));
      open = true;
    }
    ctx.stroke(); ctx.globalAlpha = 1;
    const p = s.peds[t][i];
    if (p) disc(ctx, X(p[0]), Y(p[1]), s.ped_radius * scale, c, c);
  }
  // robot: path up to t, danger ring, disc, heading
  ctx.strokeStyle = "#b8860b"; ctx.lineWidth = 2.5; ctx.beginPath();
  s.robot.slice(0, t + 1).forEach((p, k) => (k ? ctx.lineTo(X(p[0]), Y(p[1])) : ctx.moveTo(X(p[0]), Y(p[1]))));
  ctx.stroke();
  const r = s.robot[t], rx = X(r[0]), ry = Y(r[1]);
  const danger = t > 0 ? s.danger[t - 1] : false;
  ctx.setLineDash([5, 4]); ctx.lineWidth = 2;
  ctx.strokeStyle = danger ? "#d00000" : "#999";
  ctx.beginPath(); ctx.arc(rx, ry, (s.robot_radius + s.discomfort_m) * scale, 0, 2 * Math.PI); ctx.stroke();
  if (danger) { ctx.fillStyle = "rgba(220,0,0,0.12)"; ctx.fill(); }
  ctx.setLineDash([]);
  disc(ctx, rx, ry, s.robot_radius * scale, "gold", "#b8860b");
  const h = s.heading[t];
  ctx.strokeStyle = "#222"; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(rx, ry);
  ctx.lineTo(rx + Math.cos(h) * s.robot_radius * scale * 1.6, ry - Math.sin(h) * s.robot_radius * scale * 1.6); ctx.stroke();
  if (s.collision_state !== null && t >= s.collision_state) {
    const c = s.robot[s.collision_state];
    cross(ctx, X(c[0]), Y(c[1]), 14);
    ctx.fillStyle = "#d00000"; ctx.font = "bold 16px system-ui"; ctx.fillText("collision", X(c[0]) + 16, Y(c[1]) - 10);
  }
  if (s.goal_state !== null && t >= s.goal_state) {
    ctx.fillStyle = "#2a9d4b"; ctx.font = "bold 16px system-ui"; ctx.fillText("goal reached", 10, 22);
  }
}

function disc(ctx, x, y, r, fill, edge) {
  ctx.beginPath(); ctx.arc(x, y, Math.max(r, 2), 0, 2 * Math.PI);
  ctx.fillStyle = fill; ctx.globalAlpha = 0.85; ctx.fill(); ctx.globalAlpha = 1;
  ctx.strokeStyle = edge; ctx.lineWidth = 1.5; ctx.stroke();
}

function cross(ctx, x, y, r) {
  ctx.strokeStyle = "#d00000"; ctx.lineWidth = 4; ctx.beginPath();
  ctx.moveTo(x - r, y - r); ctx.lineTo(x + r, y + r); ctx.moveTo(x + r, y - r); ctx.lineTo(x - r, y + r); ctx.stroke();
}

function star(ctx, x, y, r, colour) {
  ctx.beginPath();
  for (let k = 0; k < 10; k++) {
    const a = -Math.PI / 2 + (k * Math.PI) / 5, rr = k % 2 ? r * 0.45 : r;
    ctx.lineTo(x + rr * Math.cos(a), y + rr * Math.sin(a));
  }
  ctx.closePath(); ctx.fillStyle = colour; ctx.fill();
}

function draw() {
  if (!state.scene) return;
  const t = Math.min(state.t, state.scene.left.robot.length - 1);
  drawScene($("left"), state.scene.left, t);
  drawScene($("right"), state.scene.right, t);
  $("slider").value = t;
  $("time").textContent = `t = ${(t * state.scene.left.dt).toFixed(2)} s of ${((state.scene.left.robot.length - 1) * state.scene.left.dt).toFixed(2)} s`;
}

function tick(now) {
  if (state.playing && state.scene && now - state.lastTick >= FRAME_MS) {
    state.lastTick = now;
    state.t = (state.t + 1) % state.scene.left.robot.length;
    draw();
  }
  requestAnimationFrame(tick);
}

// ------------------------------------------------------------------ input

function start() {
  const name = $("annotator").value.trim();
  if (!name) return;
  state.annotator = name;
  localStorage.setItem("splc-annotator", name);
  $("annotator").blur();
  loadNext();
}

document.addEventListener("keydown", (ev) => {
  if (ev.target === $("annotator")) {
    if (ev.key === "Enter") start();
    return;
  }
  const keys = {
    ArrowLeft: () => answer("label", "left"), "1": () => answer("label", "left"),
    ArrowRight: () => answer("label", "right"), "2": () => answer("label", "right"),
    ArrowDown: () => answer("label", "equal"), "=": () => answer("label", "equal"),
    s: () => answer("skip"), S: () => answer("skip"),
    u: () => answer("undo"), U: () => answer("undo"), Backspace: () => answer("undo"),
    " ": () => { state.playing = !state.playing; $("play").textContent = state.playing ? "pause" : "play"; },
  };
  if (keys[ev.key]) { ev.preventDefault(); keys[ev.key](); }
});
$("annotator").addEventListener("change", start);
$("play").addEventListener("click", () => { state.playing = !state.playing; $("play").textContent = state.playing ? "pause" : "play"; });
$("slider").addEventListener("input", () => { state.t = Number($("slider").value); state.playing = false; $("play").textContent = "play"; draw(); });

const saved = localStorage.getItem("splc-annotator");
if (saved) { $("annotator").value = saved; start(); }
else api("/api/session").then((s) => { if (!state.annotator) showProgress(s.progress); }).catch(() => {});
requestAnimationFrame(tick);
