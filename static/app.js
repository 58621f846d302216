// The ParkDiffusion demo: browses the served datasets, draws a scene and the predictions of the
// dataset's model on a canvas with the paper's Fig. 3 colours, plays a recording live through
// the stream socket, and shows the model's report. `?dataset=NAME` opens a dataset directly.
// ES modules under js/, no build step.
import { $, API, api, fail, status } from "./js/api.js";
import { canvas, centre, resize, toPx, toWorld, view } from "./js/view.js";
import * as draw from "./js/drawing.js";
import { showMetrics } from "./js/charts.js";
import { Live, classOf } from "./js/live.js";

const state = {
  datasets: [], dataset: null, recording: null, scenes: [], egoScenes: [], index: 0,
  scene: null, prediction: null, map: null, selected: null, modes: "all", mask: 0,
  playing: null, drawnAt: null, request: 0, live: null,
};

const shownModes = (modes) => (state.modes === "all" ? modes : modes.slice(0, Number(state.modes)));
const current = (a) => a.history[a.history.length - 1];

function redraw() {
  if (state.live) drawLive(); else drawScene();
}

function drawScene() {
  draw.clear();
  const sc = state.scene;
  if (!sc) return;
  const polylines = draw.map(state.map || { soft_polylines: sc.soft_polylines, hard_polylines: sc.hard_polylines });
  let predictions = 0;
  sc.agents.forEach((a, i) => {
    draw.line(a.history.map((p) => p && [p.x, p.y]), draw.COLORS.past, 2);
    draw.line([[current(a).x, current(a).y], ...a.future], draw.COLORS.truth, 2, [4, 3]);
    const p = state.prediction && state.prediction.agents.find((m) => m.id === String(a.track));
    if (p) predictions += draw.modes([current(a).x, current(a).y], shownModes(p.modes), p.modes, state.selected === i);
  });
  sc.agents.forEach((a, i) => draw.footprint(a.class, a.size, current(a), i === 0 ? draw.COLORS.ego : draw.COLORS.other));
  if (state.selected !== null) draw.ring(current(sc.agents[state.selected]));
  Object.assign(document.body.dataset, {
    dataset: state.dataset, scene: sc.id, agentsDrawn: sc.agents.length, predictionsDrawn: predictions, polylinesDrawn: polylines,
  });
  if (state.prediction && state.drawnAt === null) {
    state.drawnAt = performance.now();
    document.body.dataset.firstDrawMs = state.drawnAt.toFixed(0);
  }
}

function drawLive() {
  draw.clear();
  const { frame, trails } = state.live;
  if (state.map) draw.map(state.map);
  if (!frame) return;
  let predictions = 0;
  for (const trail of trails.values()) draw.line(trail, draw.COLORS.past, 2);
  for (const p of frame.agents) {
    const a = frame.observed.find((o) => o.id === p.id);
    if (a) predictions += draw.modes([a.x, a.y], shownModes(p.modes), p.modes, false);
  }
  for (const a of frame.observed) draw.footprint(classOf(a.agent_type), a.size, a, draw.COLORS.other);
  Object.assign(document.body.dataset, { liveFrames: state.live.frames, livePredictionsDrawn: predictions });
}

// --- selection --------------------------------------------------------------------------------
function select(i) {
  state.selected = i;
  document.body.dataset.selectedAgent = i === null ? "" : String(i);
  const box = $("agent-info");
  if (i === null || !state.scene) { box.textContent = "Click an agent."; redraw(); return; }
  const a = state.scene.agents[i];
  const p = state.prediction && state.prediction.agents.find((m) => m.id === String(a.track));
  const rows = p ? p.modes.map((m, k) => {
    const end = m.points[m.points.length - 1];
    return `<tr><td>mode ${k + 1}</td><td>${(100 * m.probability).toFixed(1)} %</td><td>${end[0].toFixed(1)}, ${end[1].toFixed(1)}</td></tr>`;
  }).join("") : "";
  box.innerHTML = `<div>${i === 0 ? "ego · " : ""}${a.agent_type} (track ${a.track}), ${a.size[0].toFixed(1)} × ${a.size[1].toFixed(1)} m</div>` +
    (p ? `<table id="mode-table"><tr><th>mode</th><th>probability</th><th>end point</th></tr>${rows}</table>` : "<div>no prediction</div>");
  redraw();
}

