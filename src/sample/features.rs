//! The paper's per-step agent state (Sec. III-B): (x, y, h, v, a_x, a_y) in the ego frame and the
//! same six relative to the ego at that step, with v SIGNED (reversing is negative).
//!
//! No feature may see the future: the acceleration is the backward difference of the velocity
//! vectors over one step (the state one step earlier), or the recorded acceleration at that
//! instant when the agent was not there a step earlier.

use super::EgoFrame;
use crate::scene::Track;
use crate::scene::geometry::wrap_angle;

pub const FEATURES: usize = 12;

/// An agent's velocity vector in world coordinates.
fn velocity(heading: f64, speed: f64) -> [f64; 2] {
    [speed * heading.cos(), speed * heading.sin()]
}

/// The state (x, y, h, v, a_x, a_y) of `track` at `frame` in the ego frame, if it is there.
pub fn state_in_ego(track: &Track, frame: usize, step: usize, dt: f64, ego: &EgoFrame) -> Option<[f64; 6]> {
    let s = track.state_at(frame)?;
    let accel = match frame.checked_sub(step).and_then(|f| track.state_at(f)) {
        Some(p) => {
            let (now, before) = (velocity(s.heading, s.speed), velocity(p.heading, p.speed));
            [(now[0] - before[0]) / dt, (now[1] - before[1]) / dt]
        }
        None => {
            // Recorded [lateral, tangential], turned into world axes.
            let (sn, cs) = s.heading.sin_cos();
            let [lat, tan] = s.accel;
            [tan * cs - lat * sn, tan * sn + lat * cs]
        }
    };
    let [x, y] = ego.to_ego([s.x, s.y]);
    let [ax, ay] = ego.rotate_to_ego(accel);
    Some([x, y, ego.heading_to_ego(s.heading), s.speed, ax, ay])
}

/// The 12 features of an agent's state `own` given the ego's state at the same step.
pub fn agent_features(own: &[f64; 6], ego: &[f64; 6]) -> [f32; FEATURES] {
    let mut out = [0.0f32; FEATURES];
    for k in 0..6 {
        out[k] = own[k] as f32;
        let rel = if k == 2 { wrap_angle(own[k] - ego[k]) } else { own[k] - ego[k] };
        out[6 + k] = rel as f32;
    }
    out
}
