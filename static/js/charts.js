// The metrics view: the served model's shipped report as the paper's tables (every agent class
// the report holds) and a bar chart of all-agent minFDE.
import { $, api } from "./api.js";

const CLASSES = ["vehicle", "pedestrian", "cyclist", "all"];

function table(title, rows) {
  const classes = CLASSES.filter((c) => rows.some(([, gs]) => gs[c]));
  const head = classes.map((g) => `<th>${g} minADE</th><th>${g} minFDE</th><th>${g} MR %</th>`).join("");
  const cells = (gs) => classes.map((g) => gs[g]
    ? `<td>${gs[g].min_ade.toFixed(2)}</td><td>${gs[g].min_fde.toFixed(2)}</td><td>${gs[g].miss_rate.toFixed(1)}</td>`
    : "<td>–</td><td>–</td><td>–</td>").join("");
  const body = rows.map(([name, gs]) => `<tr><td>${name}</td>${cells(gs)}</tr>`).join("");
  return `<h3>${title}</h3><table><tr><th></th>${head}</tr>${body}</table>`;
}

function chart(bars, split) {
  const c = $("chart"), g = c.getContext("2d"), max = Math.max(...bars.map((b) => b[1]), 0.01);
  g.fillStyle = "#fff"; g.fillRect(0, 0, c.width, c.height);
  g.font = "12px system-ui"; g.fillStyle = "#1d1d1f"; g.fillText(`all-agent minFDE [m] on the ${split} split`, 10, 16);
  const w = (c.width - 20) / bars.length;
  bars.forEach(([name, v], i) => {
    const h = (c.height - 70) * v / max, x = 10 + i * w;
    g.fillStyle = name.startsWith("ParkDiffusion") || name.startsWith("+ kin") ? "#1a9e3f" : "#9a9a9a";
    g.fillRect(x + 6, c.height - 40 - h, w - 12, h);
    g.fillStyle = "#1d1d1f"; g.fillText(v.toFixed(2), x + 8, c.height - 44 - h);
    g.save(); g.translate(x + 6, c.height - 26); g.fillText(name.slice(0, 18), 0, 0); g.restore();
  });
}

export async function showMetrics(modelName) {
  const models = await api("models");
  const model = models.find((m) => m.name === modelName) || models[0];
  const r = model.report;
  if (!r) { $("metrics-tables").textContent = "This model has no report."; return; }
  const split = r.table_1.data.split;
  const preds = r.table_1.predictors.map((p) => [p.predictor, p.groups]);
  let html = table(`Table I: against the baselines (${split} split)`, preds);
  // Table III's rows may repeat a model with other seeds: the seed tells them apart.
  const ablations = r.ablations.map((a) => [`${a.row.name}, seed ${a.model.seed}`, a.row.groups]);
  if (ablations.length) html += table("Table III: ablations", ablations);
  html += table("Table IV: polylines hidden [%]", r.masking.map((m) => [m.name, m.groups]));
  const ours = r.table_1.predictors[r.table_1.predictors.length - 1];
  html += table(`Table V: agents per scene (${ours.predictor})`, ours.buckets.map((b) => [`${b.agents} (${b.share.toFixed(1)} %)`, b.groups]));
  if (r.steps_on_val) html += table("Denoising steps (validation split)", r.steps_on_val.map((s) => [`${s.name} steps`, s.groups]));
  $("metrics-tables").innerHTML = html;
  document.body.dataset.metricsTables = String($("metrics-tables").querySelectorAll("table").length);
  chart(preds.concat(ablations).filter(([, g]) => g.all).map(([n, g]) => [n, g.all.min_fde]), split);
}
