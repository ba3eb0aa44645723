// fantrack review: the page. Frames come from /api/frame/<i>.jpg, the tracks
// and state from /api/tracks and /api/state; every change is a POST that names
// the version it was made on, so a change from a stale tab is refused (409)
// and the page reloads instead of overwriting.
"use strict";

const token = document.body.dataset.token;
const $ = (id) => document.getElementById(id);
const STATUS = { MANUAL: 0, TRACKED: 1, CORRECTED: 2, PREDICTED: 3, LOST: 4, OUT_OF_FRAME: 5,
                 RECOVERED: 6, NO_FRAME: 7 };
const TRAIL = 15;            // frames of trail drawn behind each point
const HIT_PX = 12;           // a press this near a point (screen px) grabs it
const CACHE = 64;            // frames kept as images

let st = null;               // /api/state
let tracks = [];             // /api/tracks points
let frame = 0;
let selected = 0;
let placed = [];             // place mode: [{name, x, y, frame}]: frame 0's start, later ones keyframes
const view = { scale: 1, ox: 0, oy: 0, fitted: false };
const images = new Map();    // frame index -> Image
let drag = null;             // {kind: 'point'|'pan'|'placed', ...}
let polling = null;

// ------------------------------------------------------------------ server
async function api(path, body) {
  const init = { headers: { "X-Fantrack-Token": token } };
  if (body !== undefined) {
    init.method = "POST";
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const reply = await fetch(path, init);
  const data = await reply.json();
  if (!reply.ok) {
    const err = new Error(data.error || reply.statusText);
    err.status = reply.status;
    throw err;
  }
  return data;
}

async function reload() {
  const [state, t] = await Promise.all([api("/api/state"), api("/api/tracks")]);
  if (t.version !== state.version) return reload();     // a change came between the two
  st = state;
  tracks = t.points;
  showState();
  draw();
  drawTimeline();
}

// Only what changed since the version shown: on a long run the whole of it
// is megabytes, a change a few rows.
async function refresh() {
  if (!st || st.mode !== "review" || !tracks.length) return reload();
  const since = await api(`/api/changes?since=${st.version}`);
  if (since.spans === null) return reload();
  const state = await api("/api/state");
  for (const [name, start, stop] of since.spans) {
    if (stop <= start) continue;
    // Every point over the frames changed: a point's move changes whether
    // its neighbours have strayed there.
    const part = await api(`/api/tracks?start=${start}&stop=${stop}`);
    if (part.version !== since.version || part.points.length !== tracks.length)
      return reload();                                     // changed meanwhile
    part.points.forEach((fresh, j) => {
      const p = tracks[j];
      const keys = p.name === name ? ["x", "y", "status", "confidence", "flag"] : ["flag"];
      for (const key of keys)
        for (let k = 0; k < stop - start; k++) p[key][start + k] = fresh[key][k];
    });
  }
  if (state.version !== since.version) return reload();
  st = state;
  showState();
  draw();
  drawTimeline();
}

async function change(path, body) {
  try {
    const reply = await api(path, Object.assign({ version: st.version }, body));
    if (reply.job) watchJob();
    await refresh();
    return reply;
  } catch (err) {
    say(err.message, true);
    if (err.status === 409) await reload().then(() => say(err.message, true));
    return null;
  }
}

function watchJob() {
  if (polling) return;
  $("job").hidden = false;
  polling = setInterval(async () => {
    let job;
    try {
      ({ job } = await api("/api/job"));
    } catch (err) {
      say(`the server is not answering (${err.message})`, true);
      return;
    }
    if (!job) return;
    $("job-bar").max = Math.max(job.total, 1);
    $("job-bar").value = job.done;
    $("job-text").textContent = `${job.kind}: ${job.done}/${job.total}`;
    if (job.state !== "running") {
      clearInterval(polling);
      polling = null;
      $("job").hidden = true;
      await refresh();
      say(job.message, job.state === "failed");
    }
  }, 150);
}

// ------------------------------------------------------------------ frames
function frameImage(i) {
  let img = images.get(i);
  if (img) {
    images.delete(i);          // most recent last
    images.set(i, img);
    return img;
  }
  img = new Image();
  img.decoding = "async";
  img.onload = () => { if (i === frame) draw(); };
  img.onerror = () => { img.failed = true; if (i === frame) draw(); };
  img.src = `/api/frame/${i}.jpg?token=${token}`;
  images.set(i, img);
  while (images.size > CACHE) images.delete(images.keys().next().value);
  return img;
}

function goTo(i) {
  if (!st) return;
  frame = Math.max(0, Math.min(st.n_frames - 1, i | 0));
  frameImage(frame);
  for (let k = 1; k <= 3; k++) if (frame + k < st.n_frames) frameImage(frame + k);
  $("scrub").value = frame;
  draw();
  drawTimeline();
  showPoints();
  showPlaced();
}

// ------------------------------------------------------------------ drawing
const canvas = $("view");
const ctx = canvas.getContext("2d");

function fit() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  view.scale = Math.min(w / st.width, h / st.height);
  view.ox = (w - st.width * view.scale) / 2;
  view.oy = (h - st.height * view.scale) / 2;
  view.fitted = true;
}

