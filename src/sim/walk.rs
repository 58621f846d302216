//! How a pedestrian moves along its walk each frame: at its own drifting pace, speeding up and
//! slowing down gradually (so pauses start and end smoothly), it waits for vehicles about to pass
//! and for parking manoeuvres, never steps where a vehicle could no longer stop, steps around
//! whoever stands in its way (to the right first, as people do), and after standing a while
//! steps back.

use super::path::{Path, circle, circles_meet, overlap};
use super::statics::bounds;
use super::world::{Agent, DT, Task, World, boxes_meet};
use crate::scene::geometry::{Point, rectangle};

/// Seconds after which a pedestrian who cannot move at all gives up and leaves the scene.
const GIVE_UP: f64 = 30.0;
/// How far a pedestrian steps aside from its walk at most, metres.
const SIDESTEP: f64 = 2.0;
/// Seconds a pedestrian who stepped aside keeps to the new line before stepping back.
const KEEP_ASIDE: f64 = 1.5;

impl World<'_> {
    /// The vehicles other than `i` with a claim that may meet `f`: those whose claim lies clear
    /// of it altogether are passed over before their footprints are looked at.
    fn claims_near<'a>(&'a self, i: usize, f: &[Point; 4]) -> impl Iterator<Item = &'a Agent> + 'a {
        let around = circle(f);
        self.agents
            .iter()
            .enumerate()
            .filter(move |(j, a)| *j != i && a.active && !a.claim.is_empty() && circles_meet(a.claim_circle, around))
            .map(|(_, a)| a)
    }

    /// One frame of pedestrian `i` along `path`; returns whether the walk goes on.
    pub(super) fn walk(&mut self, i: usize, path: &Path, speed: f64) -> bool {
        let (s, offset, size) = (self.agents[i].s, self.agents[i].offset, self.agents[i].size);
        let place = |s: f64, off: f64| {
            let p = path.pose(s);
            let (sn, cs) = p.theta.sin_cos();
            (p.x - sn * off, p.y + cs * off, p.theta)
        };
        let look = place(s + 0.8, offset);
        let ahead = rectangle(look.0, look.1, look.2, size[0] + 0.3, size[1] + 0.3);
        let in_claims = |f: &[Point; 4]| self.claims_near(i, f).any(|a| a.claim.iter().any(|c| overlap(f, c)));
        // Already inside a vehicle's claim: do not wait there, get out of it.
        let me = &self.agents[i];
        let around = rectangle(me.x, me.y, me.heading, size[0] + 0.4, size[1] + 0.4);
        let in_claim = in_claims(&around);
        let yield_to = !in_claim && in_claims(&ahead);
        let body = me.footprint();
        // The zone of a vehicle parking or leaving a stall is kept clear while it manoeuvres.
        let (fb, here) = (bounds(&ahead), bounds(&body));
        let zone_ahead = self.zones.iter().any(|z| z.alive && z.started && boxes_meet(&z.rect, &fb));
        let inside_zone = self.zones.iter().any(|z| z.alive && z.started && boxes_meet(&z.rect, &here));
        if yield_to || (zone_ahead && !inside_zone) {
            self.stand(i);
            return true;
        }
        let (v, home) = (self.agents[i].v, self.agents[i].home);
        let style = &mut self.agents[i].style;
        let (accel, brake) = (style.accel, style.brake);
        // Slows down towards the end of the walk (a pause, a car, an exit), not within a frame.
        let target = speed.min(style.desired(DT, true)).min((2.0 * brake * (path.length() - s)).sqrt().max(0.2));
        let v_new = if target > v { (v + accel * DT).min(target) } else { (v - 2.0 * brake * DT).max(target) };
        let s_new = (s + v_new * DT).min(path.length());
        // Back towards the line only once some way past what was stepped round.
        let aside = self.agents[i].aside;
        let toward_path = if aside > 0.0 {
            offset
        } else if (offset - home).abs() < 0.03 {
            home
        } else {
            offset - 0.03 * (offset - home).signum()
        };
        let side = if offset == home { -1.0 } else { (offset - home).signum() };
        let back = if self.agents[i].stuck > 2.0 { (s - 0.04).max(0.0) } else { s };
        let inward = if aside > 0.0 { offset } else { offset - 0.05 * side };
        // Where vehicles could not stop in time, less what this pedestrian already stands on
        // (from which it may still walk away).
        let kept_out = |f: &[Point; 4]| {
            self.claims_near(i, f).any(|a| a.claim_to_stop().iter().any(|c| overlap(f, c) && !overlap(&body, c)))
        };
        let candidates = [(s_new, toward_path), (s_new, offset), (s, offset + 0.05 * side), (s, inward), (back, offset)];
        let free = candidates.into_iter().enumerate().filter(|(_, (_, o))| o.abs() <= SIDESTEP).find(|&(_, (at, o))| {
            let (x, y, h) = place(at, o);
            let f = rectangle(x, y, h, size[0], size[1]);
            !self.collides(i, &f, true) && !kept_out(&f)
        });
        if let Some((k, (_, o))) = free {
            // Candidates 2 and 3 are the sideways steps.
            let stepped_aside = (2..4).contains(&k) && o != offset;
            self.agents[i].aside = if stepped_aside { KEEP_ASIDE } else { (aside - DT).max(0.0) };
        }
        let Some((_, (s_new, o))) = free else {
            self.stand(i);
            self.agents[i].stuck += DT;
            if self.agents[i].stuck > GIVE_UP {
                // Hemmed in for good: this pedestrian leaves the scene.
                self.agents[i].tasks.clear();
                self.agents[i].tasks.push_back(Task::Leave);
                self.gave_up += 1;
                return false;
            }
            return true;
        };
        let moved = s_new > s;
        let a = &mut self.agents[i];
        a.stuck = if moved { 0.0 } else { a.stuck + DT };
        let (x, y, h) = place(s_new, o);
        let step = (x - a.x).hypot(y - a.y) / DT;
        a.accel = [0.0, (step - a.speed) / DT];
        (a.x, a.y, a.heading, a.speed, a.s, a.v, a.offset) = (x, y, h, step, s_new, if moved { v_new } else { 0.0 }, o);
        let done = s_new >= path.length();
        if done {
            a.s = 0.0;
        }
        !done
    }
}
