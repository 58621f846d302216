//! Who enters the scene and when: vehicles parked at the start whose drivers come back, arrivals
//! at the gate, drivers walking to and from their cars, pedestrians crossing the lot — and the
//! scheduler's answers to the events agents raise (a driver gets out, a vehicle must plan again).

use super::SimStats;
use super::layout;
use super::path::Pose;
use super::pedestrian::{self, Place};
use super::style::Style;
use super::vehicle;
use super::world::{Agent, Event, Role, Task, World};
use crate::scene::AgentType;
use rand::Rng;

/// Vehicles parked at the start whose drivers come back at random times and drive off.
pub fn park_departing(world: &mut World, count: f64, horizon: f64, rng: &mut impl Rng) {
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
        let tasks = vec![
            Task::Wait(rng.random_range(0.0..horizon - 30.0)),
            Task::CallDriver,
            Task::WaitForDriver,
            Task::Wait(rng.random_range(2.0..5.0)),
            Task::Depart(0),
        ];
        let mut agent = Agent::new(Role::Vehicle, agent_type, size, pose, Style::vehicle(rng), tasks);
        (agent.stall, agent.parked) = (Some(s), true);
        world.stall_taken[s] = true;
        world.agents.push(agent);
    }
}

/// Whether a vehicle can enter at the gate: no vehicle near it, nobody on the entry lane.
pub fn gate_clear(world: &World) -> bool {
    let gate = world.roads.points[world.roads.gate];
    let lane = [gate[0] - vehicle::LANE_OFFSET, gate[1] - 2.0];
    world.agents.iter().filter(|a| a.active).all(|a| {
        // Pedestrians on the sidewalk beside the lane do not hold a car back.
        let reach = if a.role == Role::Vehicle { 5.5 } else { 2.5 };
        (a.x - lane[0]).hypot(a.y - lane[1]) > reach
    })
}

/// Places an arriving vehicle at the gate with its plan; false when it finds no way in.
pub fn spawn_arrival(world: &mut World, stats: &mut SimStats, rng: &mut impl Rng) -> bool {
    let gate = world.roads.gate;
    let start = vehicle::Start { point: world.roads.points[gate], next: gate, edge: None, at: None };
    let probe = &world.stalls[0];
    let (agent_type, size) = layout::vehicle_type_and_size(probe, rng);
    let style = Style::vehicle(rng);
    let Some(plan) = vehicle::plan_arrival(world, &start, size, style.lateral, true, rng) else {
        return false;
    };
    let Some(Task::Follow(lane, _) | Task::Exit(lane)) = plan.tasks.first() else {
        return false;
    };
    let p = lane.pose(0.0);
    // Nobody may stand where the vehicle appears (the gate check looks a little way in).
    if !world.clear_for(&crate::scene::geometry::rectangle(p.x, p.y, lane.heading(0.0), size[0], size[1]), 0.3) {
        return false;
    }
    let mut agent = Agent::new(Role::Vehicle, agent_type, size, Pose { theta: lane.heading(0.0), ..p }, style, plan.tasks);
    agent.stall = plan.stall;
    stats.searches += plan.stall.is_none() as usize;
    if let Some(stall) = plan.stall {
        world.stall_taken[stall] = true;
    }
    world.agents.push(agent);
    true
}

/// A pedestrian's walk from `from` to `to`, who tells vehicle `car` on arrival.
pub struct Walk {
    pub from: Place,
    pub to: Place,
    pub car: Option<usize>,
}

pub enum Spawned {
    Yes,
    /// The start is occupied.
    NotYet,
    /// There is no way.
    Never,
}

/// The share of walks made by a small group (two or three people side by side).
const GROUPS: f64 = 0.22;

/// Places the pedestrian of `w` (pausing once on the way now and then, and sometimes with one or
/// two companions) when its start is free.
pub fn spawn_walker(world: &mut World, w: &Walk, rng: &mut impl Rng) -> Spawned {
    let side = rng.random_range(0.45..0.6);
    let start = pedestrian::start_of(world, w.from);
    if !world.clear_for(&crate::scene::geometry::rectangle(start[0], start[1], 0.0, side, side), 0.1) {
        return Spawned::NotYet;
    }
    let style = Style::pedestrian(rng);
    let Some(walk) = pedestrian::plan_walk(world, w.from, w.to, style.lateral, rng) else {
        return Spawned::Never;
    };
    // The body as it will stand, turned along its walk, clear of everyone and every outline.
    let p = walk.pose(0.0);
    let body = crate::scene::geometry::rectangle(p.x, p.y, p.theta, side, side);
    if !world.clear_for(&body, 0.05) || world.statics.hits(&body) {
        return Spawned::NotYet;
    }
    let mut tasks = Vec::new();
    if rng.random::<f64>() < 0.3 && walk.length() > 6.0 {
        let at = rng.random_range(2.0..walk.length() - 2.0);
        tasks.extend([
            Task::Follow(walk.head(at), f64::INFINITY),
            Task::Wait(rng.random_range(1.5..8.0)),
            Task::Follow(walk.tail(at), f64::INFINITY),
        ]);
    } else {
        tasks.push(Task::Follow(walk.clone(), f64::INFINITY));
    }
    // Companions walk the same way at the same pace, beside the first, and do not tell the car.
    let companions = if rng.random::<f64>() < GROUPS { rng.random_range(1..=2) } else { 0 };
    for k in 0..companions {
        let shift = if k == 0 { 0.75 } else { -0.75 };
        let (sn, cs) = p.theta.sin_cos();
        let at = Pose { x: p.x - sn * shift, y: p.y + cs * shift, theta: p.theta };
        let body = crate::scene::geometry::rectangle(at.x, at.y, at.theta, side, side);
        if !world.clear_for(&body, 0.05) || world.statics.hits(&body) {
            continue;
        }
        let mut own = tasks.clone();
        own.push(Task::Leave);
        let mut agent = Agent::new(Role::Pedestrian, AgentType::Pedestrian, [side, side], at, style.clone(), own);
        (agent.offset, agent.home) = (shift, shift);
        world.agents.push(agent);
    }
    tasks.extend(w.car.map(Task::Notify));
    tasks.push(Task::Leave);
    world.agents.push(Agent::new(Role::Pedestrian, AgentType::Pedestrian, [side, side], p, style, tasks));
    Spawned::Yes
}

