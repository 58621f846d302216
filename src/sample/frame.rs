//! The ego-centric frame of a sample (paper Sec. III-B): the origin at the ego vehicle's position
//! at the current time, the x axis along its heading. `to_ego` and `to_world` are exact inverses.

use crate::scene::geometry::{Point, wrap_angle};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct EgoFrame {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

impl EgoFrame {
    pub fn to_ego(&self, p: Point) -> Point {
        let (s, c) = self.heading.sin_cos();
        let (dx, dy) = (p[0] - self.x, p[1] - self.y);
        [c * dx + s * dy, -s * dx + c * dy]
    }

    pub fn to_world(&self, p: Point) -> Point {
        let (s, c) = self.heading.sin_cos();
        [self.x + c * p[0] - s * p[1], self.y + s * p[0] + c * p[1]]
    }

    /// A world direction (vector) in the ego frame.
    pub fn rotate_to_ego(&self, v: Point) -> Point {
        let (s, c) = self.heading.sin_cos();
        [c * v[0] + s * v[1], -s * v[0] + c * v[1]]
    }

    pub fn heading_to_ego(&self, h: f64) -> f64 {
        wrap_angle(h - self.heading)
    }

    pub fn heading_to_world(&self, h: f64) -> f64 {
        wrap_angle(h + self.heading)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn ego_transform_is_invertible() {
        let mut rng = crate::seeded::SeededRng::seed_from_u64(7);
        for _ in 0..10_000 {
            let frame = EgoFrame {
                x: rng.random_range(-200.0..200.0),
                y: rng.random_range(-200.0..200.0),
                heading: rng.random_range(-10.0..10.0),
            };
            let p = [rng.random_range(-300.0..300.0), rng.random_range(-300.0..300.0)];
            let back = frame.to_world(frame.to_ego(p));
            assert!((back[0] - p[0]).abs() < 1e-9 && (back[1] - p[1]).abs() < 1e-9, "{frame:?} {p:?} -> {back:?}");
            let h = rng.random_range(-10.0..10.0);
            let dh = wrap_angle(frame.heading_to_world(frame.heading_to_ego(h)) - h);
            assert!(dh.abs() < 1e-9);
        }
        // The ego's own position is the origin and its heading is zero.
        let frame = EgoFrame { x: 3.0, y: -4.0, heading: 1.0 };
        assert_eq!(frame.to_ego([3.0, -4.0]), [0.0, 0.0]);
        assert!(frame.heading_to_ego(1.0).abs() < 1e-12);
    }
}