// image (x, y), pixel centres at integers, to canvas px, and back
const toScreen = (x, y) => [(x + 0.5) * view.scale + view.ox, (y + 0.5) * view.scale + view.oy];
const toImage = (sx, sy) => [(sx - view.ox) / view.scale - 0.5, (sy - view.oy) / view.scale - 0.5];

function colour(p, t) {
  const s = p.status[t];
  if (s === STATUS.MANUAL) return "#3b8bff";
  if (s === STATUS.RECOVERED) return "#c060ff";
  if (p.flag[t] === "lost") return "#ff4136";
  if (p.flag[t] === "strayed") return "#ff851b";
  if (p.flag[t] === "disputed") return "#f012be";
  if (p.flag[t] === "faded") return "#39cccc";
  if (p.flag[t] === "held") return "#f5a3c7";
  if (p.flag[t] === "unconfirmed") return "#a0522d";
  const c = p.confidence[t] ?? 0;
  return c >= 0.5 ? `hsl(${60 + 60 * (c - 0.5) / 0.5}, 80%, 50%)` : `hsl(${40 * c / 0.5}, 95%, 55%)`;
}

function position(p, t) {
  if (drag && drag.kind === "point" && drag.j === tracks.indexOf(p) && t === frame)
    return [drag.x, drag.y];
  const x = p.x[t], y = p.y[t];
  return x === null || y === null ? null : [x, y];
}

function draw() {
  if (!st) return;
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * dpr) || canvas.height !== Math.round(h * dpr)) {
    canvas.width = Math.round(w * dpr);
    canvas.height = Math.round(h * dpr);
  }
  if (!view.fitted) fit();
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.fillStyle = "#111";
  ctx.fillRect(0, 0, w, h);
  const img = images.get(frame);
  ctx.imageSmoothingEnabled = view.scale < 3;
  if (img && img.complete && !img.failed && img.naturalWidth) {
    ctx.drawImage(img, view.ox, view.oy, st.width * view.scale, st.height * view.scale);
  } else {
    ctx.strokeStyle = "#444";
    ctx.strokeRect(view.ox, view.oy, st.width * view.scale, st.height * view.scale);
    ctx.fillStyle = "#889";
    ctx.fillText(img && img.failed ? `frame ${frame} has no picture (damaged input)` : "loading…",
                 view.ox + 10, view.oy + 20);
  }
  if (st.mode === "place") return drawPlaced();
  drawLinks();
  tracks.forEach((p, j) => drawTrail(p, j));
  tracks.forEach((p, j) => drawPoint(p, j));
  drawLabels();
  drawCalibration();
}

function drawLinks() {
  ctx.lineWidth = 1.5;
  ctx.strokeStyle = "rgba(255,255,255,0.45)";
  for (const [a, b] of st.links) {
    const pa = tracks.find((p) => p.name === a), pb = tracks.find((p) => p.name === b);
    const qa = pa && position(pa, frame), qb = pb && position(pb, frame);
    if (!qa || !qb) continue;
    ctx.beginPath();
    ctx.moveTo(...toScreen(...qa));
    ctx.lineTo(...toScreen(...qb));
    ctx.stroke();
  }
}