function agentAt(px, py) {
  if (!state.scene || state.live) return null;
  let best = null, bestD = 2.5;
  state.scene.agents.forEach((a, i) => {
    const c = current(a), [x, y] = toWorld(px, py), d = Math.hypot(c.x - x, c.y - y);
    if (d < bestD) { best = i; bestD = d; }
  });
  return best;
}

// --- data -------------------------------------------------------------------------------------
async function loadScene() {
  const entry = state.egoScenes[state.index];
  if (!entry) { status("no scene matches the filters", "empty"); return; }
  const ticket = ++state.request;
  const [scene, prediction] = await Promise.all([
    api(`datasets/${state.dataset}/scenes/${entry.id}`),
    api(`datasets/${state.dataset}/scenes/${entry.id}/predict`, { hide_polylines: state.mask }),
  ]);
  if (ticket !== state.request) return; // a newer scene was asked for meanwhile
  const first = !state.scene;
  state.scene = scene; state.prediction = prediction;
  if (first) fit();
  else if (Math.hypot(scene.ego.x - view.cx, scene.ego.y - view.cy) > 15) Object.assign(view, { cx: scene.ego.x, cy: scene.ego.y });
  $("scrub").value = state.index;
  $("scene-label").textContent = `scene ${scene.id} · ${scene.recording} frame ${scene.frame} · ${scene.agents.length} agents (${state.index + 1} of ${state.egoScenes.length} for this ego)`;
  $("timing").textContent = `inference ${prediction.inference_ms.toFixed(1)} ms · K = ${prediction.agents[0] ? prediction.agents[0].modes.length : 0}`;
  select(state.selected !== null && state.selected < scene.agents.length ? state.selected : null);
  status(`${prediction.model} · ${state.dataset}`, "drawn");
}

function fit() {
  if (state.scene) centre(state.scene.ego.x, state.scene.ego.y, 50);
  redraw();
}

async function loadScenes() {
  const q = new URLSearchParams({ recording: state.recording, limit: "500", min_agents: $("min-agents").value || "1" });
  if ($("class").value) q.set("class", $("class").value);
  let offset = 0, all = [];
  for (;;) {
    q.set("offset", offset);
    const page = await api(`datasets/${state.dataset}/scenes?${q}`);
    all = all.concat(page.scenes); offset += page.scenes.length;
    if (offset >= page.total || !page.scenes.length || offset >= 5000) break;
  }
  state.scenes = all;
  // Egos by how busy their scenes are, so that the first shown has several agents around it.
  const egos = [...new Set(all.map((s) => s.ego_track))];
  const busiest = (e) => Math.max(...all.filter((s) => s.ego_track === e).map((s) => s.agents));
  egos.sort((a, b) => busiest(b) - busiest(a) || a - b);
  $("ego").innerHTML = egos.map((e) => `<option value="${e}">track ${e} (${all.filter((s) => s.ego_track === e).length} scenes, up to ${busiest(e)} agents)</option>`).join("");
  return chooseEgo();
}

function chooseEgo() {
  const ego = Number($("ego").value);
  state.egoScenes = state.scenes.filter((s) => s.ego_track === ego);
  state.index = 0;
  $("scrub").max = Math.max(0, state.egoScenes.length - 1);
  state.selected = null;
  return loadScene().catch(fail);
}

async function loadDataset(name) {
  const d = state.datasets.find((x) => x.name === name);
  state.dataset = name;
  $("dataset").value = name;
  const recs = d.recordings.filter((r) => r.samples > 0);
  if (!recs.length) throw new Error(`dataset ${name} has no scenes`);
  const val = recs.filter((r) => r.split === "val");
  $("recording").innerHTML = recs.map((r) => `<option value="${r.name}">${r.name} (${r.split}, ${r.samples} scenes)</option>`).join("");
  $("recording").value = (val[0] || recs[0]).name;
  await loadRecording();
}

