// The ParkDiffusion demo: browses the served datasets, draws a scene and the predictions of the
// dataset's model on a canvas with the paper's Fig. 3 colours, and shows that model's report.
// `?dataset=NAME` opens a dataset directly. No build step.
const API = "api/v1";
const $ = (id) => document.getElementById(id);
const canvas = $("canvas");
const ctx = canvas.getContext("2d");
const COLORS = { ego: "#000", other: "#9a9a9a", past: "#1f5fd6", truth: "#d62828", pred: "26,158,63", soft: "#c8c8c8", hard: "#555" };

const state = {
  datasets: [], dataset: null, recording: null, scenes: [], egoScenes: [], index: 0,
  scene: null, prediction: null, map: null, selected: null, modes: "all", mask: 0,
  view: { cx: 0, cy: 0, scale: 12 }, playing: null, drawnAt: null, request: 0,
};

async function api(path, body) {
  const init = body === undefined ? {} : { method: "POST", headers: { "content-type": "application/json" }, body: JSON.stringify(body) };
  const r = await fetch(`${API}/${path}`, init);
  const data = await r.json().catch(() => ({}));
  if (!r.ok) throw new Error(`${path}: ${data.message || r.status}`);
  return data;
}

function status(text, kind = "ok") {
  $("status").textContent = text;
  document.body.dataset.status = kind;
}

// --- view transform: world metres to canvas pixels, y up --------------------------------------
function resize() {
  const r = canvas.getBoundingClientRect();
  const dpr = window.devicePixelRatio || 1;
  canvas.width = Math.max(1, Math.round(r.width * dpr));
  canvas.height = Math.max(1, Math.round(r.height * dpr));
  draw();
}
const toPx = ([x, y]) => {
  const dpr = window.devicePixelRatio || 1;
  return [canvas.width / 2 + (x - state.view.cx) * state.view.scale * dpr, canvas.height / 2 - (y - state.view.cy) * state.view.scale * dpr];
};
const toWorld = (px, py) => {
  const dpr = window.devicePixelRatio || 1;
  return [state.view.cx + (px * dpr - canvas.width / 2) / (state.view.scale * dpr), state.view.cy - (py * dpr - canvas.height / 2) / (state.view.scale * dpr)];
};
function fit() {
  if (!state.scene) return;
  const r = canvas.getBoundingClientRect();
  state.view = { cx: state.scene.ego.x, cy: state.scene.ego.y, scale: Math.min(r.width, r.height) / 50 };
  draw();
}