function drawTrail(p, j) {
  ctx.lineWidth = j === selected ? 2 : 1;
  let last = null;
  for (let t = Math.max(0, frame - TRAIL); t <= frame; t++) {
    const q = position(p, t);
    if (q && last) {
      ctx.strokeStyle = colour(p, t);
      ctx.globalAlpha = 0.25 + 0.75 * (1 - (frame - t) / TRAIL);
      ctx.beginPath();
      ctx.moveTo(...toScreen(...last));
      ctx.lineTo(...toScreen(...q));
      ctx.stroke();
    }
    last = q;
  }
  ctx.globalAlpha = 1;
}

function drawPoint(p, j) {
  const q = position(p, frame);
  if (!q) return;
  const [sx, sy] = toScreen(...q);
  const r = j === selected ? 7 : 5;
  ctx.beginPath();
  ctx.arc(sx, sy, r, 0, 2 * Math.PI);
  ctx.fillStyle = colour(p, frame);
  ctx.fill();
  ctx.lineWidth = j === selected ? 2.5 : 1.5;
  ctx.strokeStyle = j === selected ? "#fff" : "#000";
  ctx.stroke();
}

// Spots a label may take around its point (offsets of its left end and
// baseline, in marker radii), tried in turn.
let lastLabels = [];
const LABEL_SPOTS = [[1.6, -1.2], [-1.6, -1.2], [1.6, 2.6], [-1.6, 2.6], [2.2, 0.7], [-2.2, 0.7]];

function drawLabels() {
  const shown = [];
  tracks.forEach((p, j) => {
    const q = position(p, frame);
    if (q) shown.push({ text: p.name, xy: toScreen(...q), r: j === selected ? 7 : 5, first: j === selected });
  });
  labelsAt(shown);
}

// Labels for the points ``shown`` ({text, xy: screen (x, y), r: the dot's radius,
// first}): those marked first placed first, then the others at the first spot
// that covers no label and no point; a crowded frame shows fewer labels, never
// labels on top of each other (the list beside the frame names every point).
function labelsAt(shown) {
  ctx.font = "12px system-ui";
  lastLabels = [];
  shown.sort((a, b) => b.first - a.first);
  const taken = shown.map(({ xy: [x, y], r }) => [x - r, y - r, x + r, y + r]);
  for (const { text, xy: [x, y], r } of shown) {
    const w = ctx.measureText(text).width, h = 12;
    for (const [dx, dy] of LABEL_SPOTS) {
      const left = dx > 0 ? x + dx * r : x + dx * r - w, base = y + dy * r;
      const box = [left - 2, base - h, left + w + 2, base + 3];
      if (taken.some((o) => box[0] < o[2] && o[0] < box[2] && box[1] < o[3] && o[1] < box[3])) {
        continue;
      }
      taken.push(box);
      lastLabels.push(box);
      ctx.lineWidth = 3;
      ctx.strokeStyle = "rgba(0,0,0,0.7)";
      ctx.strokeText(text, left, base);
      ctx.fillStyle = "#fff";
      ctx.fillText(text, left, base);
      break;
    }
  }
}

function drawPlaced() {
  const names = starts().map((p) => p.name);
  const shown = [];
  placed.forEach((p) => {
    if (p.frame !== frame) return;
    const [sx, sy] = toScreen(p.x, p.y);
    ctx.beginPath();
    ctx.arc(sx, sy, 6, 0, 2 * Math.PI);
    ctx.fillStyle = "#3b8bff";
    ctx.fill();
    ctx.strokeStyle = "#fff";
    ctx.stroke();
    shown.push({ text: `${names.indexOf(p.name) + 1} ${p.name}`, xy: [sx, sy], r: 6, first: false });
  });
  labelsAt(shown);
}

// The timeline: one row per point, each column the worst of its frames.
const timeline = $("timeline");
const ROW = 12;
const LABEL = 72;            // px of point names at the timeline's left

// frame under timeline x (css px), and back
const timelineFrame = (x, w) => Math.floor((x - LABEL) / (w - LABEL) * st.n_frames);
const timelineX = (t, w) => LABEL + (t + 0.5) * (w - LABEL) / st.n_frames;