async function loadRecording() {
  stopLive();
  state.recording = $("recording").value;
  state.map = await api(`datasets/${state.dataset}/recordings/${state.recording}/map`);
  await loadScenes();
}

// --- live -------------------------------------------------------------------------------------
function startLive(speed = 1) {
  if (state.playing) togglePlay();
  const live = new Live({
    onFrame: (frame, trails) => {
      if (!state.live.frame && frame.observed.length) {
        const n = frame.observed.length;
        centre(frame.observed.reduce((s, a) => s + a.x, 0) / n, frame.observed.reduce((s, a) => s + a.y, 0) / n, 70);
      }
      Object.assign(state.live, { frame, trails });
      document.body.dataset.liveLatencyMs = frame.latency_ms.toFixed(1);
      $("timing").textContent = `live · ${state.recording} t = ${frame.time.toFixed(1)} s · ${frame.agents.length} agents predicted · ` +
        `latency ${frame.latency_ms.toFixed(1)} ms (model ${frame.inference_ms.toFixed(1)} ms) · ${frame.dropped_frames} frames dropped`;
      drawLive();
    },
    onEnd: () => { if (state.live && state.live.socket === live) stopLive(); },
    onError: fail,
  });
  state.live = { socket: live, frame: null, trails: new Map(), get frames() { return live.frames; } };
  $("live").textContent = "■ stop live";
  status(`live: ${state.recording} through the stream`, "live");
  live.start({ dataset: state.dataset, recording: state.recording, speed });
}

function stopLive() {
  if (!state.live) return;
  const { socket } = state.live;
  state.live = null;
  socket.stop();
  $("live").textContent = "● live";
  if (state.scene) status(`${state.prediction.model} · ${state.dataset}`, "drawn");
  redraw();
}

// --- controls ---------------------------------------------------------------------------------
function step(delta) {
  if (!state.egoScenes.length) return;
  stopLive();
  state.index = (state.index + delta + state.egoScenes.length) % state.egoScenes.length;
  loadScene().catch(fail);
}

function togglePlay() {
  if (state.playing) { clearInterval(state.playing); state.playing = null; $("play").textContent = "▶ play"; return; }
  state.playing = setInterval(() => step(1), 400);
  $("play").textContent = "❚❚ pause";
}

function wire() {
  window.addEventListener("resize", () => resize(redraw));
  $("prev").onclick = () => step(-1);
  $("next").onclick = () => step(1);
  $("play").onclick = togglePlay;
  $("live").onclick = () => (state.live ? stopLive() : startLive());
  $("scrub").oninput = (e) => { state.index = Number(e.target.value); loadScene().catch(fail); };
  $("ego").onchange = chooseEgo;
  $("recording").onchange = () => loadRecording().catch(fail);
  $("dataset").onchange = () => loadDataset($("dataset").value).catch(fail);
  $("min-agents").onchange = () => loadScenes().catch(fail);
  $("class").onchange = () => loadScenes().catch(fail);
  document.querySelectorAll("input[name=modes]").forEach((r) => { r.onchange = () => { state.modes = r.value; select(state.selected); }; });
  $("mask").oninput = (e) => { $("mask-out").textContent = e.target.value; state.mask = Number(e.target.value); loadScene().catch(fail); };
  $("zoom-in").onclick = () => { view.scale *= 1.25; redraw(); };
  $("zoom-out").onclick = () => { view.scale /= 1.25; redraw(); };
  $("fit").onclick = fit;
  $("png").onclick = () => { const a = document.createElement("a"); a.href = canvas.toDataURL("image/png"); a.download = `parkdiffusion-scene-${state.scene ? state.scene.id : 0}.png`; a.click(); };
  let drag = null, moved = false;
  canvas.onpointerdown = (e) => { drag = [e.clientX, e.clientY]; moved = false; canvas.setPointerCapture(e.pointerId); };
  canvas.onpointermove = (e) => {
    if (!drag) return;
    const dx = e.clientX - drag[0], dy = e.clientY - drag[1];
    if (Math.abs(dx) + Math.abs(dy) > 3) moved = true;
    view.cx -= dx / view.scale; view.cy += dy / view.scale; drag = [e.clientX, e.clientY]; redraw();
  };
  canvas.onpointerup = () => { drag = null; };
  canvas.onclick = (e) => { if (moved) return; const r = canvas.getBoundingClientRect(); select(agentAt(e.clientX - r.left, e.clientY - r.top)); };
  canvas.onwheel = (e) => { e.preventDefault(); view.scale *= e.deltaY < 0 ? 1.15 : 1 / 1.15; redraw(); };
  for (const [tab, shown] of [["tab-scenes", "view-scenes"], ["tab-metrics", "view-metrics"]]) {
    $(tab).onclick = () => {
      document.querySelectorAll(".tab").forEach((t) => t.classList.remove("active")); $(tab).classList.add("active");
      $("view-scenes").hidden = shown !== "view-scenes"; $("view-metrics").hidden = shown !== "view-metrics";
      const served = state.datasets.find((d) => d.name === state.dataset);
      if (shown === "view-metrics") showMetrics(served && served.model).catch(fail); else resize(redraw);
    };
  }
}

