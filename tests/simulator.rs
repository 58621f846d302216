//! The built-in simulator: deterministic for a seed; vehicles keep the acceleration and steering
//! limits of the kinematic bicycle model; nobody passes through a parked car or another agent.

use parkdiffusion::scene::geometry::{rectangle, rectangles_overlap};
use parkdiffusion::scene::{Class, Recording};
use parkdiffusion::sim::{SimConfig, simulate_recording};

fn config(seed: u64) -> SimConfig {
    // The exact states: these tests check the behaviour, not the tracker that records it.
    SimConfig { recordings: 30, minutes: 1.5, warmup_s: 90.0, seed, tracker_noise: false, ..SimConfig::default() }
}

#[test]
fn a_seed_gives_the_same_recording() {
    let (a, _) = simulate_recording(&config(5), 3);
    let (b, _) = simulate_recording(&config(5), 3);
    assert_eq!(a, b);
    let (c, _) = simulate_recording(&config(6), 3);
    assert_ne!(a, c);
}

/// Footprints of the agents present at `frame`.
fn footprints(rec: &Recording, frame: usize) -> Vec<(usize, Class, [[f64; 2]; 4])> {
    rec.tracks
        .iter()
        .enumerate()
        .filter_map(|(i, t)| {
            t.state_at(frame).map(|s| (i, t.agent_type.class(), rectangle(s.x, s.y, s.heading, t.size[0], t.size[1])))
        })
        .collect()
}

#[test]
fn nobody_passes_through_parked_cars_or_each_other() {
    // Recording index 11 has the real DJI_0012 layout of 203 parked vehicles; 4 a random one.
    for index in [11, 4] {
        let (rec, stats) = simulate_recording(&config(7), index);
        assert!(stats.arrivals + stats.departures >= 5, "too little traffic to test: {stats:?}");
        let obstacles: Vec<_> = rec.obstacles.iter().map(|o| o.outline()).collect();
        for frame in 0..rec.frame_count() {
            let agents = footprints(&rec, frame);
            for (k, (i, _, a)) in agents.iter().enumerate() {
                for (j, _, b) in &agents[k + 1..] {
                    assert!(!rectangles_overlap(a, b), "{}: agents {i} and {j} overlap at frame {frame}", rec.name);
                }
                for (n, o) in obstacles.iter().enumerate() {
                    assert!(!rectangles_overlap(a, o), "{}: agent {i} is inside parked vehicle {n} at frame {frame}", rec.name);
                }
            }
        }
    }
}

#[test]
fn vehicles_keep_the_acceleration_and_steering_limits() {
    const LIMIT: f64 = 0.7 * 9.81;
    // The tightest turn the simulator's paths allow (radius 4.2 m), with rounding.
    const MAX_CURVATURE: f64 = 1.0 / 4.2 + 1e-6;
    let (rec, stats) = simulate_recording(&config(8), 2);
    assert_eq!(stats.hard_stops, 0, "no vehicle should have had to stop at once");
    let mut moving = 0;
    for t in rec.tracks.iter().filter(|t| t.agent_type.class() == Class::Vehicle) {
        for (k, s) in t.states.iter().enumerate() {
            let total = s.accel[0].hypot(s.accel[1]);
            assert!(total <= LIMIT, "vehicle accelerates at {total:.2} m/s² at frame {}", t.first_frame + k);
            if s.speed.abs() > 0.1 {
                moving += 1;
                let curvature = s.accel[0].abs() / (s.speed * s.speed);
                assert!(curvature <= MAX_CURVATURE, "turn of radius {:.2} m at frame {}", 1.0 / curvature, t.first_frame + k);
            }
        }
        // Recorded speeds agree with the motion: |displacement| = |speed| · dt (within rounding).
        for (k, w) in t.states.windows(2).enumerate() {
            let step = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
            let frame = t.first_frame + k + 1;
            assert!(
                (step - w[1].speed.abs() * 0.04).abs() < 0.05,
                "a step of {step:.3} m at speed {:.2} at frame {frame}: {w:?}",
                w[1].speed
            );
        }
    }
    assert!(moving > 1000, "vehicles should move");
}