function drawTimeline() {
  if (!st) return;
  const dpr = window.devicePixelRatio || 1;
  const rows = Math.max(tracks.length, 1);
  timeline.style.height = `${rows * ROW + 4}px`;
  const w = timeline.clientWidth, h = rows * ROW + 4;
  timeline.width = Math.round(w * dpr);
  timeline.height = Math.round(h * dpr);
  const g = timeline.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.fillStyle = "#15171a";
  g.fillRect(0, 0, w, h);
  const n = st.n_frames, span = w - LABEL;
  g.font = "10px system-ui";
  g.textBaseline = "top";
  tracks.forEach((p, j) => {
    const y = 2 + j * ROW;
    g.fillStyle = j === selected ? "#fff" : "#99a";
    g.fillText(p.name, 2, y);
    for (let px = 0; px < span; px++) {
      const a = Math.floor(px * n / span), b = Math.max(a + 1, Math.floor((px + 1) * n / span));
      let worst = 2, flag = "", manual = false;
      for (let t = a; t < b && t < n; t++) {
        const c = p.confidence[t] ?? 0;
        if (c < worst) worst = c;
        if (p.flag[t] === "lost" || (p.flag[t] && !flag)) flag = p.flag[t];
        if (p.status[t] === STATUS.MANUAL) manual = true;
      }
      g.fillStyle = flag === "lost" ? "#ff4136" : flag === "recovered" ? "#c060ff"
        : `hsl(${120 * Math.min(worst, 1)}, 70%, ${flag ? 50 : 32}%)`;
      g.fillRect(LABEL + px, y, 1, ROW - 3);
      if (manual) { g.fillStyle = "#3b8bff"; g.fillRect(LABEL + px, y + ROW - 5, 1, 2); }
    }
    // The frames the last change re-solved: a white bar over the point's row.
    for (const [name, start, stop] of st.changed || []) {
      if (name !== p.name) continue;
      const a = LABEL + start * span / n, b = Math.max(LABEL + stop * span / n, a + 1);
      g.fillStyle = "#fff";
      g.fillRect(a, y, b - a, 1);
    }
    if (j === selected) {
      g.strokeStyle = "#fff";
      g.strokeRect(LABEL - 0.5, y - 0.5, span, ROW - 2);
    }
  });
  g.fillStyle = "#fff";
  g.fillRect(Math.floor(timelineX(frame, w)) - 1, 0, 2, h);
}

// ------------------------------------------------------------------ panels
function say(text, error = false) {
  $("message").textContent = text || "";
  $("message").classList.toggle("error", !!error);
}

function showState() {
  const review = st.mode === "review";
  document.querySelectorAll(".review-only").forEach((e) => { e.hidden = !review; });
  $("place-panel").hidden = review;
  $("points-panel").hidden = !review;
  $("title").textContent = review ? st.run_dir.split("/").pop() : "new run";
  $("scrub").max = st.n_frames - 1;
  $("undo").disabled = !st.undo;
  $("undo").title = st.undo ? `undo ${st.undo} (Ctrl+Z)` : "nothing to undo";
  $("redo").disabled = !st.redo;
  $("redo").title = st.redo ? `redo ${st.redo} (Ctrl+Shift+Z)` : "nothing to redo";
  $("save").textContent = st.dirty ? "save *" : "save";
  showCalibration();
  if (st.message) say(st.message);
  $("files").innerHTML = "";
  for (const f of st.files) {
    const li = document.createElement("li");
    const a = document.createElement("a");
    a.href = `/files/${encodeURIComponent(f)}?token=${token}`;
    a.textContent = f;
    li.appendChild(a);
    $("files").appendChild(li);
  }
  if (st.job && st.job.state === "running") watchJob();
  $("preset-names").textContent = st.joint_names.join(", ");
  if (selected >= tracks.length) selected = 0;
  showPoints();
  showPlaced();
}