// Checks the browser test runs. #selftest: click the nearest non-ego agent, press "next".
// #livetest: play the recording live (ten times real time) until predictions are drawn.
const wait = (ms) => new Promise((r) => setTimeout(r, ms));
const until = async (f, tries = 100) => { for (let i = 0; i < tries && !f(); i++) await wait(50); return f(); };

async function selftest() {
  const results = [];
  await until(() => document.body.dataset.status === "drawn");
  const sc = state.scene, target = sc.agents.length > 1 ? 1 : 0, c = current(sc.agents[target]);
  const rect = canvas.getBoundingClientRect(), dpr = window.devicePixelRatio || 1, [px, py] = toPx([c.x, c.y]);
  canvas.dispatchEvent(new MouseEvent("click", { clientX: rect.left + px / dpr, clientY: rect.top + py / dpr, bubbles: true }));
  results.push(`select:${document.body.dataset.selectedAgent === String(target) && !!$("mode-table")}`);
  const before = document.body.dataset.scene;
  $("next").click();
  results.push(`next:${await until(() => document.body.dataset.scene !== before && document.body.dataset.status === "drawn")}`);
  document.body.dataset.selftest = results.join(" ");
}

async function livetest() {
  await until(() => document.body.dataset.status === "drawn");
  startLive(10);
  // The browser's virtual clock stands still while a request is pending, not while a socket is
  // open: requests in a row keep it from running past the stream.
  const done = () => Number(document.body.dataset.liveFrames || 0) >= 40 && Number(document.body.dataset.livePredictionsDrawn || 0) > 0;
  for (let i = 0; i < 5000 && !done(); i++) await fetch(`${API}/health`);
  document.body.dataset.livetest = `frames:${Number(document.body.dataset.liveFrames || 0) >= 40} predictions:${done()}`;
  stopLive();
}

async function main() {
  try {
    const ready = await fetch(`${API}/ready`).then((r) => r.json());
    if (!ready.ready) {
      const work = ready.progress.map((p) => `${p.stage} ${p.done}/${p.total}${p.eta_s ? ` (about ${Math.ceil(p.eta_s)} s left)` : ""}`);
      status(`the server is loading its model and data${work.length ? `: ${work.join(", ")}` : ""}; this page goes on by itself`, "loading");
      setTimeout(main, 1000);
      return;
    }
    state.datasets = await api("datasets");
    $("dataset").innerHTML = state.datasets.map((d) => `<option>${d.name}</option>`).join("");
    const asked = new URLSearchParams(location.search).get("dataset");
    await loadDataset(state.datasets.some((d) => d.name === asked) ? asked : state.datasets[0].name);
    if (location.hash === "#selftest") await selftest();
    if (location.hash === "#livetest") await livetest();
  } catch (e) { fail(e); }
}
wire();
resize(redraw);
main();
