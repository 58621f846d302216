//! The lot's circulation graph, built from the aisle and column centre lines of [`crate::lot`]:
//! junctions, the entrance road, the dead-end aisle ends and (for pedestrians only) the lot edges.
//! Routes are shortest paths with per-agent random edge costs, so agents going to the same place
//! do not all take the same way; lanes are the centre lines offset to the right of travel.

use crate::lot::{AISLE_EAST_END, AISLE_Y, COLUMN_X, ENTRANCE_X, SIZE};
use crate::scene::geometry::Point;
use rand::Rng;

/// Where vehicles appear and disappear: just outside the north edge, on the entrance road.
pub const GATE_Y: f64 = 82.0;

pub struct Roads {
    pub points: Vec<Point>,
    /// Undirected edges (a, b, pedestrians only).
    edges: Vec<(usize, usize, bool)>,
    pub gate: usize,
    /// Pedestrian entry and exit points: the gate and the lot edges.
    pub edge_exits: Vec<usize>,
}

/// An aisle edge, from its west node `a` to its east node `b`.
#[derive(Clone, Copy, Debug)]
pub struct OnEdge {
    pub a: usize,
    pub b: usize,
}

impl Roads {
    pub fn new() -> Roads {
        let mut points = Vec::new();
        let mut node = |p: Point| {
            points.push(p);
            points.len() - 1
        };
        let c1: Vec<usize> = AISLE_Y.iter().map(|&y| node([COLUMN_X[0], y])).collect();
        let c2: Vec<usize> = AISLE_Y.iter().map(|&y| node([COLUMN_X[1], y])).collect();
        let east: Vec<usize> = AISLE_Y.iter().map(|&y| node([AISLE_EAST_END, y])).collect();
        let junction = node([ENTRANCE_X, AISLE_Y[0]]);
        let gate = node([ENTRANCE_X, GATE_Y]);
        let west_exits: Vec<usize> = AISLE_Y.iter().map(|&y| node([0.8, y])).collect();
        let east_exits: Vec<usize> = AISLE_Y.iter().map(|&y| node([SIZE[0] - 0.8, y])).collect();
        let south_exits = [node([COLUMN_X[0], 0.8]), node([COLUMN_X[1], 0.8])];

        let mut edges = vec![(c1[0], junction, false), (junction, c2[0], false), (junction, gate, false)];
        for k in 0..AISLE_Y.len() {
            if k > 0 {
                edges.push((c1[k - 1], c1[k], false));
                edges.push((c2[k - 1], c2[k], false));
                edges.push((c1[k], c2[k], false));
            }
            edges.push((c2[k], east[k], false));
            edges.push((west_exits[k], c1[k], true));
            edges.push((east[k], east_exits[k], true));
        }
        edges.push((south_exits[0], c1[3], true));
        edges.push((south_exits[1], c2[3], true));
        let mut edge_exits = vec![gate];
        edge_exits.extend(west_exits.iter().chain(&east_exits).chain(&south_exits));
        Roads { points, edges, gate, edge_exits }
    }

    /// A node that vehicles can only leave the way they came (the east ends of the aisles).
    pub fn dead_end(&self, n: usize) -> bool {
        n != self.gate && self.edges.iter().filter(|(a, b, ped)| !ped && (*a == n || *b == n)).count() == 1
    }

    /// The vehicle edge of aisle `aisle` that passes `x`.
    pub fn aisle_edge(&self, aisle: usize, x: f64) -> OnEdge {
        let y = AISLE_Y[aisle];
        let on_aisle = |i: usize| (self.points[i][1] - y).abs() < 1e-9;
        self.edges
            .iter()
            .filter(|(a, b, ped)| !ped && on_aisle(*a) && on_aisle(*b))
            .map(|&(a, b, _)| if self.points[a][0] <= self.points[b][0] { OnEdge { a, b } } else { OnEdge { a: b, b: a } })
            .find(|e| self.points[e.a][0] <= x && x <= self.points[e.b][0])
            .expect("every stall lies along an aisle edge")
    }

