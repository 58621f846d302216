//! What a drone tracker records instead of the truth. Real DLP tracks are estimated from 25 Hz
//! video, so they carry errors that are correlated over time, not independent per frame:
//! - position: a first-order Gauss–Markov process per axis of the body (along and across it; the
//!   box's ends are harder to place than its sides, so the error along the body is larger);
//! - heading: the same kind of process (larger for pedestrians, whose boxes are nearly square);
//! - speed: the tracker's own estimate, with a slowly varying error;
//! - box: each agent's measured length and width are off by a few percent, once for the track;
//! - dropouts: now and then the detector loses an agent for a fraction of a second, and the
//!   tracker fills the gap by interpolating between the last and the next detection.
//!
//! Seeded per recording; applied after the simulation, so the behaviour is unaffected.

use crate::scene::geometry::wrap_angle;
use crate::scene::{Class, State, Track};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};

/// The noise of one class of agent.
#[derive(Clone, Copy, Debug)]
pub struct Noise {
    /// Standard deviation of the position error along and across the body, metres.
    pub along: f64,
    pub across: f64,
    /// Standard deviation of the heading error, radians.
    pub heading: f64,
    /// Standard deviation of the speed error, m/s.
    pub speed: f64,
    /// Correlation time of all errors, seconds.
    pub tau: f64,
    /// Relative standard deviation of the measured box size.
    pub size: f64,
    /// Dropouts per agent and minute, and their length range in frames.
    pub dropouts_per_min: f64,
    pub dropout_frames: (usize, usize),
}

impl Noise {
    pub fn of(class: Class) -> Noise {
        match class {
            Class::Pedestrian => Noise {
                along: 0.05,
                across: 0.05,
                heading: 0.12,
                speed: 0.06,
                tau: 0.6,
                size: 0.08,
                dropouts_per_min: 0.6,
                dropout_frames: (3, 12),
            },
            _ => Noise {
                along: 0.07,
                across: 0.04,
                heading: 0.035,
                speed: 0.05,
                tau: 0.6,
                size: 0.03,
                dropouts_per_min: 0.4,
                dropout_frames: (3, 15),
            },
        }
    }
}

/// A zero-mean Gauss–Markov process with standard deviation `sigma` and correlation time `tau`,
/// stepped every `dt` seconds (stationary from the first sample).
struct GaussMarkov {
    value: f64,
    keep: f64,
    kick: f64,
}

impl GaussMarkov {
    fn new(sigma: f64, tau: f64, dt: f64, rng: &mut impl Rng) -> GaussMarkov {
        let keep = (-dt / tau).exp();
        let first: f64 = rng.sample(StandardNormal);
        GaussMarkov { value: sigma * first, keep, kick: sigma * (1.0 - keep * keep).sqrt() }
    }

    fn step(&mut self, rng: &mut impl Rng) -> f64 {
        let z: f64 = StandardNormal.sample(rng);
        self.value = self.keep * self.value + self.kick * z;
        self.value
    }
}

/// The track as the tracker records it: noisy states and size, gaps filled by interpolation.
/// Speeds stay signed as they were (the caller signs them by the reader's rule afterwards).
pub fn observe(track: &Track, dt: f64, rng: &mut impl Rng) -> Track {
    let noise = Noise::of(track.agent_type.class());
    let mut process = |sigma: f64| GaussMarkov::new(sigma, noise.tau, dt, rng);
    let (mut along, mut across, mut heading, mut speed) =
        (process(noise.along), process(noise.across), process(noise.heading), process(noise.speed));
    let mut states: Vec<State> = track
        .states
        .iter()
        .map(|s| {
            let (sn, cs) = s.heading.sin_cos();
            let (da, dc) = (along.step(rng), across.step(rng));
            let v = s.speed.abs() + speed.step(rng);
            State {
                x: s.x + da * cs - dc * sn,
                y: s.y + da * sn + dc * cs,
                heading: wrap_angle(s.heading + heading.step(rng)),
                speed: v.abs() * if s.speed < 0.0 { -1.0 } else { 1.0 },
                accel: s.accel,
            }
        })
        .collect();
    fill_dropouts(&mut states, &noise, dt, rng);
    let mut scale = || 1.0 + noise.size * rng.sample::<f64, _>(StandardNormal);
    let size = [track.size[0] * scale(), track.size[1] * scale()];
    Track { agent_type: track.agent_type, size, first_frame: track.first_frame, states }
}

