//! Paths of bounded curvature that agents move along: sequences of straight and circular pieces,
//! sampled densely. A vehicle that moves along such a path at speed v with curvature κ is the
//! kinematic bicycle model steered at δ = atan(wheelbase · κ); building every path from pieces with
//! |κ| ≤ κ_max is what enforces the steering limit.

use crate::scene::geometry::{Point, rectangle, rectangles_overlap};

/// Longest step between stored samples, metres.
const MAX_STEP: f64 = 0.1;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    /// Direction of travel along the path (for a reversing vehicle its heading is this + π).
    pub theta: f64,
}

/// One piece: `length` metres at constant curvature (1/m, positive turns left).
#[derive(Clone, Copy, Debug)]
pub struct Piece {
    pub length: f64,
    pub curvature: f64,
}

#[derive(Clone, Copy, Debug)]
struct Sample {
    s: f64,
    pose: Pose,
    curvature: f64,
    /// The sine and cosine of the pose's direction, kept because every pose between this sample
    /// and the next needs them (the look-aheads ask for thousands a frame).
    sin: f64,
    cos: f64,
}

impl Sample {
    fn new(s: f64, pose: Pose, curvature: f64) -> Sample {
        Sample { s, pose, curvature, sin: pose.theta.sin(), cos: pose.theta.cos() }
    }
}

#[derive(Clone, Debug)]
pub struct Path {
    samples: Vec<Sample>,
    /// Driven backwards: the agent's heading is opposite to the direction of travel.
    pub reverse: bool,
}

/// The pose `ds` on from sample `a` along a piece of constant `curvature`.
fn advance(a: &Sample, curvature: f64, ds: f64) -> Pose {
    let p = a.pose;
    if curvature.abs() < 1e-9 {
        return Pose { x: p.x + ds * a.cos, y: p.y + ds * a.sin, theta: p.theta };
    }
    let theta = p.theta + curvature * ds;
    Pose { x: p.x + (theta.sin() - a.sin) / curvature, y: p.y + (a.cos - theta.cos()) / curvature, theta }
}

impl Path {
    /// Integrates `pieces` from `start`.
    pub fn from_pieces(start: Pose, pieces: &[Piece], reverse: bool) -> Path {
        let mut samples = vec![Sample::new(0.0, start, pieces.first().map_or(0.0, |p| p.curvature))];
        let (mut last, mut s) = (samples[0], 0.0);
        for piece in pieces.iter().filter(|p| p.length > 1e-9) {
            let n = (piece.length / MAX_STEP).ceil() as usize;
            let ds = piece.length / n as f64;
            for _ in 0..n {
                s += ds;
                last = Sample::new(s, advance(&last, piece.curvature, ds), piece.curvature);
                samples.push(last);
            }
        }
        Path { samples, reverse }
    }

    /// A path through `points` whose corners are rounded by arcs of `radius` (smaller where the
    /// adjacent segments are too short to hold the arc).
    pub fn through(points: &[Point], radius: f64) -> Path {
        let dir = |a: Point, b: Point| (b[1] - a[1]).atan2(b[0] - a[0]);
        let len = |a: Point, b: Point| (b[0] - a[0]).hypot(b[1] - a[1]);
        let pts: Vec<Point> = points.iter().copied().fold(Vec::new(), |mut v, p| {
            if v.last().is_none_or(|q: &Point| len(*q, p) > 1e-6) {
                v.push(p);
            }
            v
        });
        if pts.len() < 2 {
            let p = pts.first().copied().unwrap_or([0.0, 0.0]);
            return Path::from_pieces(Pose { x: p[0], y: p[1], theta: 0.0 }, &[], false);
        }
        let mut pieces = Vec::new();
        // Tangent length used at the end of the previous segment.
        let mut used = 0.0;
        for i in 1..pts.len() {
            let seg = len(pts[i - 1], pts[i]);
            let mut cut = 0.0;
            let mut arc = None;
            if i + 1 < pts.len() {
                let turn = crate::scene::geometry::wrap_angle(dir(pts[i], pts[i + 1]) - dir(pts[i - 1], pts[i]));
                if turn.abs() > 1e-6 {
                    let half_tan = (turn.abs() / 2.0).tan();
                    // A segment between two corners is shared by them; the first and the last
                    // belong to one corner alone (a vehicle close to a corner can still turn).
                    let next = len(pts[i], pts[i + 1]);
                    let room = if i == 1 { seg } else { seg / 2.0 }.min(if i + 2 == pts.len() { next } else { next / 2.0 });
                    cut = (radius * half_tan).min(room);
                    let r = cut / half_tan;
                    arc = Some(Piece { length: r * turn.abs(), curvature: turn.signum() / r });
                }
            }
            pieces.push(Piece { length: (seg - used - cut).max(0.0), curvature: 0.0 });
            pieces.extend(arc);
            used = cut;
        }
        let start = Pose { x: pts[0][0], y: pts[0][1], theta: dir(pts[0], pts[1]) };
        Path::from_pieces(start, &pieces, false)
    }