// --- drawing ---------------------------------------------------------------------------------
// Map pieces do not say whether they were closed outlines (parked cars): a piece whose ends
// are close compared with its length is drawn closed.
function looksClosed(pts) {
  let length = 0;
  for (let i = 1; i < pts.length; i++) length += Math.hypot(pts[i][0] - pts[i - 1][0], pts[i][1] - pts[i - 1][1]);
  const gap = Math.hypot(pts[0][0] - pts.at(-1)[0], pts[0][1] - pts.at(-1)[1]);
  return pts.length > 3 && gap < 0.3 * length;
}
function line(points, color, width, dash = [], outline = false) {
  const pts = points.filter(Boolean);
  if (pts.length < 2) return;
  ctx.beginPath();
  pts.forEach((p, i) => { const [x, y] = toPx(p); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
  if (outline && looksClosed(pts)) ctx.closePath();
  ctx.strokeStyle = color; ctx.lineWidth = width; ctx.setLineDash(dash); ctx.stroke(); ctx.setLineDash([]);
}
function footprint(agent, pose, color) {
  const [x, y] = toPx([pose.x, pose.y]);
  const s = state.view.scale * (window.devicePixelRatio || 1);
  ctx.save(); ctx.translate(x, y); ctx.rotate(-pose.heading); ctx.fillStyle = color;
  if (agent.class === "pedestrian") { ctx.beginPath(); ctx.arc(0, 0, Math.max(2, 0.35 * s), 0, 2 * Math.PI); ctx.fill(); }
  else {
    // inD gives cyclists no size: draw them as a bicycle would be.
    const [l, w] = agent.size[0] > 0 ? agent.size : [1.8, 0.6];
    ctx.fillRect(-l * s / 2, -w * s / 2, l * s, w * s);
  }
  ctx.restore();
}
function shownModes(modes) {
  return state.modes === "all" ? modes : modes.slice(0, Number(state.modes));
}
function draw() {
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, canvas.width, canvas.height);
  const sc = state.scene;
  if (!sc) return;
  const map = state.map || { soft_polylines: sc.soft_polylines, hard_polylines: sc.hard_polylines };
  map.soft_polylines.forEach((l) => line(l, COLORS.soft, 1));
  map.hard_polylines.forEach((l) => line(l, COLORS.hard, 1.5, [], true));
  let predictions = 0;
  const current = (a) => a.history[a.history.length - 1];
  sc.agents.forEach((a, i) => {
    line(a.history.map((p) => p && [p.x, p.y]), COLORS.past, 2);
    line([[current(a).x, current(a).y], ...a.future], COLORS.truth, 2, [4, 3]);
    const p = state.prediction && state.prediction.agents.find((m) => m.id === String(a.track));
    if (p) for (const m of shownModes(p.modes)) {
      const alpha = 0.15 + 0.85 * Math.min(1, m.probability / Math.max(...p.modes.map((q) => q.probability)));
      const width = state.selected === i ? 3 : 2;
      line([[current(a).x, current(a).y], ...m.points], `rgba(${COLORS.pred},${alpha.toFixed(3)})`, width);
      predictions++;
    }
  });
  sc.agents.forEach((a, i) => footprint(a, current(a), i === 0 ? COLORS.ego : COLORS.other));
  if (state.selected !== null) {
    const a = sc.agents[state.selected], [x, y] = toPx([current(a).x, current(a).y]);
    ctx.beginPath(); ctx.arc(x, y, 14, 0, 2 * Math.PI); ctx.strokeStyle = "#f5a623"; ctx.lineWidth = 3; ctx.stroke();
  }
  Object.assign(document.body.dataset, {
    dataset: state.dataset, scene: sc.id, agentsDrawn: sc.agents.length, predictionsDrawn: predictions,
    polylinesDrawn: map.soft_polylines.length + map.hard_polylines.length,
  });
  if (state.prediction && state.drawnAt === null) {
    state.drawnAt = performance.now();
    document.body.dataset.firstDrawMs = state.drawnAt.toFixed(0);
  }
}

// --- selection --------------------------------------------------------------------------------
function select(i) {
  state.selected = i;
  document.body.dataset.selectedAgent = i === null ? "" : String(i);
  const box = $("agent-info");
  if (i === null || !state.scene) { box.textContent = "Click an agent."; draw(); return; }
  const a = state.scene.agents[i];
  const p = state.prediction && state.prediction.agents.find((m) => m.id === String(a.track));
  const rows = p ? p.modes.map((m, k) => {
    const end = m.points[m.points.length - 1];
    return `<tr><td>mode ${k + 1}</td><td>${(100 * m.probability).toFixed(1)} %</td><td>${end[0].toFixed(1)}, ${end[1].toFixed(1)}</td></tr>`;
  }).join("") : "";
  box.innerHTML = `<div>${i === 0 ? "ego · " : ""}${a.agent_type} (track ${a.track}), ${a.size[0].toFixed(1)} × ${a.size[1].toFixed(1)} m</div>` +
    (p ? `<table id="mode-table"><tr><th>mode</th><th>probability</th><th>end point</th></tr>${rows}</table>` : "<div>no prediction</div>");
  draw();
}
function agentAt(px, py) {
  if (!state.scene) return null;
  let best = null, bestD = 2.5;
  state.scene.agents.forEach((a, i) => {
    const c = a.history[a.history.length - 1], [x, y] = toWorld(px, py), d = Math.hypot(c.x - x, c.y - y);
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
  if (first || Math.hypot(scene.ego.x - state.view.cx, scene.ego.y - state.view.cy) > 15) { state.view.cx = scene.ego.x; state.view.cy = scene.ego.y; }
  if (first) fit();
  $("scrub").value = state.index;
  $("scene-label").textContent = `scene ${scene.id} · ${scene.recording} frame ${scene.frame} · ${scene.agents.length} agents (${state.index + 1} of ${state.egoScenes.length} for this ego)`;
  $("timing").textContent = `inference ${prediction.inference_ms.toFixed(1)} ms · K = ${prediction.agents[0] ? prediction.agents[0].modes.length : 0}`;
  const keep = state.selected !== null && state.selected < scene.agents.length ? state.selected : null;
  select(keep);
  status(`${prediction.model} · ${state.dataset}`, "drawn");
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
  const egos = [...new Set(all.map((s) => s.ego_track))];
  $("ego").innerHTML = egos.map((e) => `<option value="${e}">track ${e} (${all.filter((s) => s.ego_track === e).length} scenes)</option>`).join("");
  chooseEgo();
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
  state.recording = $("recording").value;
  state.map = await api(`datasets/${state.dataset}/recordings/${state.recording}/map`);
  await loadScenes();
}
function fail(e) { status(e.message, "error"); }

// --- metrics view -----------------------------------------------------------------------------
function table(title, rows) {
  const groups = ["vehicle", "pedestrian", "all"];
  const head = groups.map((g) => `<th>${g} minADE</th><th>${g} minFDE</th><th>${g} MR %</th>`).join("");
  const body = rows.map(([name, gs]) => `<tr><td>${name}</td>${groups.map((g) => gs[g]
    ? `<td>${gs[g].min_ade.toFixed(2)}</td><td>${gs[g].min_fde.toFixed(2)}</td><td>${gs[g].miss_rate.toFixed(1)}</td>` : "<td>–</td><td>–</td><td>–</td>").join("")}</tr>`).join("");
  return `<h3>${title}</h3><table><tr><th></th>${head}</tr>${body}</table>`;
}
function chart(bars) {
  const c = $("chart"), g = c.getContext("2d"), max = Math.max(...bars.map((b) => b[1]), 0.01);
  g.fillStyle = "#fff"; g.fillRect(0, 0, c.width, c.height);
  g.font = "12px system-ui"; g.fillStyle = "#1d1d1f"; g.fillText("all-agent minFDE [m] on the validation split", 10, 16);
  const w = (c.width - 20) / bars.length;
  bars.forEach(([name, v], i) => {
    const h = (c.height - 70) * v / max, x = 10 + i * w;
    g.fillStyle = name.startsWith("ParkDiffusion") || name.startsWith("+ kin") ? "#1a9e3f" : "#9a9a9a";
    g.fillRect(x + 6, c.height - 40 - h, w - 12, h);
    g.fillStyle = "#1d1d1f"; g.fillText(v.toFixed(2), x + 8, c.height - 44 - h);
    g.save(); g.translate(x + 6, c.height - 26); g.fillText(name.slice(0, 18), 0, 0); g.restore();
  });
}
async function showMetrics() {
  const served = state.datasets.find((d) => d.name === state.dataset);
  const models = await api("models");
  const model = models.find((m) => served && m.name === served.model) || models[0];
  const r = model.report;
  if (!r) { $("metrics-tables").textContent = "This model has no report."; return; }
  const preds = r.table_1.predictors.map((p) => [p.predictor, p.groups]);
  let html = table("Table I: against the baselines", preds);
  if (r.ablations.length) html += table("Table III: ablations", r.ablations.map((a) => [a.row.name, a.row.groups]));
  html += table("Table IV: polylines hidden [%]", r.masking.map((m) => [m.name, m.groups]));
  const ours = r.table_1.predictors[r.table_1.predictors.length - 1];
  html += table(`Table V: agents per scene (${ours.predictor})`, ours.buckets.map((b) => [`${b.agents} (${b.share.toFixed(1)} %)`, b.groups]));
  $("metrics-tables").innerHTML = html;
  chart(preds.concat(r.ablations.map((a) => [a.row.name, a.row.groups])).filter(([, g]) => g.all).map(([n, g]) => [n, g.all.min_fde]));
}

// --- controls ---------------------------------------------------------------------------------
function step(delta) {
  if (!state.egoScenes.length) return;
  state.index = (state.index + delta + state.egoScenes.length) % state.egoScenes.length;
  loadScene().catch(fail);
}
function togglePlay() {
  if (state.playing) { clearInterval(state.playing); state.playing = null; $("play").textContent = "▶ play"; return; }
  state.playing = setInterval(() => step(1), 400);
  $("play").textContent = "❚❚ pause";
}
function wire() {
  window.addEventListener("resize", resize);
  $("prev").onclick = () => step(-1);
  $("next").onclick = () => step(1);
  $("play").onclick = togglePlay;
  $("scrub").oninput = (e) => { state.index = Number(e.target.value); loadScene().catch(fail); };
  $("ego").onchange = chooseEgo;
  $("recording").onchange = () => loadRecording().catch(fail);
  $("dataset").onchange = () => loadDataset($("dataset").value).catch(fail);
  $("min-agents").onchange = () => loadScenes().catch(fail);
  $("class").onchange = () => loadScenes().catch(fail);
  document.querySelectorAll("input[name=modes]").forEach((r) => { r.onchange = () => { state.modes = r.value; select(state.selected); }; });
  $("mask").oninput = (e) => { $("mask-out").textContent = e.target.value; state.mask = Number(e.target.value); loadScene().catch(fail); };
  $("zoom-in").onclick = () => { state.view.scale *= 1.25; draw(); };
  $("zoom-out").onclick = () => { state.view.scale /= 1.25; draw(); };
  $("fit").onclick = fit;
  $("png").onclick = () => { const a = document.createElement("a"); a.href = canvas.toDataURL("image/png"); a.download = `parkdiffusion-scene-${state.scene ? state.scene.id : 0}.png`; a.click(); };
  let drag = null, moved = false;
  canvas.onpointerdown = (e) => { drag = [e.clientX, e.clientY]; moved = false; canvas.setPointerCapture(e.pointerId); };
  canvas.onpointermove = (e) => {
    if (!drag) return;
    const dx = e.clientX - drag[0], dy = e.clientY - drag[1];
    if (Math.abs(dx) + Math.abs(dy) > 3) moved = true;
    state.view.cx -= dx / state.view.scale; state.view.cy += dy / state.view.scale; drag = [e.clientX, e.clientY]; draw();
  };
  canvas.onpointerup = () => { drag = null; };
  canvas.onclick = (e) => { if (moved) return; const r = canvas.getBoundingClientRect(); select(agentAt(e.clientX - r.left, e.clientY - r.top)); };
  canvas.onwheel = (e) => { e.preventDefault(); state.view.scale *= e.deltaY < 0 ? 1.15 : 1 / 1.15; draw(); };
  for (const [tab, view] of [["tab-scenes", "view-scenes"], ["tab-metrics", "view-metrics"]]) {
    $(tab).onclick = () => {
      document.querySelectorAll(".tab").forEach((t) => t.classList.remove("active")); $(tab).classList.add("active");
      $("view-scenes").hidden = view !== "view-scenes"; $("view-metrics").hidden = view !== "view-metrics";
      if (view === "view-metrics") showMetrics().catch(fail); else resize();
    };
  }
}

// A check the browser test runs (#selftest): click the canvas on the nearest non-ego agent,
// then press "next", and record what happened in the DOM.
async function selftest() {
  const wait = (ms) => new Promise((r) => setTimeout(r, ms));
  const until = async (f) => { for (let i = 0; i < 100 && !f(); i++) await wait(50); return f(); };
  const results = [];
  await until(() => document.body.dataset.status === "drawn");
  const sc = state.scene, target = sc.agents.length > 1 ? 1 : 0, c = sc.agents[target].history.at(-1);
  const rect = canvas.getBoundingClientRect(), dpr = window.devicePixelRatio || 1, [px, py] = toPx([c.x, c.y]);
  canvas.dispatchEvent(new MouseEvent("click", { clientX: rect.left + px / dpr, clientY: rect.top + py / dpr, bubbles: true }));
  results.push(`select:${document.body.dataset.selectedAgent === String(target) && !!$("mode-table")}`);
  const before = document.body.dataset.scene;
  $("next").click();
  results.push(`next:${await until(() => document.body.dataset.scene !== before && document.body.dataset.status === "drawn")}`);
  document.body.dataset.selftest = results.join(" ");
}

async function main() {
  wire();
  resize();
  try {
    const ready = await fetch(`${API}/ready`).then((r) => r.json());
    if (!ready.ready) { status("the server is still loading its model and data; reload in a moment", "loading"); setTimeout(main, 3000); return; }
    state.datasets = await api("datasets");
    $("dataset").innerHTML = state.datasets.map((d) => `<option>${d.name}</option>`).join("");
    const asked = new URLSearchParams(location.search).get("dataset");
    await loadDataset(state.datasets.some((d) => d.name === asked) ? asked : state.datasets[0].name);
    if (location.hash === "#selftest") await selftest();
  } catch (e) { fail(e); }
}
main();
