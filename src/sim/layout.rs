//! Who is parked where when a recording starts. One layout is the real one of DLP recording
//! DJI_0012 (its 203 parked vehicles); the others are random, with occupancy and vehicle sizes
//! drawn around what that recording shows.

use crate::lot::{self, Stall};
use crate::scene::geometry::{Point, rectangle, rectangles_overlap};
use crate::scene::{AgentType, Obstacle};
use rand::Rng;
use rand_distr::{Distribution, Normal};

pub struct Layout {
    pub obstacles: Vec<Obstacle>,
    /// Per stall of [`lot::stalls`]: taken by an obstacle.
    pub taken: Vec<bool>,
}

fn stall_outline(s: &Stall, shrink: f64) -> [Point; 4] {
    rectangle(s.center[0], s.center[1], s.heading_in, s.depth - 2.0 * shrink, s.width - 2.0 * shrink)
}

impl Layout {
    /// The parked vehicles of DJI_0012; a stall is taken when one of them covers part of it.
    pub fn dji_0012(stalls: &[Stall]) -> Layout {
        let obstacles = lot::dji_0012_obstacles();
        let taken =
            stalls.iter().map(|s| obstacles.iter().any(|o| rectangles_overlap(&o.outline(), &stall_outline(s, 0.4)))).collect();
        Layout { obstacles, taken }
    }

    /// A random share (25–75 %) of the stalls holds a parked vehicle.
    pub fn random(stalls: &[Stall], rng: &mut impl Rng) -> Layout {
        let share = rng.random_range(0.25..0.75);
        let mut taken = vec![false; stalls.len()];
        let mut obstacles = Vec::new();
        for (i, s) in stalls.iter().enumerate() {
            if rng.random::<f64>() < share {
                let (agent_type, size) = vehicle_type_and_size(s, rng);
                let jitter = Normal::new(0.0, 0.08).expect("valid normal");
                let forward = rng.random::<bool>();
                let [x, y] = s.center;
                let heading = s.heading_in + if forward { 0.0 } else { std::f64::consts::PI } + jitter.sample(rng) * 0.4;
                let (dx, dy) = (s.heading_in.cos(), s.heading_in.sin());
                let side = jitter.sample(rng).clamp(-0.15, 0.15);
                obstacles.push(Obstacle { agent_type, size, x: x - dy * side, y: y + dx * side, heading });
                taken[i] = true;
            }
        }
        Layout { obstacles, taken }
    }
}

/// A vehicle type and [length, width] that fit stall `s`, in the mix of DJI_0012 (mostly cars).
pub fn vehicle_type_and_size(s: &Stall, rng: &mut impl Rng) -> (AgentType, [f64; 2]) {
    let medium = rng.random::<f64>() < 0.05;
    let (t, l, w): (AgentType, f64, f64) =
        if medium { (AgentType::MediumVehicle, 5.3, 2.2) } else { (AgentType::Car, 4.6, 1.95) };
    let length = Normal::new(l, 0.25).expect("valid normal").sample(rng).clamp(3.9, s.depth - 0.1);
    let width = Normal::new(w, 0.1).expect("valid normal").sample(rng).clamp(1.7, s.width - 0.45);
    (t, [length, width])
}
