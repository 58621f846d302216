// The view transform: world metres to canvas pixels (y up), panned and zoomed by the user.
import { $ } from "./api.js";

export const canvas = $("canvas");
export const ctx = canvas.getContext("2d");
export const view = { cx: 0, cy: 0, scale: 12 };
const dpr = () => window.devicePixelRatio || 1;

export function resize(draw) {
  const r = canvas.getBoundingClientRect();
  canvas.width = Math.max(1, Math.round(r.width * dpr()));
  canvas.height = Math.max(1, Math.round(r.height * dpr()));
  draw();
}

export const toPx = ([x, y]) => [
  canvas.width / 2 + (x - view.cx) * view.scale * dpr(),
  canvas.height / 2 - (y - view.cy) * view.scale * dpr(),
];

export const toWorld = (px, py) => [
  view.cx + (px * dpr() - canvas.width / 2) / (view.scale * dpr()),
  view.cy - (py * dpr() - canvas.height / 2) / (view.scale * dpr()),
];

// Centres the view on (cx, cy) with `span` metres across the smaller side.
export function centre(cx, cy, span) {
  const r = canvas.getBoundingClientRect();
  Object.assign(view, { cx, cy, scale: Math.min(r.width, r.height) / span });
}

// Metres per canvas pixel, for sizes drawn in metres.
export const pixelsPerMetre = () => view.scale * dpr();
