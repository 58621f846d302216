//! How each agent differs from the others: drawn once per agent from its own seeded stream, so
//! that a recording stays deterministic for a seed.
//! - Drivers: desired speed, how hard they speed up and brake, how far right of the aisle centre
//!   they keep, how far before a pedestrian they stop, how often they hesitate (slow down to a
//!   creep for a moment, as when reading the lot), a desired speed that drifts over time, and
//!   how long they wait, held up on the way to a stall, before trying another.
//! - Pedestrians: walking speed (log-normal around 1.25 m/s), a speed that drifts, how gently
//!   they start and stop, and how far from the aisle they walk.

use crate::seeded::SeededRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, LogNormal, Normal, StandardNormal};

#[derive(Clone, Debug)]
pub struct Style {
    /// Desired speed, m/s.
    pub cruise: f64,
    /// Speeding up and comfortable braking, m/s².
    pub accel: f64,
    pub brake: f64,
    /// Vehicles: lane offset right of the aisle centre. Pedestrians: offset of their footpath from
    /// its usual line. Metres.
    pub lateral: f64,
    /// Distance kept to whatever the agent stops for, metres.
    pub margin: f64,
    /// Hesitations per minute of driving (vehicles).
    pub hesitations_per_min: f64,
    /// Seconds a driver on the way to a stall stands held up before giving up on it and
    /// planning again (vehicles; pedestrians never).
    pub patience: f64,
    /// The desired speed's relative drift: standard deviation and correlation time (s).
    drift_sd: f64,
    drift_tau: f64,
    drift: f64,
    /// Seconds left of the current hesitation, and the share of the desired speed kept in it
    /// (zero: a full stop).
    pub hesitating: f64,
    creep: f64,
    rng: SeededRng,
}

impl Style {
    pub fn vehicle(rng: &mut impl Rng) -> Style {
        let mut own = SeededRng::seed_from_u64(rng.random());
        let cruise = Normal::new(5.0f64, 1.2).expect("valid normal").sample(&mut own).clamp(2.0, 8.0);
        Style {
            cruise,
            accel: own.random_range(0.8..2.0),
            brake: own.random_range(1.2..2.8),
            // Never so near the centre that a car's sweep at a junction reaches the opposite lane.
            lateral: Normal::new(1.45f64, 0.15).expect("valid normal").sample(&mut own).clamp(1.2, 1.8),
            margin: own.random_range(1.0..4.5),
            hesitations_per_min: own.random_range(4.0..10.0),
            patience: own.random_range(15.0..45.0),
            drift_sd: own.random_range(0.08..0.25),
            drift_tau: own.random_range(3.0..8.0),
            drift: 0.0,
            hesitating: 0.0,
            creep: 1.0,
            rng: own,
        }
    }

    pub fn pedestrian(rng: &mut impl Rng) -> Style {
        let mut own = SeededRng::seed_from_u64(rng.random());
        let cruise = LogNormal::new(1.1f64.ln(), 0.22).expect("valid log-normal").sample(&mut own).clamp(0.5, 2.2);
        Style {
            cruise,
            accel: own.random_range(0.4..1.0),
            brake: own.random_range(0.5..1.2),
            lateral: own.random_range(-0.9..0.9),
            margin: 0.0,
            hesitations_per_min: 0.0,
            patience: f64::INFINITY,
            drift_sd: own.random_range(0.03..0.10),
            drift_tau: own.random_range(3.0..8.0),
            drift: 0.0,
            hesitating: 0.0,
            creep: 1.0,
            rng: own,
        }
    }

    /// The desired speed this frame: the cruise speed times a slowly drifting factor (a driver
    /// who looks around slows down, one who spots a stall speeds up), and a creep while
    /// hesitating.
    pub fn desired(&mut self, dt: f64, moving: bool) -> f64 {
        let keep = (-dt / self.drift_tau).exp();
        let z: f64 = StandardNormal.sample(&mut self.rng);
        self.drift = keep * self.drift + self.drift_sd * (1.0 - keep * keep).sqrt() * z;
        if self.hesitating > 0.0 {
            self.hesitating -= dt;
        } else if moving && self.rng.random::<f64>() < self.hesitations_per_min * dt / 60.0 {
            self.hesitating = self.rng.random_range(1.0..3.0);
            self.creep = self.rng.random_range(0.0..0.2);
        }
        let creep = if self.hesitating > 0.0 { self.creep } else { 1.0 };
        self.cruise * (1.0 + self.drift).clamp(0.5, 1.5) * creep
    }
}
