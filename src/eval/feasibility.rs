//! Whether predicted vehicle futures could be driven (the paper's claim of kinematically feasible,
//! map-respecting modes), counted per mode:
//! - map: the vehicle's box, carried along the mode (turned along its motion, the current heading
//!   kept while it stands, reversing kept as reversing), overlaps a hard polyline (a parked car's
//!   outline, a curb) of the sample at any future step;
//! - kinematics: at any step ‖a‖ > μg (from the current velocity: the first step's
//!   2·(p₁ − v₀·dt)/dt², then every second difference), or the path turns tighter than
//!   [`MAX_CURVATURE`] between two steps that each move more than [`CURVE_STEP`] (slower, a
//!   tracker's jitter would pass for steering).
//!
//! A box turns with the motion only over steps longer than [`HEADING_STEP`], so that jitter does
//! not spin a standing vehicle into its neighbours.
//!
//! The same figures for the ground truth are the floor that tracking noise and the map's own
//! accuracy set. Hard pieces are taken as open polylines.

use crate::model::kinematics::{G, MU};
use crate::scene::geometry::{Point, rectangle};
use serde::Serialize;

/// The tightest turn counted as drivable, 1/m: a radius of 3.5 m, below any car's turning circle.
pub const MAX_CURVATURE: f64 = 1.0 / 3.5;
/// Steps shorter than this (metres) carry no heading.
pub const HEADING_STEP: f64 = 0.3;
/// Steps shorter than this (metres) are not judged for curvature.
pub const CURVE_STEP: f64 = 1.0;
/// Slack on μg for the rounding of recorded positions, m/s².
const SLACK: f64 = 0.05;

/// The boxes of an agent of `size` along `points` (T steps), starting from `heading`.
pub fn footprints(points: &[[f32; 2]], size: [f32; 2], heading: f64, from: Point) -> Vec<[Point; 4]> {
    let (mut h, mut last) = (heading, from);
    points
        .iter()
        .map(|p| {
            let p = [p[0] as f64, p[1] as f64];
            let (dx, dy) = (p[0] - last[0], p[1] - last[1]);
            if dx.hypot(dy) > HEADING_STEP {
                let motion = dy.atan2(dx);
                // Moving against the body's heading is reversing: the body keeps its way round.
                h = if (motion - h).cos() < 0.0 { motion + std::f64::consts::PI } else { motion };
                last = p;
            }
            rectangle(p[0], p[1], h, size[0] as f64, size[1] as f64)
        })
        .collect()
}

fn segment_meets_box(a: Point, b: Point, f: &[Point; 4]) -> bool {
    let cross = |o: Point, p: Point, q: Point| (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0]);
    let inside = |p: Point| {
        let s: Vec<f64> = (0..4).map(|k| cross(f[k], f[(k + 1) % 4], p)).collect();
        s.iter().all(|v| *v >= 0.0) || s.iter().all(|v| *v <= 0.0)
    };
    let crosses = |c: Point, d: Point| {
        let (d1, d2) = (cross(a, b, c), cross(a, b, d));
        let (d3, d4) = (cross(c, d, a), cross(c, d, b));
        d1 * d2 < 0.0 && d3 * d4 < 0.0
    };
    inside(a) || inside(b) || (0..4).any(|k| crosses(f[k], f[(k + 1) % 4]))
}

/// Whether any of `boxes` meets any of the polylines `hard`.
pub fn hits_hard(boxes: &[[Point; 4]], hard: &[Vec<[f32; 2]>]) -> bool {
    let pt = |p: &[f32; 2]| [p[0] as f64, p[1] as f64];
    boxes.iter().any(|f| {
        let (lo, hi) = f.iter().fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), p| {
            ([lo[0].min(p[0]), lo[1].min(p[1])], [hi[0].max(p[0]), hi[1].max(p[1])])
        });
        hard.iter().any(|line| {
            line.windows(2).any(|w| {
                let (a, b) = (pt(&w[0]), pt(&w[1]));
                let out = a[0].max(b[0]) < lo[0] || a[0].min(b[0]) > hi[0] || a[1].max(b[1]) < lo[1] || a[1].min(b[1]) > hi[1];
                !out && segment_meets_box(a, b, f)
            })
        })
    })
}

/// Whether `points` (from `from` with velocity `v0`, steps of `dt`) ever accelerate beyond μg or
/// turn tighter than [`MAX_CURVATURE`].
pub fn beyond_limits(points: &[[f32; 2]], from: Point, v0: Point, dt: f64) -> bool {
    let mut path = vec![from];
    path.extend(points.iter().map(|p| [p[0] as f64, p[1] as f64]));
    let limit = MU * G + SLACK;
    let first = path.get(1).is_some_and(|p1| {
        let a = [2.0 * (p1[0] - from[0] - v0[0] * dt) / (dt * dt), 2.0 * (p1[1] - from[1] - v0[1] * dt) / (dt * dt)];
        a[0].hypot(a[1]) > limit
    });
    let later = path.windows(3).any(|w| {
        let (d1, d2) = ([w[1][0] - w[0][0], w[1][1] - w[0][1]], [w[2][0] - w[1][0], w[2][1] - w[1][1]]);
        let a = [(d2[0] - d1[0]) / (dt * dt), (d2[1] - d1[1]) / (dt * dt)];
        let (l1, l2) = (d1[0].hypot(d1[1]), d2[0].hypot(d2[1]));
        let turn = (d1[0] * d2[1] - d1[1] * d2[0]).atan2(d1[0] * d2[0] + d1[1] * d2[1]).abs();
        a[0].hypot(a[1]) > limit || (l1 > CURVE_STEP && l2 > CURVE_STEP && turn / ((l1 + l2) / 2.0) > MAX_CURVATURE)
    });
    first || later
}