    pub fn length(&self) -> f64 {
        self.samples.last().map_or(0.0, |s| s.s)
    }

    fn index(&self, s: f64) -> usize {
        self.samples.partition_point(|p| p.s <= s).saturating_sub(1).min(self.samples.len() - 1)
    }

    /// The pose at arc length `s` (clamped to the path).
    pub fn pose(&self, s: f64) -> Pose {
        let i = self.index(s.clamp(0.0, self.length()));
        let a = self.samples[i];
        if i + 1 == self.samples.len() {
            return a.pose;
        }
        advance(&a, self.samples[i + 1].curvature, s.clamp(0.0, self.length()) - a.s)
    }

    /// Curvature at `s` of the piece that starts there.
    pub fn curvature(&self, s: f64) -> f64 {
        let i = self.index(s);
        self.samples.get(i + 1).map_or(0.0, |p| p.curvature)
    }

    /// The agent's heading at `s`: the direction of travel, turned by π when reversing.
    pub fn heading(&self, s: f64) -> f64 {
        self.facing(self.pose(s).theta)
    }

    /// The agent's heading on a pose of this path whose direction is `theta`: for callers that
    /// already hold the pose (the look-aheads), which then need not find it again.
    pub fn facing(&self, theta: f64) -> f64 {
        if self.reverse { theta + std::f64::consts::PI } else { theta }
    }

    /// The largest |curvature| within [s, s + ahead].
    pub fn max_curvature(&self, s: f64, ahead: f64) -> f64 {
        let (i, j) = (self.index(s), self.index(s + ahead));
        self.samples[i..=j.min(self.samples.len() - 1)].iter().map(|p| p.curvature.abs()).fold(0.0, f64::max)
    }

    /// The same curve travelled from its end to its start, in the opposite gear.
    pub fn reversed(&self) -> Path {
        let total = self.length();
        let n = self.samples.len();
        let samples = (0..n)
            .map(|k| {
                let p = self.samples[n - 1 - k];
                // The piece leading to sample k is the piece that led away from it before.
                let curvature = if k == 0 { 0.0 } else { -self.samples[n - k].curvature };
                Sample::new(total - p.s, Pose { theta: p.pose.theta + std::f64::consts::PI, ..p.pose }, curvature)
            })
            .collect();
        Path { samples, reverse: !self.reverse }
    }

    /// The sub-path from the start to arc length `to`.
    pub fn head(&self, to: f64) -> Path {
        let i = self.index(to);
        let mut samples = self.samples[..=i].to_vec();
        if to > samples[i].s + 1e-9 {
            samples.push(Sample::new(to, self.pose(to), self.samples.get(i + 1).map_or(0.0, |p| p.curvature)));
        }
        Path { samples, reverse: self.reverse }
    }

    /// The sub-path from arc length `from` to the end.
    pub fn tail(&self, from: f64) -> Path {
        let start = self.pose(from);
        let i = self.index(from);
        let mut samples = vec![Sample::new(0.0, start, self.curvature(from))];
        samples.extend(self.samples[i + 1..].iter().map(|p| Sample { s: p.s - from, ..*p }));
        Path { samples, reverse: self.reverse }
    }