function showPoints() {
  $("frame-label").textContent = `frame ${frame} / ${st.n_frames - 1}`;
  const list = $("points");
  list.innerHTML = "";
  tracks.forEach((p, j) => {
    const li = document.createElement("li");
    li.classList.toggle("selected", j === selected);
    const sw = document.createElement("span");
    sw.className = "sw";
    sw.style.background = colour(p, frame);
    const value = document.createElement("span");
    value.className = "value";
    const c = p.confidence[frame];
    value.textContent = `${st.statuses[p.status[frame]]} ${c === null ? "" : c.toFixed(2)}`;
    li.append(sw, `${j + 1} ${p.name}`, value);
    li.onclick = () => { selected = j; draw(); drawTimeline(); showPoints(); };
    list.appendChild(li);
  });
}

// The points placed on frame 0 (the run's start), in order.
function starts() { return placed.filter((p) => p.frame === 0); }

// The name the next click gives: on frame 0 a new point's, on a later frame
// that of the first start point not yet placed there ("" when all are).
function nextName() {
  const first = starts();
  if (frame > 0) {
    const here = placed.filter((p) => p.frame === frame).map((p) => p.name);
    const left = first.find((p) => !here.includes(p.name));
    return left ? left.name : "";
  }
  if ($("preset").checked) {
    const left = st.joint_names.filter((n) => !first.some((p) => p.name === n));
    if (left.length) return left[0];
  }
  return `p${first.length}`;
}

function showPlaced() {
  if (!st || st.mode !== "place") return;
  const list = $("placed");
  list.innerHTML = "";
  const first = starts();
  const later = placed.filter((p) => p.frame > 0).sort((a, b) => a.frame - b.frame);
  for (const p of first.concat(later)) {
    const li = document.createElement("li");
    const x = document.createElement("button");
    x.textContent = "✕";
    const where = p.frame ? ` in frame ${p.frame}` : "";
    x.title = p.frame ? `remove ${p.name}${where}` : `remove ${p.name} (and its later placements)`;
    x.onclick = () => {
      placed = placed.filter((q) => q !== p && (p.frame || q.name !== p.name));
      showPlaced(); draw();
    };
    const label = p.frame ? `${p.name}${where}` : `${first.indexOf(p) + 1} ${p.name}`;
    li.append(`${label} (${p.x.toFixed(1)}, ${p.y.toFixed(1)})`, x);
    list.appendChild(li);
  }
  if (document.activeElement !== $("point-name")) $("point-name").value = nextName();
  $("track").disabled = first.length === 0;
}

// A click in place mode: a new point on frame 0; on a later frame the point
// the name box names (or the next not yet placed there) placed again, a keyframe.
function placeAt(x, y) {
  const typed = $("point-name").value.trim();
  const first = starts();
  if (frame === 0) {
    const name = typed && !first.some((p) => p.name === typed) ? typed : nextName();
    placed.push({ name, x, y, frame: 0 });
  } else {
    const name = typed && first.some((p) => p.name === typed) ? typed : nextName();
    if (!name) {
      say(first.length ? "every point is placed in this frame: drag one to move it"
        : "place the points on frame 0 first", true);
      return;
    }
    placed = placed.filter((p) => !(p.frame === frame && p.name === name));
    placed.push({ name, x, y, frame });
    say(`${name} placed in frame ${frame}: tracked both ways between its placements`);
  }
  $("point-name").value = "";
  $("point-name").blur();
  showPlaced();
}

// ------------------------------------------------------------------ actions
// Where each flagged stretch of a point starts: a long stretch is one stop, not hundreds.
function flaggedStarts(p) {
  const starts = [];
  for (let t = 0; t < st.n_frames; t++)
    if (p.flag[t] && (t === 0 || p.flag[t - 1] !== p.flag[t])) starts.push(t);
  return starts;
}

function nextFlagged(step) {
  const p = tracks[selected];
  if (!p) return;
  const starts = flaggedStarts(p);
  const u = step > 0 ? starts.find((t) => t > frame) : starts.reverse().find((t) => t < frame);
  if (u === undefined) say(`no flagged frame of ${p.name} ${step > 0 ? "after" : "before"} this one`);
  else goTo(u);
}

function retrack(direction) {
  if (!tracks[selected]) return;
  change("/api/retrack", { frame, point: tracks[selected].name, direction });
}

function removePoint() {
  if (!tracks[selected]) return;
  change("/api/remove", { frame, point: tracks[selected].name });
}

