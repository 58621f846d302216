// Live mode: a recording played through the stream socket as a tracker would feed it (the
// server replays it at real time or faster); every answer carries the agents sent and the modes
// predicted for that frame, with its latency.
import { streamUrl } from "./api.js";

// Past positions kept per agent for drawing, frames.
const TRAIL = 40;

export class Live {
  constructor({ onFrame, onEnd, onError }) {
    Object.assign(this, { onFrame, onEnd, onError, socket: null, trails: new Map(), frames: 0 });
  }

  get running() {
    return this.socket !== null;
  }

  start({ dataset, recording, start = 0, speed = 1 }) {
    this.stop();
    this.trails.clear();
    this.frames = 0;
    const socket = new WebSocket(streamUrl());
    this.socket = socket;
    socket.onopen = () => socket.send(JSON.stringify({ type: "replay", dataset, recording, start, speed }));
    socket.onmessage = (e) => {
      const m = JSON.parse(e.data);
      if (m.type === "prediction") this.frame(m);
      else if (m.type === "end") { this.stop(); this.onEnd(m); }
      else if (m.type === "error") this.onError(new Error(`live: ${m.error.message}`));
    };
    socket.onclose = () => { if (this.socket === socket) { this.socket = null; this.onEnd(null); } };
  }

  stop() {
    const socket = this.socket;
    this.socket = null;
    if (socket) socket.close();
  }

  frame(m) {
    this.frames++;
    const seen = new Set();
    for (const a of m.observed) {
      seen.add(a.id);
      const trail = this.trails.get(a.id) || [];
      trail.push([a.x, a.y]);
      if (trail.length > TRAIL) trail.shift();
      this.trails.set(a.id, trail);
    }
    for (const id of this.trails.keys()) if (!seen.has(id)) this.trails.delete(id);
    this.onFrame(m, this.trails);
  }
}

// The paper's class of a DLP agent type.
export function classOf(agentType) {
  if (agentType === "Pedestrian") return "pedestrian";
  if (agentType === "Bicycle" || agentType === "Motorcycle") return "cyclist";
  return agentType === "Undefined" ? "other" : "vehicle";
}
