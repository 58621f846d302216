//! Vehicles' plans: which free stall to take, the route to it along the right-hand lane (at the
//! driver's own offset from the centre), how to park (forward in, or past the stall and reverse
//! in, sometimes in several moves: stop short, pull forward, reverse again) and how to leave
//! (reverse out, or drive out forwards, either way along the aisle) towards the exit. Some
//! drivers search: they head for a stall that turns out to be taken, stop beside it, and give up
//! on it for another. Every path is built from pieces no tighter than [`MIN_RADIUS`] and is
//! checked against parked vehicles and curbs before it is taken.

use super::path::{Path, Piece, Pose};
use super::roads::{OnEdge, has_u_turn, offset_right};
use super::statics::bounds;
use super::world::{Task, World};
use crate::lot::{AISLE_EAST_END, AISLE_Y, Stall};
use crate::scene::geometry::Point;
use rand::Rng;
use rand::seq::SliceRandom;
use std::f64::consts::{FRAC_PI_2, PI};

/// Lanes run about this far right of the aisle centre lines (each driver keeps their own offset).
pub const LANE_OFFSET: f64 = 1.4;
/// The share of arrivals who first head for a stall that turns out to be taken; of drivers
/// planning again, the share who search once more.
const SEARCH_FIRST: f64 = 0.6;
const SEARCH_AGAIN: f64 = 0.25;
/// The share of searching drivers who give up on the lot and drive out.
pub const GIVE_UP_SEARCH: f64 = 0.4;
/// The share of reversing-in manoeuvres made in several moves.
const MULTI_POINT: f64 = 0.45;
/// Tight enough that a right turn clears the corner stalls of the blocks.
const CORNER_RADIUS: f64 = 4.6;
/// The tightest turn of the footprint centre: about a 35° steering angle on a 2.9 m wheelbase.
pub const MIN_RADIUS: f64 = 4.2;
const RADII: [f64; 3] = [4.4, 5.3, 6.3];
/// How far along its lane a vehicle that plans again off it (after turning round, say) rejoins it, m.
const JOIN: f64 = 7.0;
/// A searching driver whose taken stall lies this close before the dead end of an aisle stops
/// there instead of rolling on, metres.
const DEAD_END_STOP: f64 = 20.0;
/// Speed of a driver backing up to plan again, m/s.
const BACK_OFF_SPEED: f64 = 1.0;

/// A route's centre line turned into the right-hand lane, if it is drivable. A vehicle planning
/// again from where it stands (`at`; off its lane after turning round, say) starts from there
/// and joins the lane on the way, rather than jumping onto it.
fn lane_path(centre: &[Point], lateral: f64, at: Option<Point>) -> Option<Path> {
    if has_u_turn(centre) {
        return None;
    }
    let mut lane = offset_right(centre, |_, _| lateral);
    if let Some(at) = at {
        // Back on its own side within a few metres, as drivers do: a long diagonal to the next
        // corner would keep it in the oncoming lane, nose to nose with whoever comes.
        if let [first, next, ..] = lane[..] {
            let (dx, dy) = (next[0] - first[0], next[1] - first[1]);
            let length = dx.hypot(dy);
            if length > JOIN + 2.0 {
                lane.insert(1, [first[0] + dx / length * JOIN, first[1] + dy / length * JOIN]);
            }
        }
        lane[0] = at;
    }
    let path = Path::through(&lane, CORNER_RADIUS);
    (path.max_curvature(0.0, path.length()) <= 1.0 / MIN_RADIUS + 1e-9).then_some(path)
}

/// Parking in `stall` when coming along its aisle heading `phi` (0 east, π west): the centre-line
/// point beside which the manoeuvre starts, and the manoeuvre's path from the lane into the stall.
fn manoeuvre(stall: &Stall, phi: f64, radius: f64, reverse_in: bool, lateral: f64) -> Option<(Point, Path)> {
    let dir = phi.cos();
    let lane_y = AISLE_Y[stall.aisle] - lateral * dir;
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
    /// Where the vehicle stands, when it plans again mid-lot.
    pub at: Option<Point>,
}

impl Start {
    /// The node behind the vehicle: the other end of its edge.
    fn came(&self) -> Option<usize> {
        self.edge.map(|e| if e.b == self.next { e.a } else { e.b })
    }
}

