//! The built-in simulator of the Dragon Lake lot — the embedded default data set. It writes
//! DLP-format recordings: vehicles enter, search the aisles, choose among free stalls (sometimes
//! after heading for a taken one), park forward or reverse in (sometimes in several moves), and
//! leave by reversing or driving out in either direction; drivers walk between their cars and
//! the lot's edges, pedestrians cross the lot alone or in small groups. Every agent has its own
//! style ([`style`]), and what is written is what a drone tracker would record ([`tracker`]).
//! Everything is deterministic for a seed.
//!
//! Sized like the real DLP set: 30 recordings of about 7 minutes, about 25 new agents per
//! recording-minute; `parkdiffusion samples` prints how its figures compare with real data.

mod drive;
mod junction;
mod layout;
mod path;
mod pedestrian;
mod roads;
mod spawn;
mod statics;
mod style;
pub mod tracker;
mod traffic;
mod vehicle;
mod walk;
mod world;

use crate::lot::{self, ENTRANCE_X};
use crate::scene::{Recording, Track};
use crate::seeded::SeededRng;
use crate::{Error, Result};
use junction::Junction;
use layout::Layout;
use pedestrian::Place;
use rand::{Rng, SeedableRng};
use roads::Roads;
use serde::{Deserialize, Serialize};
use spawn::{Spawned, Walk, gate_clear, handle, next_exit, park_departing, random_exit, spawn_arrival, spawn_walker};
use std::path::Path as FsPath;
use traffic::poisson_times;
use world::{Task, World};

pub use world::DT;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimConfig {
    pub recordings: usize,
    pub minutes: f64,
    pub seed: u64,
    /// Simulated before frame 0 so that a recording starts with traffic under way, seconds.
    pub warmup_s: f64,
    pub arrivals_per_min: f64,
    /// Parked vehicles whose drivers come back to leave, per minute.
    pub departures_per_min: f64,
    /// Pedestrians who cross the lot without a car, per minute.
    pub walkers_per_min: f64,
    /// The share of those who only pass along a corner of the lot, to the next edge; the others
    /// walk to any edge or the entrance.
    pub corner_walks: f64,
    /// Each recording's pedestrian rate is scaled by b = exp(u · spread), u its traffic level in
    /// [−1, 1] (three recordings in ten quiet, three near the top, four between), its vehicle
    /// rates by b^0.35: some recordings are much busier than others.
    pub spread: f64,
    /// Record what a drone tracker would ([`tracker`]); off, the recordings hold the exact states
    /// (for tests of the behaviour itself).
    pub tracker_noise: bool,
}

impl Default for SimConfig {
    fn default() -> SimConfig {
        // 10,596 frames a recording: 30 of them make the real set's 317,873 frames (± 7).
        SimConfig {
            recordings: 30,
            minutes: 10_596.0 / 25.0 / 60.0,
            seed: 2026,
            warmup_s: 120.0,
            arrivals_per_min: 6.0,
            departures_per_min: 0.5,
            walkers_per_min: 3.4,
            corner_walks: 0.2,
            spread: 2.2,
            tracker_noise: true,
        }
    }
}

/// Counts that tell how a simulated recording went.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SimStats {
    pub arrivals: usize,
    pub departures: usize,
    pub pedestrians: usize,
    /// Arrivals for which no free, reachable stall was found (they did not enter).
    pub turned_away: usize,
    /// Times a vehicle stopped at once because its way was blocked unexpectedly.
    pub hard_stops: usize,
    /// Pedestrians who left mid-lot after being hemmed in for 30 s.
    pub gave_up: usize,
    /// Agents that were trying to move but standing still at the end (a jam, if many).
    pub stalled_at_end: usize,
    /// Arrivals due by the end that could not enter because the gate was never clear.
    pub waiting_at_gate: usize,
    /// Times a driver headed for a stall that turned out to be taken, and times a searching
    /// driver gave up and drove out of the lot.
    pub searches: usize,
    pub searches_given_up: usize,
    /// Drivers who gave up on a stall after standing held up beyond their patience, and
    /// drivers who turned round at the dead end of an aisle.
    pub impatient: usize,
    pub turned_round: usize,
}

/// The name of recording `index` (0-based): DJI_0001, DJI_0002, …
pub fn recording_name(index: usize) -> String {
    format!("DJI_{:04}", index + 1)
}

