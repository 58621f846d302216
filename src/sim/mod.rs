//! The built-in simulator of the Dragon Lake lot — the embedded default data set. It writes
//! DLP-format recordings: vehicles enter, cruise the aisles, choose among free stalls, park forward
//! or reverse in, and leave by reversing or driving out; drivers walk between their cars and the
//! lot's edges; other pedestrians cross the lot. Everything is deterministic for a seed.
//!
//! Calibrated against the real DLP set (FORMATS.md §1): 30 recordings of about 7 minutes, about
//! 25 new agents per recording-minute.

mod drive;
mod junction;
mod layout;
mod path;
mod pedestrian;
mod roads;
mod statics;
mod vehicle;
mod walk;
mod world;

use crate::lot::{self, ENTRANCE_X};
use crate::scene::{AgentType, Recording, Track};
use crate::{Error, Result};
use layout::Layout;
use path::Pose;
use pedestrian::Place;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Exp};
use roads::Roads;
use serde::{Deserialize, Serialize};
use std::path::Path as FsPath;
use junction::Junction;
use world::{Agent, Event, Role, Task, World};

pub use world::DT;

#[derive(Clone, Debug, Serialize, Deserialize)]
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
}

impl Default for SimConfig {
    fn default() -> SimConfig {
        // 10,596 frames a recording: 30 of them make the real set's 317,873 frames (± 7).
        SimConfig { recordings: 30, minutes: 10_596.0 / 25.0 / 60.0, seed: 2026, warmup_s: 120.0, arrivals_per_min: 3.5, departures_per_min: 3.5, walkers_per_min: 9.0 }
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
}

/// The name of recording `index` (0-based): DJI_0001, DJI_0002, …
pub fn recording_name(index: usize) -> String {
    format!("DJI_{:04}", index + 1)
}

/// Simulates `cfg.recordings` recordings in parallel and writes them to `out` as DLP files.
pub fn simulate(cfg: &SimConfig, out: &FsPath) -> Result<Vec<SimStats>> {
    use rayon::prelude::*;
    if cfg.recordings == 0 || cfg.minutes.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return Err(Error::Invalid("--recordings and --minutes must be positive".into()));
    }
    let bar = crate::eval::progress(cfg.recordings as u64, "simulating");
    let stats = (0..cfg.recordings)
        .into_par_iter()
        .map(|i| {
            let (rec, stats) = simulate_recording(cfg, i);
            crate::formats::dlp::write_recording(out, &rec)?;
            bar.inc(1);
            Ok(stats)
        })
        .collect();
    bar.finish();
    stats
}