    /// Shortest route from node `from` to node `to` (node list), with edge lengths multiplied by
    /// random factors in [1, 1 + `jitter`]; `pedestrian` allows the footpath edges. A vehicle
    /// that reached `from` from node `came` does not turn back to it at once: it drives on and
    /// round the block instead.
    pub fn route(
        &self,
        from: usize,
        to: usize,
        came: Option<usize>,
        pedestrian: bool,
        jitter: f64,
        rng: &mut impl Rng,
    ) -> Vec<usize> {
        let n = self.points.len();
        let cost: Vec<f64> = self.edges.iter().map(|_| 1.0 + jitter * rng.random::<f64>()).collect();
        let (mut dist, mut prev, mut done) = (vec![f64::INFINITY; n], vec![usize::MAX; n], vec![false; n]);
        dist[from] = 0.0;
        while let Some(u) = (0..n).filter(|&i| !done[i] && dist[i].is_finite()).min_by(|&i, &j| dist[i].total_cmp(&dist[j])) {
            done[u] = true;
            for (e, &(a, b, ped)) in self.edges.iter().enumerate() {
                let v = match (a == u, b == u) {
                    (true, _) => b,
                    (_, true) => a,
                    _ => continue,
                };
                if (ped && !pedestrian) || (u == from && Some(v) == came) {
                    continue;
                }
                let d = dist[u] + cost[e] * crate::scene::geometry::distance(self.points[u], self.points[v]);
                if d < dist[v] {
                    (dist[v], prev[v]) = (d, u);
                }
            }
        }
        let mut path = vec![to];
        while let Some(&last) = path.last()
            && last != from
        {
            if prev[last] == usize::MAX {
                return Vec::new();
            }
            path.push(prev[last]);
        }
        path.reverse();
        path
    }
}

/// Offsets a polyline to the right of its direction of travel, segment i by `offset(a, b)`, joining
/// the offset segments where they intersect.
pub fn offset_right(points: &[Point], offset: impl Fn(Point, Point) -> f64) -> Vec<Point> {
    let mut points = points.to_vec();
    points.dedup_by(|b, a| crate::scene::geometry::distance(*a, *b) < 1e-6);
    let normal = |a: Point, b: Point| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let l = dx.hypot(dy).max(1e-9);
        [dy / l, -dx / l]
    };
    (0..points.len())
        .map(|i| {
            let incoming = (i > 0).then(|| (normal(points[i - 1], points[i]), offset(points[i - 1], points[i])));
            let outgoing = (i + 1 < points.len()).then(|| (normal(points[i], points[i + 1]), offset(points[i], points[i + 1])));
            let v = match (incoming, outgoing) {
                (Some((n1, o1)), Some((n2, o2))) => {
                    // Solve n1·v = o1, n2·v = o2; parallel segments keep the first offset.
                    let det = n1[0] * n2[1] - n1[1] * n2[0];
                    if det.abs() < 1e-6 {
                        [n1[0] * o1, n1[1] * o1]
                    } else {
                        [(o1 * n2[1] - n1[1] * o2) / det, (n1[0] * o2 - o1 * n2[0]) / det]
                    }
                }
                (Some((n, o)), None) | (None, Some((n, o))) => [n[0] * o, n[1] * o],
                (None, None) => [0.0, 0.0],
            };
            [points[i][0] + v[0], points[i][1] + v[1]]
        })
        .collect()
}

/// Whether a polyline doubles back on itself somewhere (a turn sharper than 120°).
pub fn has_u_turn(points: &[Point]) -> bool {
    points.windows(3).any(|w| {
        let (a, b) = ([w[1][0] - w[0][0], w[1][1] - w[0][1]], [w[2][0] - w[1][0], w[2][1] - w[1][1]]);
        let (la, lb) = (a[0].hypot(a[1]), b[0].hypot(b[1]));
        la > 1e-6 && lb > 1e-6 && (a[0] * b[0] + a[1] * b[1]) / (la * lb) < -0.5
    })
}