/// Counts over vehicle modes and their ground truths.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Feasibility {
    modes: usize,
    modes_off_map: usize,
    modes_beyond_limits: usize,
    truths: usize,
    truths_off_map: usize,
    truths_beyond_limits: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FeasibilitySummary {
    pub modes: usize,
    /// Share of vehicle modes whose box meets a hard polyline, percent.
    pub off_map: f64,
    /// Share of vehicle modes beyond ‖a‖ ≤ μg or the curvature limit, percent.
    pub beyond_limits: f64,
    pub truths: usize,
    /// The same shares for the ground truth (the floor), percent.
    pub truth_off_map: f64,
    pub truth_beyond_limits: f64,
}

/// A scored vehicle: its size, current pose and velocity (ego frame), the sample's hard
/// polylines, the step.
pub struct Vehicle<'a> {
    pub size: [f32; 2],
    pub position: Point,
    pub heading: f64,
    pub velocity: Point,
    pub hard: &'a [Vec<[f32; 2]>],
    pub dt: f64,
}

impl Feasibility {
    pub fn add(&mut self, v: &Vehicle, modes: &[Vec<[f32; 2]>], truth: &[[f32; 2]]) {
        let judge = |points: &[[f32; 2]]| {
            let boxes = footprints(points, v.size, v.heading, v.position);
            (hits_hard(&boxes, v.hard), beyond_limits(points, v.position, v.velocity, v.dt))
        };
        for m in modes {
            let (off, beyond) = judge(m);
            self.modes += 1;
            self.modes_off_map += off as usize;
            self.modes_beyond_limits += beyond as usize;
        }
        let (off, beyond) = judge(truth);
        self.truths += 1;
        self.truths_off_map += off as usize;
        self.truths_beyond_limits += beyond as usize;
    }

    pub fn merge(&mut self, o: &Feasibility) {
        self.modes += o.modes;
        self.modes_off_map += o.modes_off_map;
        self.modes_beyond_limits += o.modes_beyond_limits;
        self.truths += o.truths;
        self.truths_off_map += o.truths_off_map;
        self.truths_beyond_limits += o.truths_beyond_limits;
    }

    pub fn summary(&self) -> Option<FeasibilitySummary> {
        let pct = |n: usize, of: usize| 100.0 * n as f64 / of.max(1) as f64;
        (self.modes > 0).then(|| FeasibilitySummary {
            modes: self.modes,
            off_map: pct(self.modes_off_map, self.modes),
            beyond_limits: pct(self.modes_beyond_limits, self.modes),
            truths: self.truths,
            truth_off_map: pct(self.truths_off_map, self.truths),
            truth_beyond_limits: pct(self.truths_beyond_limits, self.truths),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_made_cases() {
        // A curb across the road 10 m ahead: a mode through it is off the map, one stopping 5 m
        // short is not.
        let curb = vec![vec![[10.0f32, -5.0], [10.0, 5.0]]];
        let through: Vec<[f32; 2]> = (1..=10).map(|k| [2.0 * k as f32, 0.0]).collect();
        let short: Vec<[f32; 2]> = (1..=10).map(|k| [0.5 * k as f32, 0.0]).collect();
        let size = [4.5, 1.8];
        let boxes = |p: &[[f32; 2]]| footprints(p, size, 0.0, [0.0, 0.0]);
        assert!(hits_hard(&boxes(&through), &curb));
        assert!(!hits_hard(&boxes(&short), &curb));
        // 2 m per 0.4 s step from standing: the first step asks 2·0.8/0.16 = 25 m/s² > μg.
        assert!(beyond_limits(&through, [0.0, 0.0], [0.0, 0.0], 0.4));
        // The same from 5 m/s is uniform motion: within every limit.
        assert!(!beyond_limits(&through, [0.0, 0.0], [5.0, 0.0], 0.4));
        // A right angle after 2 m: curvature (π/2) / 2 m ≈ 0.79 /m > 1/3.5.
        let corner = [[2.0f32, 0.0], [2.0, 2.0]];
        assert!(!beyond_limits(&[[0.5f32, 0.0], [0.5, 0.5]], [0.0, 0.0], [1.25, 0.0], 0.4), "too slow to judge");
        assert!(beyond_limits(&corner, [0.0, 0.0], [5.0, 0.0], 0.4));
        // Reversing keeps the body's heading: a box 2 m behind, turned the same way.
        let back = footprints(&[[-2.0, 0.0]], size, 0.0, [0.0, 0.0]);
        assert!((back[0][0][1] - back[0][1][1]).abs() < 1e-9, "still aligned with x");
        let mut f = Feasibility::default();
        let v = Vehicle { size, position: [0.0, 0.0], heading: 0.0, velocity: [5.0, 0.0], hard: &curb, dt: 0.4 };
        f.add(&v, &[through.clone(), short.clone()], &short);
        let s = f.summary().unwrap();
        // `short` from 5 m/s decelerates at 2·(0.5 − 2)/0.16 ≈ 19 m/s² in the first step.
        assert_eq!((s.modes, s.off_map, s.beyond_limits, s.truth_off_map, s.truth_beyond_limits), (2, 50.0, 50.0, 0.0, 100.0));
    }
}