/// The centre line from `from` to the manoeuvre point `to` on `edge`, arriving heading `phi`.
fn centre_line(world: &World, from: &Start, edge: OnEdge, to: Point, phi: f64, rng: &mut impl Rng) -> Option<Vec<Point>> {
    let dir = phi.cos();
    // Straight on along the same aisle only in the direction the vehicle already drives.
    let same_edge = from.edge.is_some_and(|e| e.a == edge.a && e.b == edge.b && (from.next == e.b) == (dir > 0.0));
    if same_edge && (to[0] - from.point[0]) * dir > 8.0 {
        return Some(vec![from.point, to]);
    }
    let behind = if dir > 0.0 { edge.a } else { edge.b };
    if world.roads.dead_end(behind) {
        return None;
    }
    let route = world.roads.route(from.next, behind, from.came(), false, 0.4, rng);
    if route.is_empty() {
        return None;
    }
    let mut centre = vec![from.point];
    centre.extend(route.iter().map(|&n| world.roads.points[n]));
    centre.push(to);
    Some(centre)
}

/// A plan for an arriving (or re-planning) vehicle: its tasks, and the stall it takes (none while
/// it searches: it is heading for a stall it will find taken).
pub struct Arrival {
    pub stall: Option<usize>,
    pub tasks: Vec<Task>,
}

/// Tasks that take a vehicle of `size`, driving `lateral` metres right of the aisle centres, from
/// `from` into a free stall; `first` tells an arrival at the gate from a driver planning again.
pub fn plan_arrival(
    world: &World,
    from: &Start,
    size: [f64; 2],
    lateral: f64,
    first: bool,
    rng: &mut impl Rng,
) -> Option<Arrival> {
    let search = rng.random::<f64>() < if first { SEARCH_FIRST } else { SEARCH_AGAIN };
    let mut stalls: Vec<usize> = (0..world.stalls.len()).filter(|&s| world.stall_taken[s] == search).collect();
    stalls.shuffle(rng);
    let reverse_first = rng.random::<f64>() < 0.3;
    for &stall_index in stalls.iter().take(12) {
        let stall = &world.stalls[stall_index];
        let mut options: Vec<(f64, f64, bool)> =
            [0.0, PI].iter().flat_map(|&phi| RADII.iter().flat_map(move |&r| [(phi, r, false), (phi, r, true)])).collect();
        options.shuffle(rng);
        options.sort_by_key(|o| o.2 != reverse_first);
        for (phi, radius, reverse_in) in options {
            let Some((point, path)) = manoeuvre(stall, phi, radius, reverse_in, lateral) else {
                continue;
            };
            if !(crate::lot::COLUMN_X[0]..=crate::lot::SIZE[0]).contains(&point[0]) {
                continue;
            }
            let edge = world.roads.aisle_edge(stall.aisle, point[0].min(crate::lot::AISLE_EAST_END));
            let Some(centre) = centre_line(world, from, edge, point, phi, rng) else {
                continue;
            };
            let Some(lane) = lane_path(&centre, lateral, from.at) else {
                continue;
            };
            let zone = zone_of(&path, size);
            // A searching driver never makes the manoeuvre, so only the way there must be clear.
            if world.in_junction(&zone)
                || (!search && world.parked_in_the_way(usize::MAX, &path, grow(size)))
                || world.parked_in_the_way(usize::MAX, &lane, size)
            {
                continue;
            }
            if search {
                // Drives up to the taken stall, sees it taken and plans again from there without
                // stopping (a stop in the lane would hold up everyone behind) — unless the aisle
                // ends just beyond it: there the driver slows to a stop and plans (or turns
                // round) standing, rather than rolling on into the dead end.
                let eastwards = lane.heading(lane.length()).cos() > 0.0;
                let at_the_end = eastwards && world.roads.dead_end(edge.b) && AISLE_EAST_END - point[0] < DEAD_END_STOP;
                let drive = if at_the_end { Task::Follow(lane, f64::INFINITY) } else { Task::Exit(lane) };
                return Some(Arrival { stall: None, tasks: vec![drive, Task::Replan] });
            }
            let mut tasks = vec![
                Task::Follow(lane, f64::INFINITY),
                Task::Manoeuvre { zone, paths: moves(path, reverse_in, rng), leaving: false },
                Task::SetParked(true),
                Task::Wait(rng.random_range(2.0..6.0)),
                Task::DriverGetsOut,
            ];
            // Some drivers are back soon; the others stay to the end of the recording.
            if rng.random::<f64>() < 0.6 {
                tasks.extend([Task::Wait(rng.random_range(30.0..150.0)), Task::CallDriver, Task::WaitForDriver]);
                tasks.extend([Task::Wait(rng.random_range(2.0..5.0)), Task::Depart(0)]);
            } else {
                tasks.push(Task::Wait(f64::INFINITY));
            }
            return Some(Arrival { stall: Some(stall_index), tasks });
        }
    }
    None
}

