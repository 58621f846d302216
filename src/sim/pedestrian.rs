//! Pedestrians' walks: from a lot edge or the entrance to a parked car (a driver coming back), from
//! a car to an edge (a driver who has parked), or across the lot. They walk beside the aisles,
//! each at their own distance from the lane and weaving a little, cut corners in curves, cross
//! to and from their car diagonally across the aisle, squeeze out between parked cars from the
//! driver's door where there is room, and keep clear of parked vehicles.

use super::path::Path;
use super::roads::offset_right;
use super::world::World;
use crate::lot::{AISLE_Y, COLUMN_X, ENTRANCE_X, Stall};
use crate::scene::geometry::{Point, rectangle, rectangles_overlap};
use rand::Rng;

/// Footpaths run this far from the aisle centre lines (less in the narrow west column).
const WALK_OFFSET: f64 = 2.95;
const WALK_OFFSET_WEST: f64 = 2.6;
/// Along the entrance road pedestrians keep to its sidewalks, clear of both lanes.
const WALK_OFFSET_ENTRANCE: f64 = 4.7;

#[derive(Clone, Copy, Debug)]
pub enum Place {
    Node(usize),
    Stall(usize),
}

/// Just in front of a stall, on its aisle.
fn in_front(stall: &Stall) -> Point {
    let m = stall.mouth();
    [m[0] - stall.heading_in.cos() * 0.5, m[1] - stall.heading_in.sin() * 0.5]
}

/// Beside the middle of a stall, where a driver gets in or out between parked cars, when there is
/// room there (for either door).
fn at_door(world: &World, stall: &Stall) -> Option<Point> {
    let (sn, cs) = stall.heading_in.sin_cos();
    let reach = stall.width / 2.0 + 0.45;
    [1.0, -1.0].into_iter().map(|side| [stall.center[0] - sn * reach * side, stall.center[1] + cs * reach * side]).find(|p| {
        let f = rectangle(p[0], p[1], stall.heading_in, 0.7, 0.6);
        !world.statics.hits(&f) && !world.agents.iter().any(|a| a.active && a.parked && rectangles_overlap(&f, &a.footprint()))
    })
}

/// A place's point, its centre-line point and the graph nodes it connects to.
fn attach(world: &World, place: Place) -> (Point, Point, Vec<usize>) {
    match place {
        Place::Node(n) => (world.roads.points[n], world.roads.points[n], vec![n]),
        Place::Stall(s) => {
            let stall = &world.stalls[s];
            let edge = world.roads.aisle_edge(stall.aisle, stall.center[0]);
            (in_front(stall), [stall.center[0], AISLE_Y[stall.aisle]], vec![edge.a, edge.b])
        }
    }
}

/// Where a walk from `place` begins.
pub fn start_of(world: &World, place: Place) -> Point {
    attach(world, place).0
}

