//! The built-in simulator: deterministic for a seed; vehicles keep the acceleration and steering
//! limits of the kinematic bicycle model; nobody passes through a parked car or another agent.

use parkdiffusion::scene::geometry::{rectangle, rectangles_overlap};
use parkdiffusion::scene::{Class, Recording};
use parkdiffusion::sim::{SimConfig, simulate_recording};

fn config(seed: u64) -> SimConfig {
    // The exact states: these tests check the behaviour, not the tracker that records it.
    SimConfig { recordings: 30, minutes: 2.5, warmup_s: 90.0, seed, tracker_noise: false, ..SimConfig::default() }
}

#[test]
fn a_seed_gives_the_same_recording() {
    let (a, _) = simulate_recording(&config(5), 3);
    let (b, _) = simulate_recording(&config(5), 3);
    assert_eq!(a, b);
    let (c, _) = simulate_recording(&config(6), 3);
    assert_ne!(a, c);
}

/// Recordings hold positions and sizes to the millimetre, so bodies that pass within a
/// millimetre of each other may touch in the files: outlines are checked this much smaller.
const RECORDED_PRECISION: f64 = 0.002;

/// Footprints of the agents present at `frame`.
fn footprints(rec: &Recording, frame: usize) -> Vec<(usize, Class, [[f64; 2]; 4])> {
    let body = |l: f64, w: f64| (l - 2.0 * RECORDED_PRECISION, w - 2.0 * RECORDED_PRECISION);
    rec.tracks
        .iter()
        .enumerate()
        .filter_map(|(i, t)| {
            let (l, w) = body(t.size[0], t.size[1]);
            t.state_at(frame).map(|s| (i, t.agent_type.class(), rectangle(s.x, s.y, s.heading, l, w)))
        })
        .collect()
}