/// The moves of a parking manoeuvre along `path`. A driver reversing in sometimes stops short,
/// pulls forward a little and reverses again: the same curve, driven in three moves.
fn moves(path: Path, reverse_in: bool, rng: &mut impl Rng) -> Vec<Path> {
    if !reverse_in || path.length() < 3.0 || rng.random::<f64>() >= MULTI_POINT {
        return vec![path];
    }
    let stop = rng.random_range(0.55..0.9) * path.length();
    let back = rng.random_range(0.8..2.0f64).min(stop - 0.5);
    let first = path.head(stop);
    let forward = first.tail(stop - back).reversed();
    vec![first, forward, path.tail(stop - back)]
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
    let lateral = agent.style.lateral;
    for phi in [0.0, PI] {
        for radius in RADII {
            // Leaving retraces a parking manoeuvre made in the direction of departure.
            let Some((point, path)) = manoeuvre(stall, phi, radius, !forward_parked, lateral) else {
                continue;
            };
            let out = path.reversed();
            let edge = world.roads.aisle_edge(stall.aisle, point[0].clamp(crate::lot::COLUMN_X[0], crate::lot::AISLE_EAST_END));
            let ahead = if phi.cos() > 0.0 { edge.b } else { edge.a };
            let zone = zone_of(&out, agent.size);
            if world.roads.dead_end(ahead) || world.in_junction(&zone) || world.parked_in_the_way(car, &out, grow(agent.size)) {
                continue;
            }
            let behind = if phi.cos() > 0.0 { edge.a } else { edge.b };
            let route = world.roads.route(ahead, world.roads.gate, Some(behind), false, 0.4, rng);
            let mut centre = vec![point];
            centre.extend(route.iter().map(|&n| world.roads.points[n]));
            let Some(lane) = lane_path(&centre, lateral, None) else {
                continue;
            };
            if route.is_empty() || world.parked_in_the_way(car, &lane, agent.size) {
                continue;
            }
            // Drivers differ in which way they pull out, not only the nearest to the exit.
            let cost = lane.length() * rng.random_range(1.0..2.0);
            if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                let tasks = vec![Task::Manoeuvre { zone, paths: vec![out], leaving: true }, Task::Exit(lane), Task::Leave];
                best = Some((cost, tasks));
            }
        }
    }
    best.map(|(_, tasks)| tasks)
}

/// Tasks that take vehicle `car`, standing in an aisle, out of the lot: a driver who gives up
/// searching.
pub fn plan_exit(world: &World, car: usize, rng: &mut impl Rng) -> Option<Vec<Task>> {
    let start = start_of(world, car)?;
    let route = world.roads.route(start.next, world.roads.gate, start.came(), false, 0.4, rng);
    if route.is_empty() {
        return None;
    }
    let mut centre = vec![start.point];
    centre.extend(route.iter().map(|&n| world.roads.points[n]));
    let lane = lane_path(&centre, world.agents[car].style.lateral, start.at)?;
    (!world.parked_in_the_way(car, &lane, world.agents[car].size)).then(|| vec![Task::Exit(lane), Task::Leave])
}