/// Simulates `cfg.recordings` recordings in parallel and writes them to `out` as DLP files
/// (gzip-compressed when `gzip`).
pub fn simulate(cfg: &SimConfig, out: &FsPath, gzip: bool) -> Result<Vec<SimStats>> {
    let all: Vec<usize> = (0..cfg.recordings).collect();
    simulate_some(cfg, &all, out, gzip, |_| Ok(()))
}

/// Simulates recordings `indices` of `cfg` in parallel (with a progress bar), writes each to
/// `out` as DLP files (gzip-compressed when `gzip`) and then calls `written` with its index.
pub fn simulate_some(
    cfg: &SimConfig,
    indices: &[usize],
    out: &FsPath,
    gzip: bool,
    written: impl Fn(usize) -> Result<()> + Sync,
) -> Result<Vec<SimStats>> {
    use rayon::prelude::*;
    if cfg.recordings == 0 || cfg.minutes.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return Err(Error::Invalid("the number of recordings and their minutes must be positive".into()));
    }
    use crate::formats::dlp::{write_recording, write_recording_gzip};
    let write = if gzip { write_recording_gzip } else { write_recording };
    let bar = crate::progress::bar(indices.len() as u64, "simulating");
    let stats = indices
        .par_iter()
        .map(|&i| {
            let (rec, stats) = simulate_recording(cfg, i);
            write(out, &rec)?;
            written(i)?;
            bar.inc(1);
            Ok(stats)
        })
        .collect();
    bar.finish_and_clear();
    stats
}