#[test]
fn nobody_passes_through_parked_cars_or_each_other() {
    // Recording index 11 has the real DJI_0012 layout of 203 parked vehicles; 9 a random one
    // (and the busiest traffic of its ten).
    for index in [11, 9] {
        let (rec, stats) = simulate_recording(&config(7), index);
        assert!(stats.arrivals + stats.departures >= 5, "too little traffic to test: {stats:?}");
        let obstacles: Vec<_> = rec
            .obstacles
            .iter()
            .map(|o| rectangle(o.x, o.y, o.heading, o.size[0] - 2.0 * RECORDED_PRECISION, o.size[1] - 2.0 * RECORDED_PRECISION))
            .collect();
        for frame in 0..rec.frame_count() {
            let agents = footprints(&rec, frame);
            for (k, (i, ci, a)) in agents.iter().enumerate() {
                for (j, cj, b) in &agents[k + 1..] {
                    assert!(
                        !rectangles_overlap(a, b),
                        "{}: agents {i} ({ci:?}) and {j} ({cj:?}) overlap at frame {frame}",
                        rec.name
                    );
                }
                for (n, o) in obstacles.iter().enumerate() {
                    assert!(
                        !rectangles_overlap(a, o),
                        "{}: agent {i} ({:?}, from frame {}) is inside parked vehicle {n} at frame {frame}",
                        rec.name,
                        rec.tracks[*i].agent_type,
                        rec.tracks[*i].first_frame
                    );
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
            // Speeds and accelerations are recorded to 0.001: the curvature they give is exact
            // enough only once a vehicle moves at some pace (within 0.0005 / v² of the truth).
            if s.speed.abs() > 0.5 {
                moving += 1;
                let curvature = s.accel[0].abs() / (s.speed * s.speed);
                assert!(
                    curvature <= MAX_CURVATURE + 0.0005 / (s.speed * s.speed) + 0.0005 * 2.0 / s.speed.abs().powi(3),
                    "turn of radius {:.2} m at frame {}",
                    1.0 / curvature,
                    t.first_frame + k
                );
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

/// A busy stretch of one recording, recorded exactly (no tracker), for the behaviour tests.
fn busy() -> Vec<Recording> {
    let cfg = SimConfig { minutes: 6.0, warmup_s: 60.0, seed: 11, tracker_noise: false, ..SimConfig::default() };
    // Recordings 9, 12 and 27 are among the busiest of their ten (near the top of the range).
    [9, 12, 27].into_iter().map(|i| simulate_recording(&cfg, i).0).collect()
}

/// Runs of frames in which the sign of a vehicle's speed holds, with |v| above a crawl.
fn gear_changes(t: &parkdiffusion::scene::Track) -> Vec<bool> {
    let mut gears: Vec<bool> = Vec::new();
    for s in t.states.iter().filter(|s| s.speed.abs() > 0.2) {
        let reverse = s.speed < 0.0;
        if gears.last() != Some(&reverse) {
            gears.push(reverse);
        }
    }
    gears
}

#[test]
fn drivers_park_in_several_moves_and_differ_in_speed() {
    let recordings = busy();
    let vehicles: Vec<_> = recordings.iter().flat_map(|r| &r.tracks).filter(|t| t.agent_type.class() == Class::Vehicle).collect();
    // Reverse, forward, reverse again: a correction while reversing into a stall.
    let multi_point = vehicles.iter().filter(|t| gear_changes(t).windows(3).any(|w| w == [true, false, true])).count();
    assert!(multi_point >= 1, "no vehicle reversed in several moves");
    // Desired speeds differ from driver to driver: the fastest speeds of vehicles spread out.
    let mut top: Vec<f64> =
        vehicles.iter().map(|t| t.states.iter().map(|s| s.speed.abs()).fold(0.0, f64::max)).filter(|v| *v > 1.5).collect();
    top.sort_by(f64::total_cmp);
    assert!(top.len() >= 10 && top[top.len() - 1] - top[0] > 2.0, "top speeds {top:?}");
}

#[test]
fn drivers_search_and_give_up_on_taken_stalls() {
    let cfg = SimConfig { minutes: 6.0, warmup_s: 60.0, seed: 11, tracker_noise: false, ..SimConfig::default() };
    let stats: Vec<_> = [9, 16, 29].into_iter().map(|i| simulate_recording(&cfg, i).1).collect();
    let searches: usize = stats.iter().map(|s| s.searches).sum();
    let given_up: usize = stats.iter().map(|s| s.searches_given_up).sum();
    let arrivals: usize = stats.iter().map(|s| s.arrivals).sum();
    // Most arrivals head for a taken stall first; some of them give up on the lot.
    assert!(searches * 3 >= arrivals && given_up >= 1, "{searches} searches and {given_up} given up in {arrivals} arrivals");
}

#[test]
fn pedestrians_cross_diagonally_and_walk_in_groups() {
    let recordings = busy();
    let mut diagonal = 0;
    let mut grouped = 0;
    for rec in &recordings {
        let walkers: Vec<_> = rec.tracks.iter().filter(|t| t.agent_type.class() == Class::Pedestrian).collect();
        for t in &walkers {
            // Crossing an aisle centre line over 3 s while moving along it by more than half as
            // much as across it.
            for w in t.states.windows(75) {
                let (a, b) = (w[0], w[74]);
                let crosses = parkdiffusion::lot::AISLE_Y.iter().any(|&y| (a.y - y) * (b.y - y) < 0.0 && (a.y - b.y).abs() > 2.5);
                if crosses && (a.x - b.x).abs() > 0.5 * (a.y - b.y).abs() {
                    diagonal += 1;
                    break;
                }
            }
        }
        // Two pedestrians who appear together and keep within 1.5 m of each other for 5 s.
        for (i, a) in walkers.iter().enumerate() {
            for b in &walkers[i + 1..] {
                let together = (0..125).all(|k| {
                    let f = a.first_frame.max(b.first_frame) + k;
                    matches!((a.state_at(f), b.state_at(f)), (Some(p), Some(q)) if (p.x - q.x).hypot(p.y - q.y) < 1.5)
                });
                if a.first_frame.abs_diff(b.first_frame) < 50 && together {
                    grouped += 1;
                }
            }
        }
    }
    assert!(diagonal >= 3, "only {diagonal} diagonal crossings");
    assert!(grouped >= 2, "only {grouped} groups");
}

#[test]
fn the_tracker_jitters_what_it_records_and_a_seed_still_fixes_it() {
    let cfg = SimConfig { minutes: 1.0, warmup_s: 30.0, seed: 3, ..SimConfig::default() };
    let exact = SimConfig { tracker_noise: false, ..cfg.clone() };
    let (noisy, _) = simulate_recording(&cfg, 4);
    let (truth, _) = simulate_recording(&exact, 4);
    assert_eq!(noisy, simulate_recording(&cfg, 4).0);
    // The same agents, recorded a few centimetres off.
    assert_eq!(noisy.tracks.len(), truth.tracks.len());
    let offsets: Vec<f64> = noisy
        .tracks
        .iter()
        .zip(&truth.tracks)
        .flat_map(|(n, t)| n.states.iter().zip(&t.states).map(|(a, b)| (a.x - b.x).hypot(a.y - b.y)))
        .collect();
    let mean = offsets.iter().sum::<f64>() / offsets.len() as f64;
    assert!((0.02..0.2).contains(&mean), "mean tracking error {mean:.3} m");
}

/// Whether `y` lies in an aisle (within 3 m of its centre line).
fn in_aisle(y: f64) -> bool {
    parkdiffusion::lot::AISLE_Y.iter().any(|a| (y - a).abs() < 3.0)
}

/// Recording `index` of the default set, whole and recorded exactly.
fn whole(index: usize) -> (Recording, parkdiffusion::sim::SimStats) {
    simulate_recording(&SimConfig { tracker_noise: false, ..SimConfig::default() }, index)
}

#[test]
fn drivers_who_plan_again_move_on_from_where_they_stand() {
    // DJI_0002, where drivers give up on stalls, plan again mid-aisle and turn round (15 times),
    // all of which once made vehicles jump or collide.
    let (rec, stats) = whole(1);
    assert!(stats.impatient + stats.searches_given_up + stats.turned_round >= 10, "too few plans made again: {stats:?}");
    for t in rec.tracks.iter().filter(|t| t.agent_type.class() == Class::Vehicle) {
        for (k, w) in t.states.windows(2).enumerate() {
            let step = (w[1].x - w[0].x).hypot(w[1].y - w[0].y);
            let frame = t.first_frame + k + 1;
            assert!(
                step <= w[1].speed.abs().max(w[0].speed.abs()) * 0.04 + 0.01,
                "{}: a vehicle moves {step:.2} m in one frame at speed {:.2} (frame {frame})",
                rec.name,
                w[1].speed
            );
        }
    }
    for frame in (0..rec.frame_count()).step_by(5) {
        let agents = footprints(&rec, frame);
        for (k, (i, ci, a)) in agents.iter().enumerate() {
            for (j, cj, b) in &agents[k + 1..] {
                assert!(!rectangles_overlap(a, b), "{}: agents {i} ({ci:?}) and {j} ({cj:?}) overlap at frame {frame}", rec.name);
            }
        }
    }
}

#[test]
fn drivers_with_nowhere_to_go_stay_in_the_lot_and_move_on() {
    // Searching drivers once rolled on past the dead end of an aisle and out of the lot (to
    // x = 149–150 m in DJI_0005 and DJI_0014) and stood there to the end; drivers with no plan
    // and no room to turn once stood in the aisle, planning again every few seconds, for minutes
    // (406 s in DJI_0012, whose real layout leaves few stalls free). Now they stop before the end
    // and turn round, or back up a little and plan again.
    for index in [4, 13, 11] {
        let (rec, _) = whole(index);
        for t in rec.tracks.iter().filter(|t| t.agent_type.class() == Class::Vehicle) {
            let x = t.states.iter().map(|s| s.x).fold(f64::MIN, f64::max);
            assert!(x <= parkdiffusion::lot::SIZE[0], "{}: a vehicle at x = {x:.1} m, beyond the lot", rec.name);
            if index == 11 {
                let standing: Vec<bool> = t.states.iter().map(|s| s.speed.abs() < 0.05 && in_aisle(s.y)).collect();
                let longest = standing.split(|s| !s).map(|r| r.len()).max().unwrap_or(0);
                // 255 s now, queues included.
                assert!(longest <= 300 * 25, "{}: a vehicle stands in an aisle for {} s", rec.name, longest / 25);
            }
        }
    }
}

#[test]
fn a_crowd_of_pedestrians_does_not_lock_the_lot() {
    // DJI_0013 is one of the busiest of its ten: drivers and walkers must still get by each
    // other at junctions and on the entrance road (a crowd once let 7 vehicles in over 7 minutes).
    let (_, stats) = whole(12);
    assert!(stats.pedestrians >= 100, "not the crowd this test needs: {stats:?}");
    assert!(stats.arrivals >= 15, "only {} vehicles got in: {stats:?}", stats.arrivals);
}

#[test]
fn nobody_creeps_on_a_clear_way_or_shuffles_on_the_spot() {
    // Drivers held up by pedestrians creep on, but only while the pedestrians are in the way
    // (once, a driver who had crept went on at 0.2 m/s to the end of its path: 74 % of moving
    // vehicle frames were a creep); a pedestrian who stands stands, rather than stepping to and
    // fro every frame (once 25 % of standing frames recorded walking speed).
    // DJI_0010: the busiest recording of its ten.
    let (rec, _) = whole(9);
    let (mut moving, mut creeping, mut standing, mut shuffling) = (0usize, 0usize, 0usize, 0usize);
    for t in &rec.tracks {
        let s = &t.states;
        match t.agent_type.class() {
            Class::Vehicle => {
                moving += s.iter().filter(|s| s.speed.abs() > 0.02).count();
                creeping += s.iter().filter(|s| (0.02..=0.25).contains(&s.speed.abs())).count();
            }
            Class::Pedestrian => {
                for w in s.windows(25) {
                    if (w[24].x - w[0].x).hypot(w[24].y - w[0].y) < 0.2 {
                        standing += 1;
                        shuffling += (w[12].speed.abs() > 0.5) as usize;
                    }
                }
            }
            _ => {}
        }
    }
    let creep = creeping as f64 / moving.max(1) as f64;
    assert!(creep < 0.25, "{:.1} % of moving vehicle frames at a creep", 100.0 * creep);
    let shuffle = shuffling as f64 / standing.max(1) as f64;
    assert!(
        standing > 1000 && shuffle < 0.08,
        "{:.1} % of {standing} standing pedestrian frames at walking speed",
        100.0 * shuffle
    );
}

#[test]
fn gridlocks_are_rare() {
    // Once, two crossings claimed into the same stretch between junctions each held the other
    // back, drivers planning again off their lane drove nose to nose into oncoming cars for
    // 40 m, and manoeuvres in back-to-back stalls each waited for the other's zone: vehicles
    // stood in the aisles for minutes, and queues behind them reached the gate. Some holds
    // remain (nose to nose after a driver turns round), so this bounds their share.
    let (mut in_aisles, mut held) = (0usize, 0usize);
    for index in [1, 2, 5] {
        let (rec, _) = whole(index);
        for t in rec.tracks.iter().filter(|t| t.agent_type.class() == Class::Vehicle) {
            in_aisles += t.states.iter().filter(|s| in_aisle(s.y)).count();
            let standing: Vec<bool> = t.states.iter().map(|s| s.speed.abs() < 0.05 && in_aisle(s.y)).collect();
            // Frames of standing runs longer than 30 s.
            held += standing.split(|s| !s).filter(|r| r.len() > 750).map(|r| r.len()).sum::<usize>();
        }
    }
    let share = held as f64 / in_aisles as f64;
    // 16.9 % now (DJI_0002, 0003, 0006; 16.5 % over the whole set), 31.7 % (35.4 %) while drivers
    // with no way on stood for good, 51 % with the junction rules before those; the share moves
    // by about 16 points with the draw alone.
    assert!(share < 0.25, "{:.1} % of vehicle frames in the aisles stand in a hold of over 30 s", 100.0 * share);
}