pub fn random_exit(world: &World, rng: &mut impl Rng) -> usize {
    // A fifth of the pedestrians come and go through the entrance, the others over the lot's edges.
    let exits = &world.roads.edge_exits;
    if rng.random::<f64>() < 0.2 { world.roads.gate } else { exits[rng.random_range(1..exits.len())] }
}

/// The lot edge exit nearest to exit `a`.
pub fn next_exit(world: &World, a: usize) -> usize {
    let d = |n: usize| crate::scene::geometry::distance(world.roads.points[n], world.roads.points[a]);
    world.roads.edge_exits.iter().copied().filter(|&n| n != a).min_by(|&x, &y| d(x).total_cmp(&d(y))).unwrap_or(a)
}

/// Where a driver walks to or comes from: mostly the lot edge nearest their stall.
fn driver_exit(world: &World, stall: usize, rng: &mut impl Rng) -> usize {
    let c = world.stalls[stall].center;
    let nearest = world.roads.edge_exits.iter().copied().min_by(|&a, &b| {
        let d = |n: usize| crate::scene::geometry::distance(world.roads.points[n], c);
        d(a).total_cmp(&d(b))
    });
    match nearest {
        Some(n) if rng.random::<f64>() < 0.8 => n,
        _ => random_exit(world, rng),
    }
}

pub fn handle(world: &mut World, event: Event, stats: &mut SimStats, waiting: &mut Vec<Walk>, rng: &mut impl Rng) {
    match event {
        Event::DriverOut { car } => {
            if let Some(s) = world.agents[car].stall {
                waiting.push(Walk { from: Place::Stall(s), to: Place::Node(driver_exit(world, s, rng)), car: None });
            }
        }
        Event::DriverIn { car } => match world.agents[car].stall {
            Some(s) => waiting.push(Walk { from: Place::Node(driver_exit(world, s, rng)), to: Place::Stall(s), car: Some(car) }),
            None => world.agents[car].tasks.retain(|t| !matches!(t, Task::WaitForDriver)),
        },
        Event::Replan { car } if world.agents[car].stall.is_none() && rng.random::<f64>() < vehicle::GIVE_UP_SEARCH => {
            match vehicle::plan_exit(world, car, rng) {
                Some(tasks) => {
                    stats.searches_given_up += 1;
                    world.agents[car].tasks = tasks.into();
                }
                None => stand_or_turn(world, car, 2.0, stats),
            }
        }
        Event::Replan { car } => {
            let (size, lateral) = (world.agents[car].size, world.agents[car].style.lateral);
            let plan =
                vehicle::start_of(world, car).and_then(|start| vehicle::plan_arrival(world, &start, size, lateral, false, rng));
            match plan {
                Some(plan) => {
                    stats.searches += plan.stall.is_none() as usize;
                    if let Some(old) = std::mem::replace(&mut world.agents[car].stall, plan.stall) {
                        world.stall_taken[old] = false;
                    }
                    if let Some(stall) = plan.stall {
                        world.stall_taken[stall] = true;
                    }
                    world.agents[car].tasks = plan.tasks.into();
                }
                None => match (world.agents[car].stall, vehicle::plan_exit(world, car, rng)) {
                    (None, Some(tasks)) => {
                        stats.searches_given_up += 1;
                        world.agents[car].tasks = tasks.into();
                    }
                    (None, None) => stand_or_turn(world, car, 5.0, stats),
                    _ => world.agents[car].tasks.extend([Task::Wait(5.0), Task::Replan]),
                },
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

/// A searching driver with nowhere to go from here turns round at a dead end, or backs up a
/// little where that is clear, or else pulls up; then plans again (after `seconds`, pulled up).
fn stand_or_turn(world: &mut World, car: usize, seconds: f64, stats: &mut SimStats) {
    let tasks = match vehicle::turn_around(world, car) {
        Some(tasks) => {
            stats.turned_round += 1;
            tasks
        }
        None => vehicle::back_off(world, car).unwrap_or_else(|| vehicle::pull_up(&world.agents[car], seconds)),
    };
    world.agents[car].tasks = tasks.into();
}