/// Replaces short runs of states by the interpolation between their neighbours, as a tracker
/// bridging missed detections does. Never at a track's ends (there is nothing to bridge to).
fn fill_dropouts(states: &mut [State], noise: &Noise, dt: f64, rng: &mut impl Rng) {
    let n = states.len();
    let rate = noise.dropouts_per_min * dt / 60.0;
    let mut i = 1;
    while i + 1 < n {
        if rng.random::<f64>() >= rate {
            i += 1;
            continue;
        }
        let len = rng.random_range(noise.dropout_frames.0..=noise.dropout_frames.1);
        let end = (i + len).min(n - 1);
        let (a, b) = (states[i - 1], states[end]);
        for (k, s) in states[i..end].iter_mut().enumerate() {
            let t = (k + 1) as f64 / (end - i + 1) as f64;
            let mix = |p: f64, q: f64| p + t * (q - p);
            *s = State {
                x: mix(a.x, b.x),
                y: mix(a.y, b.y),
                heading: wrap_angle(a.heading + t * wrap_angle(b.heading - a.heading)),
                speed: mix(a.speed, b.speed),
                accel: [0.0, (b.speed - a.speed) / ((end - i + 1) as f64 * dt)],
            };
        }
        i = end + 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::AgentType;
    use rand::SeedableRng;

    fn straight(speed: f64, frames: usize) -> Track {
        let states =
            (0..frames).map(|k| State { x: speed * 0.04 * k as f64, y: 0.0, heading: 0.0, speed, accel: [0.0; 2] }).collect();
        Track { agent_type: AgentType::Car, size: [4.6, 1.9], first_frame: 0, states }
    }

    #[test]
    fn errors_have_the_stated_spread_and_correlation() {
        let mut rng = crate::seeded::SeededRng::seed_from_u64(1);
        let truth = straight(0.0, 30_000);
        let seen = observe(&truth, 0.04, &mut rng);
        let errors: Vec<f64> = seen.states.iter().map(|s| s.x).collect();
        let n = errors.len() as f64;
        let sd = (errors.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
        let noise = Noise::of(Class::Vehicle);
        assert!((sd / noise.along - 1.0).abs() < 0.2, "along-track error sd {sd}");
        // One frame apart the errors are nearly the same; ten correlation times apart, unrelated.
        let corr = |lag: usize| errors.iter().zip(&errors[lag..]).map(|(a, b)| a * b).sum::<f64>() / (n - lag as f64) / (sd * sd);
        assert!(corr(1) > 0.9, "lag-1 correlation {}", corr(1));
        assert!(corr(250).abs() < 0.2, "lag-10 s correlation {}", corr(250));
    }

    #[test]
    fn dropouts_are_bridged_by_straight_lines() {
        let mut rng = crate::seeded::SeededRng::seed_from_u64(3);
        let mut states: Vec<State> = (0..20_000)
            .map(|k| State { x: (k as f64 * 0.01).sin() * 5.0, y: 0.0, heading: 0.0, speed: 0.0, accel: [0.0; 2] })
            .collect();
        let noise = Noise { dropouts_per_min: 30.0, ..Noise::of(Class::Vehicle) };
        let before = states.clone();
        fill_dropouts(&mut states, &noise, 0.04, &mut rng);
        let changed = states.iter().zip(&before).filter(|(a, b)| a != b).count();
        assert!(changed > 500, "only {changed} states were bridged");
        // Bridged states lie on the chord between their neighbours: second differences vanish.
        let flat = (1..states.len() - 1)
            .filter(|&i| states[i] != before[i] && states[i - 1] != before[i - 1] && states[i + 1] != before[i + 1])
            .all(|i| (states[i - 1].x + states[i + 1].x - 2.0 * states[i].x).abs() < 1e-9);
        assert!(flat);
    }

    #[test]
    fn the_reader_recovers_reversing_through_the_noise() {
        let mut rng = crate::seeded::SeededRng::seed_from_u64(5);
        // Reversing slowly, as into a stall: 0.5 m/s backwards, heading east, moving west.
        let truth = straight(-0.5, 2_000);
        assert!(truth.states[1].x < truth.states[0].x);
        let mut seen = observe(&truth, 0.04, &mut rng);
        crate::scene::sign_speeds(&mut seen.states);
        let negative = seen.states.iter().filter(|s| s.speed < 0.0).count() as f64 / seen.states.len() as f64;
        assert!(negative > 0.97, "only {:.1} % of the reversing frames read as reversing", 100.0 * negative);
    }
}