/// Simulates recording `index` of `cfg`. Recording DJI_0012 (or the first, when there are fewer
/// than 12) has the real parking layout of DJI_0012; the others have random layouts.
pub fn simulate_recording(cfg: &SimConfig, index: usize) -> (Recording, SimStats) {
    let mut rng = SeededRng::seed_from_u64(cfg.seed.wrapping_mul(1_000_003).wrapping_add(index as u64));
    let stalls = lot::stalls();
    let roads = Roads::new();
    let real = index == 11 || (cfg.recordings < 12 && index == 0);
    let layout = if real { Layout::dji_0012(&stalls) } else { Layout::random(&stalls, &mut rng) };
    let frames = (cfg.minutes * 60.0 / DT).round() as i64;
    let warmup = (cfg.warmup_s / DT).round() as i64;
    let horizon = (frames + warmup) as f64 * DT;

    let mut world = World {
        agents: Vec::new(),
        zones: Vec::new(),
        junctions: junctions(),
        statics: statics::Statics::new(&layout.obstacles),
        stalls: &stalls,
        roads: &roads,
        stall_taken: layout.taken.clone(),
        frame: -warmup,
        hard_stops: 0,
        gave_up: 0,
        impatient: 0,
    };
    let mut stats = SimStats::default();
    // Some recordings are busier than others, as at different times of day; every ten
    // consecutive recordings, and every split of them, hold quiet and busy ones alike.
    let busy = (traffic::busy_level(index, &mut rng) * cfg.spread).exp();
    let cars = busy.powf(0.35);
    park_departing(&mut world, cars * cfg.departures_per_min * horizon / 60.0, horizon, &mut rng);
    let arrivals = poisson_times(cars * cfg.arrivals_per_min, horizon, &mut rng);
    let walkers = poisson_times(busy * cfg.walkers_per_min, horizon, &mut rng);
    let (mut next_arrival, mut next_walker) = (0, 0);
    let mut events = Vec::new();
    // Walks whose start was occupied: tried again every frame.
    let mut waiting: Vec<Walk> = Vec::new();
    for f in 0..frames + warmup {
        let t = f as f64 * DT;
        // An arrival waits at the gate while the entrance road is busy.
        if arrivals.get(next_arrival).is_some_and(|&a| a <= t) && gate_clear(&world) {
            next_arrival += 1;
            match spawn_arrival(&mut world, &mut stats, &mut rng) {
                true => stats.arrivals += 1,
                false => stats.turned_away += 1,
            }
        }
        if walkers.get(next_walker).is_some_and(|&w| w <= t) {
            next_walker += 1;
            let a = random_exit(&world, &mut rng);
            let b = if rng.random::<f64>() < cfg.corner_walks { next_exit(&world, a) } else { random_exit(&world, &mut rng) };
            if a != b {
                waiting.push(Walk { from: Place::Node(a), to: Place::Node(b), car: None });
            }
        }
        world.step(&mut events);
        for event in events.drain(..) {
            handle(&mut world, event, &mut stats, &mut waiting, &mut rng);
        }
        waiting.retain(|w| match spawn_walker(&mut world, w, &mut rng) {
            Spawned::Yes => {
                stats.pedestrians += 1;
                false
            }
            Spawned::NotYet => true,
            Spawned::Never => {
                // No way there: the driver "arrives" at once rather than keeping the car waiting.
                if let Some(car) = w.car {
                    world.agents[car].tasks.retain(|t| !matches!(t, Task::WaitForDriver));
                }
                false
            }
        });
    }
    (stats.hard_stops, stats.gave_up, stats.impatient) = (world.hard_stops, world.gave_up, world.impatient);
    stats.waiting_at_gate = arrivals.len() - next_arrival;
    stats.stalled_at_end =
        world.agents.iter().filter(|a| a.active && a.speed == 0.0 && matches!(a.tasks.front(), Some(Task::Follow(..)))).count();
    let mut noise = SeededRng::seed_from_u64(rng.random());
    let mut obstacles = layout.obstacles;
    let mut tracks = Vec::new();
    for a in world.agents {
        let Some(first_frame) = a.first_frame else {
            continue;
        };
        let truth = Track { agent_type: a.agent_type, size: a.size, first_frame, states: a.states };
        let seen = if cfg.tracker_noise { tracker::observe(&truth, DT, &mut noise) } else { truth.clone() };
        // As in DLP, a vehicle that stands through the whole recording (parked before it and
        // staying, or parked during the warm-up) is an obstacle, not an agent.
        let whole = first_frame == 0 && truth.states.len() as i64 == frames;
        let start = truth.states[0];
        let still = truth.states.iter().all(|s| {
            s.speed.abs() <= 0.02
                && (s.x - start.x).hypot(s.y - start.y) < 0.01
                && crate::scene::geometry::wrap_angle(s.heading - start.heading).abs() < 0.01
        });
        let parked = whole && still && a.agent_type.class() == crate::scene::Class::Vehicle;
        if parked {
            let n = seen.states.len() as f64;
            let (x, y) = seen.states.iter().fold((0.0, 0.0), |(x, y), s| (x + s.x / n, y + s.y / n));
            obstacles.push(crate::scene::Obstacle {
                agent_type: a.agent_type,
                size: seen.size,
                x,
                y,
                heading: seen.states[0].heading,
            });
            continue;
        }
        // Recorded to the millimetre (and a tenth of a milliradian), as a tracker's output: the
        // files stay a fifth smaller and read back exactly. Then the sign of speed follows the
        // recorded motion, by the rule the DLP reader recovers it with (a pedestrian stepping
        // back moves backwards).
        let mut seen = seen;
        let q = |v: f64, per: f64| (v * per).round() / per;
        for s in &mut seen.states {
            *s = crate::scene::State {
                x: q(s.x, 1e3),
                y: q(s.y, 1e3),
                heading: q(s.heading, 1e4),
                speed: q(s.speed, 1e3),
                accel: [q(s.accel[0], 1e3), q(s.accel[1], 1e3)],
            };
        }
        seen.size = [q(seen.size[0], 1e3), q(seen.size[1], 1e3)];
        crate::scene::sign_speeds(&mut seen.states);
        tracks.push(seen);
    }
    let start_time = format!(
        "2020-{:02}-{:02} {:02}:{:02}:{:02}",
        rng.random_range(6..11),
        rng.random_range(1..29),
        rng.random_range(8..18),
        rng.random_range(0..60),
        rng.random_range(0..60)
    );
    let recording = Recording {
        name: recording_name(index),
        start_time,
        frame_times: (0..frames).map(|f| f as f64 * DT).collect(),
        tracks,
        map: lot::map().with_obstacles(&obstacles),
        obstacles,
    };
    (recording, stats)
}

/// The junctions of the aisles with the columns, each the crossing area and a metre of every
/// approach, where turning vehicles sweep; consecutive junctions along a column stay 9 m apart,
/// room for a vehicle to wait between them. The entrance road meets aisle R1 so close to column
/// C1 that the two make one junction.
fn junctions() -> Vec<Junction> {
    const REACH: f64 = 1.0;
    let mut rects = Vec::new();
    for (k, &y) in lot::AISLE_Y.iter().enumerate() {
        let west_end = if k == 0 { ENTRANCE_X + 4.5 } else { 7.7 };
        let north = if k == 0 { 2.0 } else { REACH };
        rects.push([[0.0, y - 3.5 - REACH], [west_end + REACH, y + 3.5 + north]]);
        rects.push([[76.6 - REACH, y - 3.5 - REACH], [83.8 + REACH, y + 3.5 + REACH]]);
    }
    rects.into_iter().map(Junction::new).collect()
}
