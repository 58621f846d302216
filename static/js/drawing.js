// Drawing in the paper's Fig. 3 colours: the map, agents as footprints, histories, the ground
// truth and the predicted modes with opacity by probability.
import { ctx, canvas, toPx, pixelsPerMetre } from "./view.js";

export const COLORS = { ego: "#000", other: "#9a9a9a", past: "#1f5fd6", truth: "#d62828", pred: "26,158,63", soft: "#c8c8c8", hard: "#555" };

export function clear() {
  ctx.fillStyle = "#fff";
  ctx.fillRect(0, 0, canvas.width, canvas.height);
}

export function line(points, color, width, dash = [], closed = false) {
  const pts = points.filter(Boolean);
  if (pts.length < 2) return;
  ctx.beginPath();
  pts.forEach((p, i) => { const [x, y] = toPx(p); i ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
  if (closed) ctx.closePath();
  ctx.strokeStyle = color; ctx.lineWidth = width; ctx.setLineDash(dash); ctx.stroke(); ctx.setLineDash([]);
}

export function map(m) {
  // Each piece says whether it is an outline (a parked car's, a curb island's).
  m.soft_polylines.forEach((l) => line(l.points, COLORS.soft, 1, [], l.closed));
  m.hard_polylines.forEach((l) => line(l.points, COLORS.hard, 1.5, [], l.closed));
  return m.soft_polylines.length + m.hard_polylines.length;
}

// An agent at `pose`: a dot for a pedestrian, else its rectangle (inD gives cyclists no size:
// drawn as a bicycle would be).
export function footprint(agentClass, size, pose, color) {
  const [x, y] = toPx([pose.x, pose.y]);
  const s = pixelsPerMetre();
  ctx.save(); ctx.translate(x, y); ctx.rotate(-(pose.heading || 0)); ctx.fillStyle = color;
  if (agentClass === "pedestrian") { ctx.beginPath(); ctx.arc(0, 0, Math.max(2, 0.35 * s), 0, 2 * Math.PI); ctx.fill(); }
  else {
    const [l, w] = size && size[0] > 0 ? size : [1.8, 0.6];
    ctx.fillRect(-l * s / 2, -w * s / 2, l * s, w * s);
  }
  ctx.restore();
}

// The modes of one agent from `from`; returns how many were drawn.
export function modes(from, shown, all, bold) {
  const top = Math.max(...all.map((q) => q.probability));
  for (const m of shown) {
    const alpha = 0.15 + 0.85 * Math.min(1, m.probability / top);
    line([from, ...m.points], `rgba(${COLORS.pred},${alpha.toFixed(3)})`, bold ? 3 : 2);
  }
  return shown.length;
}

export function ring(pose) {
  const [x, y] = toPx([pose.x, pose.y]);
  ctx.beginPath(); ctx.arc(x, y, 14, 0, 2 * Math.PI); ctx.strokeStyle = "#f5a623"; ctx.lineWidth = 3; ctx.stroke();
}