/// Simulates recording `index` of `cfg`. Recording DJI_0012 (or the first, when there are fewer
/// than 12) has the real parking layout of DJI_0012; the others have random layouts.
pub fn simulate_recording(cfg: &SimConfig, index: usize) -> (Recording, SimStats) {
    let mut rng = StdRng::seed_from_u64(cfg.seed.wrapping_mul(1_000_003).wrapping_add(index as u64));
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
    };
    let mut stats = SimStats::default();
    park_departing(&mut world, cfg.departures_per_min * horizon / 60.0, horizon, &mut rng);
    let arrivals = poisson_times(cfg.arrivals_per_min, horizon, &mut rng);
    let walkers = poisson_times(cfg.walkers_per_min, horizon, &mut rng);
    let (mut next_arrival, mut next_walker) = (0, 0);
    let mut events = Vec::new();
    // Walks whose start was occupied: tried again every frame.
    let mut waiting: Vec<Walk> = Vec::new();
    for f in 0..frames + warmup {
        let t = f as f64 * DT;
        // An arrival waits at the gate while the entrance road is busy.
        if std::env::var("SIM_DEBUG").is_ok() && f % 500 == 0 && arrivals.get(next_arrival).is_some_and(|&a| a <= t) && !gate_clear(&world) {
            let gate = world.roads.points[world.roads.gate];
            let lane = [gate[0] - vehicle::LANE_OFFSET, gate[1] - 2.0];
            let who: Vec<String> = world.agents.iter().enumerate().filter(|(_, a)| a.active && (a.x - lane[0]).hypot(a.y - lane[1]) < 8.0).map(|(i, a)| format!("{i} {:?} ({:.1},{:.1}) v {:.2}", a.role, a.x, a.y, a.speed)).collect();
            eprintln!("gate blocked f{f} by {who:?}");
        }
        if arrivals.get(next_arrival).is_some_and(|&a| a <= t) && gate_clear(&world) {
            next_arrival += 1;
            match spawn_arrival(&mut world, &mut rng) {
                true => stats.arrivals += 1,
                false => stats.turned_away += 1,
            }
        }
        if walkers.get(next_walker).is_some_and(|&w| w <= t) {
            next_walker += 1;
            let (a, b) = (random_exit(&world, &mut rng), random_exit(&world, &mut rng));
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
    (stats.hard_stops, stats.gave_up) = (world.hard_stops, world.gave_up);
    stats.stalled_at_end = world.agents.iter().filter(|a| a.active && a.speed == 0.0 && matches!(a.tasks.front(), Some(Task::Follow(..)))).count();
    if std::env::var("SIM_DEBUG").is_ok() {
        for (k, j) in world.junctions.iter().enumerate() {
            eprintln!("junction {k} {:?} crossings {:?}", j.rect, j.debug());
        }
        for (i, a) in world.agents.iter().enumerate().filter(|(i, a)| a.active && (*i == 3 || a.speed.abs() < 0.01 && !a.parked)) {
            let task = a.tasks.front().map(|t| match t { Task::Follow(..) => "follow".to_string(), t => format!("{t:?}").chars().take(40).collect() });
            eprintln!("{i} {:?} ({:.1},{:.1}) h {:.2} stuck {:.1} {:?}", a.role, a.x, a.y, a.heading, a.stuck, task);
        }
    }
    let tracks = world
        .agents
        .into_iter()
        .filter_map(|a| Some(Track { agent_type: a.agent_type, size: a.size, first_frame: a.first_frame?, states: a.states }))
        .collect();
    let start_time = format!("2020-{:02}-{:02} {:02}:{:02}:{:02}", rng.random_range(6..11), rng.random_range(1..29), rng.random_range(8..18), rng.random_range(0..60), rng.random_range(0..60));
    let recording = Recording {
        name: recording_name(index),
        start_time,
        frame_times: (0..frames).map(|f| f as f64 * DT).collect(),
        tracks,
        map: lot::map().with_obstacles(&layout.obstacles),
        obstacles: layout.obstacles,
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

fn poisson_times(per_min: f64, horizon: f64, rng: &mut impl Rng) -> Vec<f64> {
    let Ok(gap) = Exp::new(per_min / 60.0) else { return Vec::new() };
    let mut t = gap.sample(rng);
    let mut out = Vec::new();
    while t < horizon {
        out.push(t);
        t += gap.sample(rng);
    }
    out
}

/// Vehicles parked at the start whose drivers come back at random times and drive off.
fn park_departing(world: &mut World, count: f64, horizon: f64, rng: &mut impl Rng) {
    for _ in 0..count.round() as usize {
        let free: Vec<usize> = (0..world.stalls.len()).filter(|&s| !world.stall_taken[s]).collect();
        if free.is_empty() {
            return;
        }
        let s = free[rng.random_range(0..free.len())];
        let stall = &world.stalls[s];
        let (agent_type, size) = layout::vehicle_type_and_size(stall, rng);
        let heading = stall.heading_in + if rng.random::<f64>() < 0.3 { std::f64::consts::PI } else { 0.0 };
        let pose = Pose { x: stall.center[0], y: stall.center[1], theta: heading };
        let tasks = vec![Task::Wait(rng.random_range(0.0..horizon - 30.0)), Task::CallDriver, Task::WaitForDriver, Task::Wait(rng.random_range(2.0..5.0)), Task::Depart(0)];
        let mut agent = Agent::new(Role::Vehicle, agent_type, size, pose, rng.random_range(2.5..4.5), tasks);
        (agent.stall, agent.parked) = (Some(s), true);
        world.stall_taken[s] = true;
        world.agents.push(agent);
    }
}

/// Whether a vehicle can enter at the gate: no vehicle near it, nobody on the entry lane.
fn gate_clear(world: &World) -> bool {
    let gate = world.roads.points[world.roads.gate];
    let lane = [gate[0] - vehicle::LANE_OFFSET, gate[1] - 2.0];
    world.agents.iter().filter(|a| a.active).all(|a| {
        let reach = if a.role == Role::Vehicle { 8.0 } else { 3.5 };
        (a.x - lane[0]).hypot(a.y - lane[1]) > reach
    })
}

fn spawn_arrival(world: &mut World, rng: &mut impl Rng) -> bool {
    let gate = world.roads.gate;
    let start = vehicle::Start { point: world.roads.points[gate], next: gate, edge: None };
    let probe = &world.stalls[0];
    let (agent_type, size) = layout::vehicle_type_and_size(probe, rng);
    let Some((stall, tasks)) = vehicle::plan_arrival(world, &start, size, rng) else { return false };
    let Some(Task::Follow(lane, _)) = tasks.first() else { return false };
    let p = lane.pose(0.0);
    let mut agent = Agent::new(Role::Vehicle, agent_type, size, Pose { theta: lane.heading(0.0), ..p }, rng.random_range(2.5..4.5), tasks);
    agent.stall = Some(stall);
    world.stall_taken[stall] = true;
    world.agents.push(agent);
    true
}

/// A pedestrian's walk from `from` to `to`, who tells vehicle `car` on arrival.
struct Walk {
    from: Place,
    to: Place,
    car: Option<usize>,
}

enum Spawned {
    Yes,
    /// The start is occupied.
    NotYet,
    /// There is no way.
    Never,
}

/// Places the pedestrian of `w` (pausing once on the way now and then) when its start is free.
fn spawn_walker(world: &mut World, w: &Walk, rng: &mut impl Rng) -> Spawned {
    let side = rng.random_range(0.45..0.6);
    let start = pedestrian::start_of(world, w.from);
    if !world.clear_for(&crate::scene::geometry::rectangle(start[0], start[1], 0.0, side, side), 0.3) {
        return Spawned::NotYet;
    }
    let Some(walk) = pedestrian::plan_walk(world, w.from, w.to, rng) else { return Spawned::Never };
    let speed = rng.random_range(1.0..1.5);
    let mut tasks = Vec::new();
    if rng.random::<f64>() < 0.25 && walk.length() > 6.0 {
        let at = rng.random_range(2.0..walk.length() - 2.0);
        tasks.extend([Task::Follow(walk.head(at), speed), Task::Wait(rng.random_range(1.5..6.0)), Task::Follow(walk.tail(at), speed)]);
    } else {
        tasks.push(Task::Follow(walk.clone(), speed));
    }
    tasks.extend(w.car.map(Task::Notify));
    tasks.push(Task::Leave);
    let p = walk.pose(0.0);
    world.agents.push(Agent::new(Role::Pedestrian, AgentType::Pedestrian, [side, side], p, speed, tasks));
    Spawned::Yes
}

fn random_exit(world: &World, rng: &mut impl Rng) -> usize {
    // A fifth of the pedestrians come and go through the entrance, the others over the lot's edges.
    let exits = &world.roads.edge_exits;
    if rng.random::<f64>() < 0.2 { world.roads.gate } else { exits[rng.random_range(1..exits.len())] }
}

fn handle(world: &mut World, event: Event, stats: &mut SimStats, waiting: &mut Vec<Walk>, rng: &mut impl Rng) {
    match event {
        Event::DriverOut { car } => {
            if let Some(s) = world.agents[car].stall {
                waiting.push(Walk { from: Place::Stall(s), to: Place::Node(random_exit(world, rng)), car: None });
            }
        }
        Event::DriverIn { car } => match world.agents[car].stall {
            Some(s) => waiting.push(Walk { from: Place::Node(random_exit(world, rng)), to: Place::Stall(s), car: Some(car) }),
            None => world.agents[car].tasks.retain(|t| !matches!(t, Task::WaitForDriver)),
        },
        Event::Replan { car } => {
            let plan = vehicle::start_of(world, car).and_then(|start| vehicle::plan_arrival(world, &start, world.agents[car].size, rng));
            match plan {
                Some((stall, tasks)) => {
                    if let Some(old) = world.agents[car].stall.replace(stall) {
                        world.stall_taken[old] = false;
                    }
                    world.stall_taken[stall] = true;
                    world.agents[car].tasks = tasks.into();
                }
                None => world.agents[car].tasks.extend([Task::Wait(5.0), Task::Replan]),
            }
        }
        Event::Depart { car, tries } => match vehicle::plan_departure(world, car, rng) {
            Some(tasks) => {
                stats.departures += 1;
                world.agents[car].tasks = tasks.into();
            }
            None if tries < 20 => world.agents[car].tasks.extend([Task::Wait(15.0), Task::Depart(tries + 1)]),
            None => world.agents[car].tasks.push_back(Task::Wait(f64::INFINITY)),
        },
    }
}

#[cfg(test)]
mod debug {
    #[test]
    fn whats_blocking() {
        let cfg = super::SimConfig { recordings: 1, minutes: 7.064, ..Default::default() };
        let _ = super::simulate_recording(&cfg, 0);
    }
}