// ------------------------------------------------------------------ calibration
// A scale bar (two clicks a known length apart), an origin (a click) and an x
// axis (a drag) on the image; each, once marked, rewrites the run's files with
// kinematics in mm in the lab frame (the server checks and saves it).
let calibrating = null, calPoints = [];

function calibration() {
  return Object.assign({ mm_per_px: null, origin_px: [0, 0], x_axis_deg: 0 },
                       st.calibration || {});
}

function startCalibrating(kind) {
  if (!st || st.mode !== "review") return;
  calibrating = kind;
  calPoints = [];
  say({ bar: "click one end of the bar, then the other",
        origin: "click the origin",
        axis: "drag from the origin along the x axis" }[kind]);
}

function calibrationClick(x, y) {
  calPoints.push([x, y]);
  const cal = calibration();
  if (calibrating === "origin") {
    cal.origin_px = [x, y];
  } else if (calPoints.length < 2) {
    draw();
    return;
  } else {
    const [[x1, y1], [x2, y2]] = calPoints;
    const px = Math.hypot(x2 - x1, y2 - y1);
    if (px < 1) { say("the two points must be at least 1 px apart", true); calPoints = []; return; }
    if (calibrating === "bar") {
      const mm = +$("bar-mm").value;
      if (!(mm > 0)) { say("give the bar's length in mm first", true); calPoints = []; return; }
      cal.mm_per_px = mm / px;
    } else {
      cal.x_axis_deg = Math.atan2(y2 - y1, x2 - x1) * 180 / Math.PI;
    }
  }
  calibrating = null;
  calPoints = [];
  change("/api/calibrate", { calibration: cal });
}

function showCalibration() {
  const c = st && st.calibration;
  $("calibration-text").textContent = !c ? "pixels, the image's axes"
    : `${c.mm_per_px ? `${c.mm_per_px.toPrecision(4)} mm/px` : "pixels"}, origin ` +
      `(${c.origin_px.map((v) => v.toFixed(1)).join(", ")}), x axis ${(+c.x_axis_deg).toFixed(1)}°`;
}

function drawCalibration() {
  const c = st.calibration;
  ctx.lineWidth = 2;
  ctx.strokeStyle = "#ff0";
  ctx.fillStyle = "#ff0";
  for (const [x, y] of calPoints) {
    const [sx, sy] = toScreen(x, y);
    ctx.strokeRect(sx - 4, sy - 4, 8, 8);
  }
  if (!c) return;
  const [ox, oy] = toScreen(...c.origin_px), a = c.x_axis_deg * Math.PI / 180;
  const ends = [[Math.cos(a), Math.sin(a), "x"], [Math.sin(a), -Math.cos(a), "y"]];
  for (const [dx, dy, name] of ends) {
    ctx.beginPath();
    ctx.moveTo(ox, oy);
    ctx.lineTo(ox + 40 * dx, oy + 40 * dy);
    ctx.stroke();
    ctx.fillText(name, ox + 46 * dx - 3, oy + 46 * dy + 4);
  }
}

$("cal-bar").onclick = () => startCalibrating("bar");
$("cal-origin").onclick = () => startCalibrating("origin");
$("cal-axis").onclick = () => startCalibrating("axis");
$("cal-clear").onclick = () => change("/api/calibrate", { calibration: null });

// ------------------------------------------------------------------ playing
// Frames follow each other at the chosen rate, each once its picture has come
// (a slow server plays slower, never skipping); any other action pauses.
let playing = null;

function play() {
  if (playing !== null || !st || st.mode !== "review") return;
  if (frame >= st.n_frames - 1) goTo(0);
  $("play").textContent = "pause";
  const step = () => {
    if (playing === null) return;
    if (frame >= st.n_frames - 1) { pause(); return; }
    const next = frameImage(frame + 1);
    if (next.complete || next.failed) goTo(frame + 1);
    playing = setTimeout(step, 1000 / +$("speed").value);
  };
  playing = setTimeout(step, 1000 / +$("speed").value);
}

function pause() {
  if (playing !== null) clearTimeout(playing);
  playing = null;
  $("play").textContent = "play";
}