/// A three-point turn for vehicle `car`, standing in an aisle headed for its dead end (no route
/// on from there): forward and left, back while still turning, forward again, then plan anew.
/// Drivers use free stalls beside them to swing into; the turn holds a zone while it lasts.
pub fn turn_around(world: &World, car: usize) -> Option<Vec<Task>> {
    let a = &world.agents[car];
    let start = start_of(world, car)?;
    if !world.roads.dead_end(start.next) || a.speed.abs() > 0.05 {
        return None;
    }
    let size = grow(a.size);
    // Angles of the first two moves (the third completes the half turn), tightest swing first;
    // to the left first (into the far side), else to the right, else backing off first.
    let splits = [(60.0f64, 60.0f64), (50.0, 70.0), (70.0, 50.0), (80.0, 60.0), (45.0, 90.0), (90.0, 45.0), (90.0, 90.0)];
    for (side, back_first) in [(1.0, false), (-1.0, false), (1.0, true), (-1.0, true)] {
        for radius in RADII {
            for (first, second) in splits {
                let angles = [first.to_radians(), second.to_radians(), (PI - (first + second).to_radians()).max(0.0)];
                let mut heading = a.heading;
                let mut at = Pose { x: a.x, y: a.y, theta: heading };
                let mut paths = Vec::new();
                for (m, angle) in angles.into_iter().enumerate() {
                    let reverse = (m % 2 == 1) != back_first;
                    let travel = Pose { theta: heading + if reverse { PI } else { 0.0 }, ..at };
                    let mut pieces = vec![Piece { length: radius * angle, curvature: side / radius }];
                    if m == 2 {
                        pieces.push(Piece { length: 1.0, curvature: 0.0 });
                    }
                    let path = Path::from_pieces(travel, &pieces, reverse);
                    at = path.pose(path.length());
                    heading = path.heading(path.length());
                    paths.push(path);
                }
                let empty = [[f64::MAX; 2], [f64::MIN; 2]];
                let zone = paths.iter().map(|p| zone_of(p, a.size)).fold(empty, |u, v| {
                    [[u[0][0].min(v[0][0]), u[0][1].min(v[0][1])], [u[1][0].max(v[1][0]), u[1][1].max(v[1][1])]]
                });
                if world.in_junction(&zone) || paths.iter().any(|p| world.parked_in_the_way(car, p, size)) {
                    continue;
                }
                return Some(vec![Task::Manoeuvre { zone, paths, leaving: false }, Task::Replan]);
            }
        }
    }
    None
}

/// A driver standing with no plan and no room to turn round (in a junction, beside parked
/// cars) backs straight up the way they came, a few metres where that is clear, and plans again
/// from there.
pub fn back_off(world: &World, car: usize) -> Option<Vec<Task>> {
    let a = &world.agents[car];
    if a.speed.abs() > 0.05 {
        return None;
    }
    let travel = Pose { x: a.x, y: a.y, theta: a.heading + PI };
    [6.0, 4.0, 2.5].into_iter().find_map(|length| {
        let path = Path::from_pieces(travel, &[Piece { length, curvature: 0.0 }], true);
        let clear = path.footprints(grow(a.size), 0.5).all(|f| !world.collides(car, &f, true));
        clear.then(|| vec![Task::Follow(path, BACK_OFF_SPEED), Task::Wait(1.0), Task::Replan])
    })
}

/// For a searching driver with no plan: pull up straight ahead at the comfortable braking rate
/// (not at once; harder where the aisle ends sooner), wait `seconds` and plan again.
pub fn pull_up(agent: &super::world::Agent, seconds: f64) -> Vec<Task> {
    let v = agent.speed.abs();
    let mut tasks = Vec::new();
    if v > 0.05 {
        let theta = agent.heading + if agent.speed < 0.0 { PI } else { 0.0 };
        let pose = Pose { x: agent.x, y: agent.y, theta };
        // Along an aisle, the aisle's end bounds the stop; on a column nothing does here.
        let room = match theta.cos() {
            c if c > 0.7 => AISLE_EAST_END - agent.x,
            c if c < -0.7 => agent.x - crate::lot::COLUMN_X[0],
            _ => f64::INFINITY,
        };
        let length = (v * v / (2.0 * agent.style.brake) + 0.3).min(room.max(0.3));
        tasks.push(Task::Follow(Path::from_pieces(pose, &[Piece { length, curvature: 0.0 }], agent.speed < 0.0), f64::INFINITY));
    }
    tasks.extend([Task::Wait(seconds), Task::Replan]);
    tasks
}

/// Where vehicle `car` stands on the graph (on the aisle nearest to it), to plan again from there.
pub fn start_of(world: &World, car: usize) -> Option<Start> {
    let a = &world.agents[car];
    let aisle = (0..AISLE_Y.len()).min_by(|&p, &q| (AISLE_Y[p] - a.y).abs().total_cmp(&(AISLE_Y[q] - a.y).abs()))?;
    let point = [a.x, AISLE_Y[aisle]];
    let edge = world.roads.aisle_edge(aisle, a.x.clamp(crate::lot::COLUMN_X[0], crate::lot::AISLE_EAST_END));
    let next = if a.heading.cos() > 0.0 { edge.b } else { edge.a };
    Some(Start { point, next, edge: Some(edge), at: Some([a.x, a.y]) })
}
