//! How a vehicle moves along its path each frame: the speed it aims for (cruise, curves, the end
//! of the path, whatever it must stop for within its braking distance), bounded acceleration, the
//! junctions it crosses, and the claim it publishes of where it could still stop.

use super::path::{Path, enclosing, overlap};
use super::statics::bounds;
use super::world::{DT, Role, World, boxes_meet};
use crate::scene::geometry::{Point, rectangle};

/// Braking beyond the driver's comfortable rate, when something appears close ahead, m/s².
pub const MAX_BRAKE: f64 = 4.0;
/// Largest lateral acceleration a vehicle accepts in a curve, m/s².
const LATERAL: f64 = 2.0;
/// Speed of a vehicle edging past pedestrians who do not make way, m/s: slow enough to stop
/// within one frame inside the acceleration limit.
const CREEP: f64 = 0.2;
/// Seconds held up before a vehicle creeps and claims the next metres of its way.
const PATIENCE: f64 = 3.0;

impl World<'_> {
    /// One frame of vehicle `i` along `path`; returns whether the path is still being followed.
    /// With `stop_at_end` false the vehicle drives off the path's end (out of the scene).
    pub(super) fn drive(&mut self, i: usize, path: &Path, vmax: f64, stop_at_end: bool) -> bool {
        let (s, v, size) = (self.agents[i].s, self.agents[i].v, self.agents[i].size);
        let (brake, accel, margin) = (self.agents[i].style.brake, self.agents[i].style.accel, self.agents[i].style.margin);
        let length = path.length();
        let ahead = v * v / (2.0 * brake) + margin + 1.5;
        // A lower desired speed (a drift, a hesitation) is reached at the comfortable rate.
        let desired = self.agents[i].style.desired(DT, v > 2.0).max(v - brake * DT);
        let mut target = vmax.min(desired);
        let curvature = path.max_curvature(s, ahead);
        if curvature > 1e-6 {
            target = target.min((LATERAL / curvature).sqrt());
        }
        if stop_at_end {
            target = target.min((2.0 * brake * (length - s)).sqrt());
        }
        // Held up by pedestrians beyond the patience, a driver creeps on past them — but only
        // while they are still in the way: once the way is clear the driver drives on.
        let mut block = self.blocked_at(i, path, s, ahead, false);
        let creep = self.agents[i].stuck > PATIENCE && block.is_some_and(|(_, ped)| ped);
        if creep {
            target = target.min(CREEP);
            block = self.blocked_at(i, path, s, ahead, true);
        }
        // Drivers differ in how far before a pedestrian they stop.
        if let Some((d, ped)) = block {
            let keep = if ped { margin } else { 1.0 };
            target = target.min((2.0 * brake * (d - keep).max(0.0)).sqrt());
        }
        // Patience runs out only with pedestrians; other holdups resolve themselves.
        let by_pedestrians = block.is_none_or(|(_, ped)| ped);
        // Brake onto the speed profile at once (it never asks for more than the driver's
        // comfortable rate, unless something appears close ahead); speed up in the driver's style.
        let a = if target < v { ((target - v) / DT).max(-MAX_BRAKE) } else { ((target - v) / 0.6).min(accel) };
        let mut v_new = (v + a * DT).max(0.0);
        if !stop_at_end && s + v_new * DT >= length {
            // Off the end: the caller goes on with its next task. A searching driver who plans
            // again from here rolls on straight for this frame (the new plan starts at s = 0 next
            // frame); a vehicle leaving the scene is gone.
            let agent = &mut self.agents[i];
            agent.s = 0.0;
            if matches!(agent.tasks.front(), Some(super::world::Task::Replan)) {
                let sign = if path.reverse { -1.0 } else { 1.0 };
                let (sn, cs) = agent.heading.sin_cos();
                agent.x += sign * cs * v_new * DT;
                agent.y += sign * sn * v_new * DT;
                agent.accel = [0.0, (sign * v_new - agent.speed) / DT];
                (agent.speed, agent.v) = (sign * v_new, v_new);
            }
            return false;
        }
        let mut s_new = (s + v_new * DT).min(length);
        // The last millimetres at a crawl: stopping there stays well inside the braking limit.
        if stop_at_end && length - s_new < 0.03 && v_new < 0.1 {
            (s_new, v_new) = (length, 0.0);
        }
        let p = path.pose(s_new);
        let heading = path.facing(p.theta);
        if s_new > s && self.collides(i, &rectangle(p.x, p.y, heading, size[0], size[1]), false) {
            if v_new > CREEP + 0.05 {
                self.hard_stops += 1;
            }
            self.stand(i);
            self.agents[i].stuck += DT;
            self.agents[i].held += DT;
            return true;
        }
        let sign = if path.reverse { -1.0 } else { 1.0 };
        let agent = &mut self.agents[i];
        agent.accel = [sign * v_new * v_new * path.curvature(s_new), (sign * v_new - agent.speed) / DT];
        // Patience comes back only once under way again, not with every shuffle forward.
        agent.stuck = match (v_new > 0.5 || s_new >= length, by_pedestrians) {
            (true, _) => 0.0,
            (false, true) => agent.stuck + DT,
            (false, false) => agent.stuck,
        };
        agent.held = if v_new > 0.5 || s_new >= length { 0.0 } else { agent.held + DT };
        // Where it could still stop — and, held up for a while, the next metres of its way, so
        // that pedestrians clear them instead of standing in them.
        let stop = v_new * v_new / (2.0 * MAX_BRAKE) + if agent.stuck > PATIENCE { 2.5 } else { 0.5 };
        let reach = (1.5 * v_new).max(stop).min(length - s_new);
        // Dense and a little wider than the body, so that nothing slips between two samples.
        let steps = (reach / 0.2).ceil() as usize;
        agent.claim = (0..=steps)
            .map(|k| {
                let at = s_new + reach * k as f64 / steps.max(1) as f64;
                let q = path.pose(at);
                rectangle(q.x, q.y, path.facing(q.theta), size[0] + 0.3, size[1] + 0.3)
            })
            .collect();
        agent.claim_stop = ((stop / reach.max(1e-9)) * steps as f64).ceil() as usize + 1;
        agent.claim_circle = enclosing(&agent.claim);
        (agent.x, agent.y, agent.heading, agent.speed, agent.s, agent.v) = (p.x, p.y, heading, sign * v_new, s_new, v_new);
        self.update_crossings(i);
        let done = s_new >= length && (v_new == 0.0 || !stop_at_end);
        if done {
            self.agents[i].s = 0.0;
        }
        !done
    }

    /// Distance along `path` from `s` to the first thing within `ahead` metres that vehicle `i`
    /// must stop for; starts crossing the junctions it reaches first. Held up by pedestrians for
    /// long enough (`creep`), it overlooks them and edges on, which the final overlap check keeps
    /// safe, until they have made way.
    /// Returns the distance and whether a pedestrian (rather than a vehicle or zone) is the cause;
    /// records the vehicle it waits for, if one.
    fn blocked_at(&mut self, i: usize, path: &Path, s: f64, ahead: f64, creep: bool) -> Option<(f64, bool)> {
        let me = &self.agents[i];
        let (size, cx, cy) = ([me.size[0] + 0.6, me.size[1] + 0.05], me.x, me.y);
        // Parked vehicles were cleared when the path was planned.
        let nearby: Vec<([Point; 4], bool, usize)> = self
            .agents
            .iter()
            .enumerate()
            .filter(|(j, a)| {
                let overlooked = creep && a.role == Role::Pedestrian;
                *j != i && a.active && !a.parked && !overlooked && (a.x - cx).hypot(a.y - cy) < ahead + 12.0
            })
            .flat_map(|(j, a)| {
                let ped = a.role == Role::Pedestrian;
                // Pedestrians also where they will be in a second.
                let soon = ped.then(|| {
                    let (sn, cs) = a.heading.sin_cos();
                    (rectangle(a.x + cs * a.speed, a.y + sn * a.speed, a.heading, a.size[0], a.size[1]), true, j)
                });
                std::iter::once((a.footprint(), ped, j)).chain(soon)
            })
            .collect();
        // Within its own manoeuvre zone a vehicle needs no junction: the zone keeps others out.
        let manoeuvring = self.zones.iter().any(|z| z.alive && z.started && z.holder == i);
        // Announced zones give way to one another in the order they were announced.
        // A vehicle in the middle of a junction goes on before any zone announced since.
        let committed = self.junctions.iter().any(|j| j.inside(i));
        let mine = self.zones.iter().position(|z| z.alive && z.holder == i).unwrap_or(if committed { 0 } else { usize::MAX });
        // A zone announced around a vehicle already in it does not hold that vehicle back.
        let body = me.footprint();
        let here = bounds(&body);
        // Held up beyond their patience (a gridlock), drivers stop waiting their turn.
        let bold = me.held > me.style.patience;
        let mut reached = Vec::new();
        let mut blocked = None;
        let mut waits_for = None;
        let mut d = 0.1;
        while d <= ahead && s + d <= path.length() {
            // The body where it will be, with a margin in front only: what it will sweep.
            let q = path.pose(s + d);
            let f = rectangle(q.x + 0.3 * q.theta.cos(), q.y + 0.3 * q.theta.sin(), path.facing(q.theta), size[0], size[1]);
            let fb = bounds(&f);
            // A manoeuvre's own zone was granted clear of every other, so only bodies hold it
            // back: the padded look-ahead poking past its edge must not meet a neighbour's zone.
            let other_zone = !manoeuvring
                && self.zones.iter().enumerate().any(|(k, z)| {
                    z.alive
                        && z.holder != i
                        && (z.started || (k < mine && !bold))
                        && boxes_meet(&z.rect, &fb)
                        && !boxes_meet(&z.rect, &here)
                });
            // Whether anyone is in the way, and the first vehicle among them (this runs for every
            // look-ahead step of every vehicle, so without collecting them).
            let (hit, vehicle) = nearby
                .iter()
                .filter(|(o, ..)| overlap(&f, o))
                .fold((false, None), |(_, v), &(_, ped, j)| (true, v.or((!ped).then_some(j))));
            // A crossing whose driver waits for this one does not hold it back; of two drivers
            // waiting for each other's crossing, the lower-numbered one goes.
            let crosser = if bold { None } else { self.junctions.iter().find_map(|j| j.swept(&f, &body, i)) };
            let crosser = crosser.filter(|&h| h < i || self.agents[h].waits_for != Some(i));
            if other_zone || crosser.is_some() || hit {
                waits_for = crosser.or(vehicle);
                blocked = Some((d, !other_zone && crosser.is_none() && vehicle.is_none()));
                break;
            }
            let at_junctions: Vec<usize> =
                (0..self.junctions.len()).filter(|&j| boxes_meet(&self.junctions[j].rect, &fb)).collect();
            if !manoeuvring && !at_junctions.iter().all(|&j| reached.contains(&j) || self.try_cross(i, j, path, s + d, bold)) {
                blocked = Some((d, false));
                break;
            }
            reached.extend(at_junctions);
            d += 0.25;
        }
        self.drop_unreached(i, &reached);
        self.agents[i].waits_for = waits_for;
        blocked
    }
}
