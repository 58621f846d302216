//! Junctions of the aisles, columns and entrance road. A vehicle crosses a junction only when
//! the area it will sweep there does not meet the sweep of a vehicle already crossing, no other
//! vehicle stands in it, and it can get wholly out behind the traffic ahead ("don't block the
//! box") — so vehicles whose ways do not meet cross together, and queues rarely lock each other
//! in a circle; where they do, a driver held up beyond their patience goes as soon as the way
//! itself is clear. Pedestrians cross junctions freely; vehicles yield to them as they go.

use super::path::{Path, overlap};
use super::statics::bounds;
use super::world::{Role, World, boxes_meet};
use crate::scene::geometry::{Point, rectangle};

pub struct Junction {
    pub rect: [Point; 2],
    crossings: Vec<Crossing>,
}

struct Crossing {
    agent: usize,
    sweep: Vec<[Point; 4]>,
    /// A box around the whole sweep (as made; it still holds what is left of it), a little
    /// larger: a cheap test before the sweep's own footprints.
    extent: [Point; 2],
    entered: bool,
}

impl Crossing {
    fn new(agent: usize, sweep: Vec<[Point; 4]>) -> Crossing {
        let mut extent = [[f64::MAX; 2], [f64::MIN; 2]];
        for b in sweep.iter().map(bounds) {
            for k in 0..2 {
                extent[0][k] = extent[0][k].min(b[0][k] - 1e-6);
                extent[1][k] = extent[1][k].max(b[1][k] + 1e-6);
            }
        }
        Crossing { agent, sweep, extent, entered: false }
    }

    /// Whether the sweep meets any of `footprints`.
    fn meets(&self, footprints: &[[Point; 4]]) -> bool {
        footprints.iter().any(|f| boxes_meet(&self.extent, &bounds(f))) && sweeps_meet(&self.sweep, footprints)
    }
}

impl Junction {
    pub fn new(rect: [Point; 2]) -> Junction {
        Junction { rect, crossings: Vec::new() }
    }

    /// Whether `agent` is in the middle of crossing here.
    pub fn inside(&self, agent: usize) -> bool {
        self.crossings.iter().any(|c| c.agent == agent && c.entered)
    }

    fn crossed_by(&self, agent: usize) -> bool {
        self.crossings.iter().any(|c| c.agent == agent)
    }

    /// The vehicle other than `me` crossing here whose sweep footprint `f` meets, if any:
    /// vehicles stop short of where others are crossing, even outside the junction's box. A sweep
    /// that already covers `here`, where `me` stands, does not hold it back: it drives on out of it.
    pub fn swept(&self, f: &[Point; 4], here: &[Point; 4], me: usize) -> Option<usize> {
        let (f, here) = (std::slice::from_ref(f), std::slice::from_ref(here));
        self.crossings.iter().find(|c| c.agent != me && c.meets(f) && !c.meets(here)).map(|c| c.agent)
    }

    /// Whether a vehicle other than `me` is crossing with a sweep that meets `rect`.
    pub fn busy_near(&self, rect: &[Point; 2], me: usize) -> bool {
        self.crossings.iter().any(|c| c.agent != me && c.sweep.iter().any(|f| boxes_meet(&bounds(f), rect)))
    }
}

fn sweeps_meet(a: &[[Point; 4]], b: &[[Point; 4]]) -> bool {
    a.iter().any(|f| b.iter().any(|g| overlap(f, g)))
}