    /// Footprints of a `size` = [length, width] body along the path, every `step` metres.
    pub fn footprints(&self, size: [f64; 2], step: f64) -> impl Iterator<Item = [Point; 4]> + '_ {
        let n = (self.length() / step).ceil() as usize;
        (0..=n).map(move |k| {
            let s = (k as f64 * step).min(self.length());
            let p = self.pose(s);
            rectangle(p.x, p.y, self.facing(p.theta), size[0], size[1])
        })
    }
}

/// The circle through a rectangle's corners: its centre and radius.
pub fn circle(r: &[Point; 4]) -> (Point, f64) {
    let centre = [(r[0][0] + r[2][0]) / 2.0, (r[0][1] + r[2][1]) / 2.0];
    (centre, ((r[0][0] - r[2][0]).powi(2) + (r[0][1] - r[2][1]).powi(2)).sqrt() / 2.0)
}

/// A circle holding every corner of `rects` (so each of them whole), a little wider than it
/// need be so that rounding never leaves a corner out: a cheap test for a set of footprints.
pub fn enclosing(rects: &[[Point; 4]]) -> (Point, f64) {
    let corners = || rects.iter().flatten();
    let (lo, hi) = corners().fold(([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]), |(lo, hi), p| {
        ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])])
    });
    let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
    let radius = corners().map(|p| (p[0] - centre[0]).hypot(p[1] - centre[1])).fold(0.0, f64::max);
    (centre, radius + 1e-6)
}

/// Whether two circles meet. Squared, without libm's hypot (most of the simulator's time went
/// there), and with a little slack: only a cheap test before an exact one, it must never rule
/// out an overlap.
pub fn circles_meet((a, ra): (Point, f64), (b, rb): (Point, f64)) -> bool {
    let reach = ra + rb;
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) <= reach * reach * (1.0 + 1e-9) + 1e-12
}

/// A cheap test that two quadrilaterals may overlap: their bounding circles meet.
fn near(a: &[Point; 4], b: &[Point; 4]) -> bool {
    circles_meet(circle(a), circle(b))
}

/// Whether two footprints overlap: the cheap test first, then the exact one.
pub fn overlap(a: &[Point; 4], b: &[Point; 4]) -> bool {
    near(a, b) && rectangles_overlap(a, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_quarter_circle_ends_where_geometry_says() {
        let p = Path::from_pieces(
            Pose { x: 0.0, y: 0.0, theta: 0.0 },
            &[Piece { length: 5.0 * std::f64::consts::FRAC_PI_2, curvature: 0.2 }],
            false,
        );
        let end = p.pose(p.length());
        assert!((end.x - 5.0).abs() < 1e-9 && (end.y - 5.0).abs() < 1e-9);
    }

    #[test]
    fn rounded_corner_stays_within_the_radius_limit() {
        let p = Path::through(&[[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]], 5.0);
        assert!(p.max_curvature(0.0, p.length()) <= 0.2 + 1e-9);
        let end = p.pose(p.length());
        assert!((end.x - 20.0).abs() < 1e-6 && (end.y - 20.0).abs() < 1e-6, "{end:?}");
        let back = p.reversed();
        let start = back.pose(back.length());
        assert!(start.x.abs() < 1e-6 && start.y.abs() < 1e-6);
        assert!((back.pose(1.0).y - 19.0).abs() < 1e-6);
    }

    #[test]
    fn the_enclosing_circle_holds_every_footprint() {
        let p = Path::through(&[[0.0, 0.0], [20.0, 0.0], [20.0, 20.0]], 5.0);
        let claim: Vec<[Point; 4]> = p.footprints([4.8, 1.9], 0.2).collect();
        let (centre, radius) = enclosing(&claim);
        for corner in claim.iter().flatten() {
            assert!((corner[0] - centre[0]).hypot(corner[1] - centre[1]) <= radius, "{corner:?}");
        }
        // A footprint clear of the circle meets none of them, one inside it meets one.
        let far = rectangle(centre[0] + radius + 3.0, centre[1], 0.0, 4.8, 1.9);
        assert!(!circles_meet(circle(&far), (centre, radius)));
        let on = rectangle(20.0, 10.0, 0.0, 1.0, 1.0);
        assert!(circles_meet(circle(&on), (centre, radius)) && claim.iter().any(|c| near(&on, c)));
    }
}