$("play").onclick = () => {
  if (playing === null) play(); else pause();
  $("play").blur();          // so that space does not press it again
};
$("prev").onclick = () => goTo(frame - 1);
$("next").onclick = () => goTo(frame + 1);
$("next-flagged").onclick = () => nextFlagged(1);
$("retrack-fwd").onclick = () => retrack("forward");
$("retrack-back").onclick = () => retrack("backward");
$("remove").onclick = removePoint;
$("undo").onclick = () => change("/api/undo", {});
$("redo").onclick = () => change("/api/redo", {});
$("save").onclick = () => change("/api/save", {});
$("cancel").onclick = () => api("/api/cancel", {}).catch((e) => say(e.message, true));
$("scrub").oninput = (e) => { pause(); goTo(+e.target.value); };
$("track").onclick = async () => {
  const points = {}, keyframes = {};
  for (const p of starts()) points[p.name] = [p.x, p.y];
  for (const p of placed) {
    if (p.frame === 0) continue;
    (keyframes[p.frame] = keyframes[p.frame] || {})[p.name] = [p.x, p.y];
  }
  try {
    await api("/api/start", { points, keyframes });
    watchJob();
  } catch (err) { say(err.message, true); }
};

document.addEventListener("keydown", (e) => {
  if (e.target.tagName === "INPUT" && e.target.type !== "range") return;
  const k = e.key, mod = e.ctrlKey || e.metaKey;
  let done = true;
  if (k === " ") { if (playing === null) play(); else pause(); e.preventDefault(); return; }
  pause();
  if (k === "Escape" && calibrating) { calibrating = null; calPoints = []; say(""); draw(); }
  else if (k === "ArrowRight") goTo(frame + (e.shiftKey ? 10 : 1));
  else if (k === "ArrowLeft") goTo(frame - (e.shiftKey ? 10 : 1));
  else if (k === "Home") goTo(0);
  else if (k === "End") goTo(st.n_frames - 1);
  else if (mod && (k === "z" || k === "Z")) change(e.shiftKey ? "/api/redo" : "/api/undo", {});
  else if (mod && (k === "y" || k === "Y")) change("/api/redo", {});
  else if (mod && (k === "s" || k === "S")) change("/api/save", {});
  else if (mod) done = false;
  else if (k === "n") nextFlagged(1);
  else if (k === "N") nextFlagged(-1);
  else if (k === "f" || k === "F") retrack("forward");
  else if (k === "b" || k === "B") retrack("backward");
  else if (k === "Delete" || k === "Backspace") removePoint();
  else if (k === "0") { fit(); draw(); }
  else if (/^[1-9]$/.test(k) && +k <= tracks.length) { selected = +k - 1; goTo(frame); }
  else done = false;
  if (done) e.preventDefault();
});

// ------------------------------------------------------------------ mouse
function eventXY(e) {
  const r = canvas.getBoundingClientRect();
  return [e.clientX - r.left, e.clientY - r.top];
}

function nearest(sx, sy) {
  let best = null, bestD = HIT_PX;
  const points = st.mode === "place" ? placed.map((p) => (p.frame === frame ? [p.x, p.y] : null))
    : tracks.map((p) => position(p, frame));
  points.forEach((q, j) => {
    if (!q) return;
    const [px, py] = toScreen(...q);
    const d = Math.hypot(px - sx, py - sy);
    if (d < bestD) { best = j; bestD = d; }
  });
  // the selected point wins when it is within reach: points often sit close together
  const own = st.mode === "review" && points[selected];
  if (own && Math.hypot(toScreen(...own)[0] - sx, toScreen(...own)[1] - sy) < HIT_PX)
    return selected;
  return best;
}

canvas.addEventListener("mousedown", (e) => {
  if (!st) return;
  pause();
  const [sx, sy] = eventXY(e);
  if (calibrating && e.button === 0) {
    calibrationClick(...toImage(sx, sy));
    e.preventDefault();
    return;
  }
  const j = e.button === 0 ? nearest(sx, sy) : null;
  if (j !== null && st.mode === "review") {
    selected = j;
    const [x, y] = position(tracks[j], frame);
    drag = { kind: "point", j, x, y, moved: false };
  } else if (j !== null) {
    drag = { kind: "placed", j, moved: false };
  } else {
    drag = { kind: "pan", sx, sy, ox: view.ox, oy: view.oy, moved: false };
  }
  e.preventDefault();
});