impl World<'_> {
    /// Whether `rect` meets a junction: manoeuvres are planned clear of them, so that a vehicle
    /// waiting to park never stands in a junction.
    pub fn in_junction(&self, rect: &[Point; 2]) -> bool {
        self.junctions.iter().any(|j| boxes_meet(&j.rect, rect))
    }

    /// Lets vehicle `i`, which reaches junction `j` at arc length `from` of `path`, cross now if
    /// it may (or, `bold`, whatever the others are doing: only the bodies themselves then stop
    /// it); returns whether it is (now) crossing.
    pub(super) fn try_cross(&mut self, i: usize, j: usize, path: &Path, from: f64, bold: bool) -> bool {
        if self.junctions[j].crossed_by(i) {
            return true;
        }
        let size = self.agents[i].size;
        let rect = self.junctions[j].rect;
        // The sweep is padded as much as a follower's look-ahead reaches (see `blocked_at`).
        let body = |at: f64, pad: bool| {
            let q = path.pose(at);
            let (l, w) = if pad { (1.2, 0.4) } else { (0.0, 0.0) };
            rectangle(q.x, q.y, path.facing(q.theta), size[0] + l, size[1] + w)
        };
        let inside = |at: f64| boxes_meet(&bounds(&body(at, false)), &rect);
        let (mut start, length) = (from, path.length());
        while start < length && !inside(start) {
            start += 0.25;
        }
        let mut exit = start;
        while exit < length && inside(exit) {
            exit += 0.25;
        }
        // A turning body still swings wide just after the box: the sweep reaches a body length on.
        let end = (exit + size[0]).min(length);
        let sweep: Vec<[Point; 4]> = (0..=((end - start) / 0.25) as usize).map(|k| body(start + k as f64 * 0.25, true)).collect();
        let junction = &self.junctions[j];
        if bold {
            self.junctions[j].crossings.push(Crossing::new(i, sweep));
            return true;
        }
        // Sweeps reach beyond their junction's box, so they are held against every crossing,
        // not only this junction's: two claims into the same stretch between junctions would
        // each hold the other back.
        if self.junctions.iter().flat_map(|jn| &jn.crossings).any(|c| c.agent != i && c.meets(&sweep)) {
            return false;
        }
        if self.zones.iter().any(|z| z.alive && z.holder != i && boxes_meet(&z.rect, &rect)) {
            return false;
        }
        let in_the_way = self.agents.iter().enumerate().any(|(k, a)| {
            k != i
                && a.active
                && !a.parked
                && a.role == Role::Vehicle
                && !junction.crossed_by(k)
                && sweeps_meet(&[a.footprint()], &sweep)
        });
        if in_the_way || !self.exit_clear(i, path, exit) {
            return false;
        }
        self.junctions[j].crossings.push(Crossing::new(i, sweep));
        true
    }

    /// Whether vehicle `i` could get wholly out of a junction at `exit` on `path`, behind the
    /// nearest vehicle ahead before the next junction.
    fn exit_clear(&self, i: usize, path: &Path, exit: f64) -> bool {
        let size = self.agents[i].size;
        let others: Vec<[Point; 4]> = self
            .agents
            .iter()
            .enumerate()
            .filter(|(k, a)| *k != i && a.active && !a.parked && a.role == Role::Vehicle)
            .map(|(_, a)| a.footprint())
            .collect();
        let end = (exit + 70.0).min(path.length());
        let mut at = exit;
        while at <= end {
            let q = path.pose(at);
            let f = rectangle(q.x, q.y, path.facing(q.theta), size[0], size[1]);
            if others.iter().any(|o| overlap(&f, o)) {
                return at - exit >= 1.5;
            }
            if at > exit + size[0] && self.junctions.iter().any(|jn| boxes_meet(&jn.rect, &bounds(&f))) {
                break;
            }
            at += 0.5;
        }
        true
    }

    /// Marks the junctions vehicle `i` has entered, gives back the part of each sweep it has
    /// passed (followers may close up behind it), and ends the crossings it has completed.
    pub(super) fn update_crossings(&mut self, i: usize) {
        let body = self.agents[i].footprint();
        let fb = bounds(&body);
        for junction in &mut self.junctions {
            let inside = boxes_meet(&junction.rect, &fb);
            junction.crossings.retain_mut(|c| {
                if c.agent != i {
                    return true;
                }
                c.entered |= inside;
                if let Some(k) = c.sweep.iter().position(|f| overlap(f, &body)) {
                    c.sweep.drain(..k);
                }
                !c.entered || inside
            });
        }
    }

    /// Ends every crossing of vehicle `i` (it parks, or leaves the scene).
    pub(super) fn leave_junctions(&mut self, i: usize) {
        for junction in &mut self.junctions {
            junction.crossings.retain(|c| c.agent != i);
        }
    }

    /// Ends crossings that vehicle `i` claimed but no longer reaches (it stopped short of them).
    pub(super) fn drop_unreached(&mut self, i: usize, reached: &[usize]) {
        for (j, junction) in self.junctions.iter_mut().enumerate() {
            if !reached.contains(&j) {
                junction.crossings.retain(|c| c.agent != i || c.entered);
            }
        }
    }
}
