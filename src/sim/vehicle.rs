//! Vehicles' plans: which free stall to take, the route to it along the right-hand lane, how to
//! park (forward in, or past the stall and reverse in) and how to leave (reverse out, or drive out
//! forwards) towards the exit. Every path is built from pieces no tighter than [`MIN_RADIUS`] and
//! is checked against parked vehicles and curbs before it is taken.

use super::path::{Path, Piece, Pose};
use super::roads::{OnEdge, has_u_turn, offset_right};
use super::statics::bounds;
use super::world::{Task, World};
use crate::lot::{AISLE_Y, Stall};
use crate::scene::geometry::Point;
use rand::Rng;
use rand::seq::SliceRandom;
use std::f64::consts::{FRAC_PI_2, PI};

/// Lanes run this far right of the aisle centre lines.
pub const LANE_OFFSET: f64 = 1.4;
/// Tight enough that a right turn clears the corner stalls of the blocks.
const CORNER_RADIUS: f64 = 4.6;
/// The tightest turn of the footprint centre: about a 35° steering angle on a 2.9 m wheelbase.
pub const MIN_RADIUS: f64 = 4.2;
const RADII: [f64; 3] = [4.4, 5.3, 6.3];

/// A route's centre line turned into the right-hand lane, if it is drivable.
fn lane_path(centre: &[Point]) -> Option<Path> {
    if has_u_turn(centre) {
        return None;
    }
    let path = Path::through(&offset_right(centre, |_, _| LANE_OFFSET), CORNER_RADIUS);
    (path.max_curvature(0.0, path.length()) <= 1.0 / MIN_RADIUS + 1e-9).then_some(path)
}

/// Parking in `stall` when coming along its aisle heading `phi` (0 east, π west): the centre-line
/// point beside which the manoeuvre starts, and the manoeuvre's path from the lane into the stall.
fn manoeuvre(stall: &Stall, phi: f64, radius: f64, reverse_in: bool) -> Option<(Point, Path)> {
    let dir = phi.cos();
    let lane_y = AISLE_Y[stall.aisle] - LANE_OFFSET * dir;
    let lateral = stall.center[1] - lane_y;
    let side = (lateral * dir).signum();
    let straight = lateral.abs() - radius;
    if straight < 0.2 {
        return None;
    }
    let arc = radius * FRAC_PI_2;
    let (x, start, curvature) = if reverse_in {
        (stall.center[0] + radius * dir, phi + PI, -side / radius)
    } else {
        (stall.center[0] - radius * dir, phi, side / radius)
    };
    let pieces = [Piece { length: arc, curvature }, Piece { length: straight, curvature: 0.0 }];
    let path = Path::from_pieces(Pose { x, y: lane_y, theta: start }, &pieces, reverse_in);
    Some(([x, AISLE_Y[stall.aisle]], path))
}

/// The zone a manoeuvre sweeps, with a margin.
fn zone_of(path: &Path, size: [f64; 2]) -> [Point; 2] {
    let mut b = [[f64::MAX; 2], [f64::MIN; 2]];
    for f in path.footprints(size, 0.5) {
        let fb = bounds(&f);
        for k in 0..2 {
            b[0][k] = b[0][k].min(fb[0][k] - 0.5);
            b[1][k] = b[1][k].max(fb[1][k] + 0.5);
        }
    }
    b
}

/// Where a vehicle is on the lot's graph: its centre-line point, the next node it drives to, and
/// the aisle edge it is on (none at the gate).
pub struct Start {
    pub point: Point,
    pub next: usize,
    pub edge: Option<OnEdge>,
}

/// The centre line from `from` to the manoeuvre point `to` on `edge`, arriving heading `phi`.
fn centre_line(world: &World, from: &Start, edge: OnEdge, to: Point, phi: f64, rng: &mut impl Rng) -> Option<Vec<Point>> {
    let dir = phi.cos();
    let same_edge = from.edge.is_some_and(|e| e.a == edge.a && e.b == edge.b);
    if same_edge && (to[0] - from.point[0]) * dir > 8.0 {
        return Some(vec![from.point, to]);
    }
    let behind = if dir > 0.0 { edge.a } else { edge.b };
    if world.roads.dead_end(behind) {
        return None;
    }
    let route = world.roads.route(from.next, behind, false, 0.4, rng);
    if route.is_empty() {
        return None;
    }
    let mut centre = vec![from.point];
    centre.extend(route.iter().map(|&n| world.roads.points[n]));
    centre.push(to);
    Some(centre)
}