window.addEventListener("mousemove", (e) => {
  if (!drag) return;
  const [sx, sy] = eventXY(e);
  drag.moved = true;
  if (drag.kind === "pan") {
    view.ox = drag.ox + sx - drag.sx;
    view.oy = drag.oy + sy - drag.sy;
  } else {
    const [x, y] = clampToFrame(...toImage(sx, sy));
    if (drag.kind === "point") { drag.x = x; drag.y = y; }
    else { placed[drag.j].x = x; placed[drag.j].y = y; showPlaced(); }
  }
  draw();
});

window.addEventListener("mouseup", (e) => {
  if (calibrating === "axis" && calPoints.length === 1) {
    const [sx, sy] = eventXY(e);
    calibrationClick(...toImage(sx, sy));
    return;
  }
  if (!drag) return;
  const d = drag;
  drag = null;
  if (d.kind === "point" && d.moved) {
    change("/api/move", { frame, point: tracks[d.j].name, x: d.x, y: d.y });
  } else if (d.kind === "pan" && !d.moved && st.mode === "place" && e.button === 0) {
    const [sx, sy] = eventXY(e);
    const [x, y] = toImage(sx, sy);
    if (x >= -0.5 && y >= -0.5 && x <= st.width - 0.5 && y <= st.height - 0.5) placeAt(x, y);
  }
  draw();
  showPoints();
  drawTimeline();
});

function clampToFrame(x, y) {
  return [Math.max(-0.5, Math.min(st.width - 0.5, x)), Math.max(-0.5, Math.min(st.height - 0.5, y))];
}

canvas.addEventListener("wheel", (e) => {
  const [sx, sy] = eventXY(e);
  const factor = Math.pow(1.15, -e.deltaY / 100);
  const scale = Math.max(0.05, Math.min(64, view.scale * factor));
  view.ox = sx - (sx - view.ox) * scale / view.scale;
  view.oy = sy - (sy - view.oy) * scale / view.scale;
  view.scale = scale;
  draw();
  e.preventDefault();
}, { passive: false });

canvas.addEventListener("dblclick", () => { fit(); draw(); });

timeline.addEventListener("mousedown", (e) => {
  const r = timeline.getBoundingClientRect();
  const t = timelineFrame(e.clientX - r.left, r.width);
  const j = Math.floor((e.clientY - r.top - 2) / ROW);
  if (j >= 0 && j < tracks.length) selected = j;
  goTo(t);
});

window.addEventListener("resize", () => { view.fitted = false; draw(); drawTimeline(); });

// Another tab's change shows here within a couple of seconds.
setInterval(async () => {
  if (!st || drag || polling) return;
  try {
    const now = await api("/api/state");
    if (now.mode !== st.mode) await reload();
    else if (now.version !== st.version) await refresh();
  } catch (err) { say(`the server is not answering (${err.message})`, true); }
}, 2000);

// For tests and scripts: where an image point is on the screen, and what is shown.
window.fantrackReview = {
  screenOf(x, y) {
    const r = canvas.getBoundingClientRect();
    const [sx, sy] = toScreen(x, y);
    return [r.left + sx, r.top + sy];
  },
  get frame() { return frame; },
  get state() { return st; },
  get tracks() { return tracks; },
  get selected() { return selected; },
  // [point name, first frame, frame after the last] of what the last change re-solved
  get changed() { return st ? st.changed : []; },
  get busy() { return polling !== null; },
  get playing() { return playing !== null; },
  // the boxes [left, top, right, bottom] of the labels drawn on the frame shown
  get labels() { return lastLabels; },
  // whether the frame shown has its picture (drawn as it arrives)
  get frameLoaded() {
    const img = images.get(frame);
    return !!(img && img.complete && !img.failed && img.naturalWidth);
  },
  ready: false,
};

reload().then(() => { goTo(0); window.fantrackReview.ready = true; })
  .catch((err) => say(err.message, true));