/// A walk from `from` to `to`, `lateral` metres off the usual footpath line, or none when the
/// graph does not connect them.
pub fn plan_walk(world: &World, from: Place, to: Place, lateral: f64, rng: &mut impl Rng) -> Option<Path> {
    let (p0, c0, n0) = attach(world, from);
    let (p1, c1, n1) = attach(world, to);
    let same_edge = matches!((from, to), (Place::Stall(_), Place::Stall(_))) && n0 == n1;
    let centre = if same_edge {
        vec![c0, c1]
    } else {
        let jitter: f64 = 0.3;
        let mut best: Option<(f64, Vec<Point>)> = None;
        for &a in &n0 {
            for &b in &n1 {
                let route = world.roads.route(a, b, None, true, jitter, rng);
                if route.is_empty() {
                    continue;
                }
                let mut line = vec![c0];
                line.extend(route.iter().map(|&n| world.roads.points[n]));
                line.push(c1);
                let len = crate::scene::geometry::polyline_length(&line, false);
                if best.as_ref().is_none_or(|(l, _)| len < *l) {
                    best = Some((len, line));
                }
            }
        }
        best?.1
    };
    let along = |a: Point, b: Point, x: f64| (a[0] - x).abs() < 0.5 && (b[0] - x).abs() < 0.5;
    let line = offset_right(&centre, |a, b| {
        if along(a, b, COLUMN_X[0]) {
            WALK_OFFSET_WEST
        } else if along(a, b, ENTRANCE_X) && a[1].min(b[1]) > AISLE_Y[0] - 1.0 {
            WALK_OFFSET_ENTRANCE + 0.3 * lateral
        } else {
            (WALK_OFFSET + lateral).max(1.8)
        }
    });
    // Corners cut in a curve, and a gentle weave.
    let smooth = Path::through(&line, rng.random_range(1.0..5.0));
    let (amplitude, wavelength, phase) = (rng.random_range(0.0..0.2), rng.random_range(12.0..30.0), rng.random_range(0.0..6.3));
    let mut points: Vec<Point> = sample_every(&smooth, 0.4)
        .into_iter()
        .map(|(s, q)| {
            let w = amplitude * (s / wavelength * std::f64::consts::TAU + phase).sin();
            [q.x - q.theta.sin() * w, q.y + q.theta.cos() * w]
        })
        .collect();
    // To and from a car: straight across the aisle, leaving or joining the footpath some metres
    // before it (a diagonal crossing), from the door where there is room.
    // From and to a lot edge or the entrance: on the footpath itself.
    if let Place::Stall(_) = to {
        cut_towards(&mut points, p1, rng.random_range(3.0..10.0));
    }
    if let Place::Stall(_) = from {
        points.reverse();
        cut_towards(&mut points, p0, rng.random_range(3.0..10.0));
        points.reverse();
    }
    let mut points = keep_clear(world, &densify(&points, 0.4));
    for (place, front) in [(from, true), (to, false)] {
        if let Place::Stall(s) = place
            && let Some(door) = at_door(world, &world.stalls[s])
        {
            if front { points.insert(0, door) } else { points.push(door) }
        }
    }
    Some(Path::through(&points, 0.3))
}

/// Points along `path` every `step` metres, with their arc length.
fn sample_every(path: &Path, step: f64) -> Vec<(f64, super::path::Pose)> {
    let n = (path.length() / step).ceil().max(1.0) as usize;
    (0..=n).map(|k| path.length() * k as f64 / n as f64).map(|s| (s, path.pose(s))).collect()
}

/// Drops the last points of `points` that lie within `reach` metres of walking before the end,
/// then heads straight for `target`.
fn cut_towards(points: &mut Vec<Point>, target: Point, reach: f64) {
    let mut walked = 0.0;
    while points.len() > 2 {
        let n = points.len();
        walked += crate::scene::geometry::distance(points[n - 1], points[n - 2]);
        if walked > reach {
            break;
        }
        points.pop();
    }
    points.push(target);
}

fn densify(points: &[Point], step: f64) -> Vec<Point> {
    let mut out = vec![points[0]];
    for w in points.windows(2) {
        let n = (crate::scene::geometry::distance(w[0], w[1]) / step).ceil().max(1.0) as usize;
        out.extend((1..=n).map(|k| {
            let t = k as f64 / n as f64;
            [w[0][0] + t * (w[1][0] - w[0][0]), w[0][1] + t * (w[1][1] - w[0][1])]
        }));
    }
    out
}

/// Moves each point of a walk sideways (up to 2.5 m) out of parked vehicles and curbs.
fn keep_clear(world: &World, points: &[Point]) -> Vec<Point> {
    let parked: Vec<[Point; 4]> = world.agents.iter().filter(|a| a.active && a.parked).map(|a| a.footprint()).collect();
    let blocked = |p: Point| {
        // Wide enough for a 0.6 m body turned any way.
        let f = rectangle(p[0], p[1], 0.0, 0.9, 0.9);
        world.statics.hits(&f) || parked.iter().any(|o| rectangles_overlap(&f, o))
    };
    let n = points.len();
    (0..n)
        .map(|i| {
            let p = points[i];
            let (a, b) = (points[i.saturating_sub(1)], points[(i + 1).min(n - 1)]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let l = dx.hypot(dy).max(1e-9);
            let normal = [-dy / l, dx / l];
            (0..=25)
                .flat_map(|k| [k as f64 * 0.1, -(k as f64) * 0.1])
                .map(|d| [p[0] + normal[0] * d, p[1] + normal[1] * d])
                .find(|q| !blocked(*q))
                .unwrap_or(p)
        })
        .collect()
}