/// Tasks that take a vehicle of `size` from `from` into a free stall, and that stall.
pub fn plan_arrival(world: &World, from: &Start, size: [f64; 2], rng: &mut impl Rng) -> Option<(usize, Vec<Task>)> {
    let mut free: Vec<usize> = (0..world.stalls.len()).filter(|&s| !world.stall_taken[s]).collect();
    free.shuffle(rng);
    let reverse_first = rng.random::<f64>() < 0.3;
    for &stall_index in free.iter().take(12) {
        let stall = &world.stalls[stall_index];
        let mut options: Vec<(f64, f64, bool)> =
            [0.0, PI].iter().flat_map(|&phi| RADII.iter().flat_map(move |&r| [(phi, r, false), (phi, r, true)])).collect();
        options.shuffle(rng);
        options.sort_by_key(|o| o.2 != reverse_first);
        for (phi, radius, reverse_in) in options {
            let Some((point, path)) = manoeuvre(stall, phi, radius, reverse_in) else {
                continue;
            };
            if !(crate::lot::COLUMN_X[0]..=crate::lot::SIZE[0]).contains(&point[0]) {
                continue;
            }
            let edge = world.roads.aisle_edge(stall.aisle, point[0].min(crate::lot::AISLE_EAST_END));
            let Some(centre) = centre_line(world, from, edge, point, phi, rng) else {
                continue;
            };
            let Some(lane) = lane_path(&centre) else {
                continue;
            };
            let zone = zone_of(&path, size);
            if world.in_junction(&zone)
                || world.parked_in_the_way(usize::MAX, &path, grow(size))
                || world.parked_in_the_way(usize::MAX, &lane, size)
            {
                continue;
            }
            let mut tasks = vec![
                Task::Follow(lane, f64::INFINITY),
                Task::Manoeuvre { zone, paths: vec![path], leaving: false },
                Task::SetParked(true),
                Task::Wait(rng.random_range(2.0..6.0)),
                Task::DriverGetsOut,
            ];
            // Some drivers are back soon; the others stay to the end of the recording.
            if rng.random::<f64>() < 0.15 {
                tasks.extend([Task::Wait(rng.random_range(40.0..160.0)), Task::CallDriver, Task::WaitForDriver]);
                tasks.extend([Task::Wait(rng.random_range(2.0..5.0)), Task::Depart(0)]);
            } else {
                tasks.push(Task::Wait(f64::INFINITY));
            }
            return Some((stall_index, tasks));
        }
    }
    None
}

/// A little margin around a body for manoeuvre checks.
fn grow(size: [f64; 2]) -> [f64; 2] {
    [size[0] + 0.15, size[1] + 0.15]
}

/// Tasks that take the parked vehicle `car` out of its stall and to the gate.
pub fn plan_departure(world: &World, car: usize, rng: &mut impl Rng) -> Option<Vec<Task>> {
    let agent = &world.agents[car];
    let stall = &world.stalls[agent.stall?];
    let forward_parked = (agent.heading - stall.heading_in).cos() > 0.0;
    let mut best: Option<(f64, Vec<Task>)> = None;
    for phi in [0.0, PI] {
        for radius in RADII {
            // Leaving retraces a parking manoeuvre made in the direction of departure.
            let Some((point, path)) = manoeuvre(stall, phi, radius, !forward_parked) else {
                continue;
            };
            let out = path.reversed();
            let edge = world.roads.aisle_edge(stall.aisle, point[0].clamp(crate::lot::COLUMN_X[0], crate::lot::AISLE_EAST_END));
            let ahead = if phi.cos() > 0.0 { edge.b } else { edge.a };
            let zone = zone_of(&out, agent.size);
            if world.roads.dead_end(ahead) || world.in_junction(&zone) || world.parked_in_the_way(car, &out, grow(agent.size)) {
                continue;
            }
            let route = world.roads.route(ahead, world.roads.gate, false, 0.4, rng);
            let mut centre = vec![point];
            centre.extend(route.iter().map(|&n| world.roads.points[n]));
            let Some(lane) = lane_path(&centre) else {
                continue;
            };
            if route.is_empty() || world.parked_in_the_way(car, &lane, agent.size) {
                continue;
            }
            let cost = lane.length() * rng.random_range(1.0..1.3);
            if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                let tasks = vec![Task::Manoeuvre { zone, paths: vec![out], leaving: true }, Task::Exit(lane), Task::Leave];
                best = Some((cost, tasks));
            }
        }
    }
    best.map(|(_, tasks)| tasks)
}

/// Where vehicle `car` stands on the graph, to plan again from there.
pub fn start_of(world: &World, car: usize) -> Option<Start> {
    let a = &world.agents[car];
    let aisle = world.stalls[a.stall?].aisle;
    let point = [a.x, AISLE_Y[aisle]];
    let edge = world.roads.aisle_edge(aisle, a.x.clamp(crate::lot::COLUMN_X[0], crate::lot::AISLE_EAST_END));
    let next = if a.heading.cos() > 0.0 { edge.b } else { edge.a };
    Some(Start { point, next, edge: Some(edge) })
}
