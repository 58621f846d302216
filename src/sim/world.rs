//! The simulation state and its 25 Hz step. Each agent works through a queue of tasks (follow a
//! path, wait, manoeuvre into or out of a stall, hand over to a driver, leave). Agents move one
//! after another within a frame and never onto another agent's footprint, so no two footprints
//! ever overlap; they avoid having to stop hard by looking ahead:
//! - vehicles slow for anything in the corridor they will sweep before they could stop, and for
//!   pedestrians about to enter it; they cross junctions as [`super::junction`] allows ([`super::drive`]);
//! - a parking or leaving manoeuvre holds its [`Zone`] while it lasts;
//! - vehicles move first and claim where they could still stop; pedestrians then never step into
//!   such a claim, wait for vehicles about to pass, and step around standing ones ([`super::walk`]).

use super::junction::Junction;
use super::path::{Path, Pose, circle, circles_meet, overlap};
use super::roads::Roads;
use super::statics::{Statics, bounds};
use super::style::Style;
use crate::lot::Stall;
use crate::scene::geometry::{Point, rectangle};
use crate::scene::{AgentType, State};
use std::collections::VecDeque;

pub const DT: f64 = 0.04;
/// Speed limit while parking or leaving a stall, m/s.
const MANOEUVRE_SPEED: f64 = 1.2;
/// How far before its stall a vehicle announces its parking manoeuvre, metres.
const ANNOUNCE: f64 = 20.0;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Vehicle,
    Pedestrian,
}

#[derive(Clone, Debug)]
pub enum Task {
    /// Move along the path at up to the given speed; done when stopped at its end.
    Follow(Path, f64),
    /// Drive along the path and off its end, out of the scene.
    Exit(Path),
    /// Before a parking manoeuvre: check its paths are still clear, then hold its zone.
    /// When blocked by a newly parked vehicle, a leaving vehicle plans its departure again and an
    /// arriving one plans parking again.
    Manoeuvre {
        zone: [Point; 2],
        paths: Vec<Path>,
        leaving: bool,
    },
    Release(usize),
    Wait(f64),
    SetParked(bool),
    /// A parked vehicle sends for its driver, who walks to it from a lot edge.
    CallDriver,
    WaitForDriver,
    /// A parked vehicle's driver gets out and walks to a lot edge.
    DriverGetsOut,
    /// A driver tells their vehicle they have arrived.
    Notify(usize),
    /// Plan leaving the stall; the number counts earlier failed tries.
    Depart(u32),
    /// Plan parking again from here (the chosen stall became unreachable).
    Replan,
    Leave,
}

pub struct Agent {
    pub agent_type: AgentType,
    pub size: [f64; 2],
    pub role: Role,
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    /// Signed speed (negative when reversing) and [lateral, tangential] acceleration.
    pub speed: f64,
    pub accel: [f64; 2],
    pub tasks: VecDeque<Task>,
    /// Distance travelled along the current path, and the speed along it (≥ 0).
    pub s: f64,
    pub v: f64,
    pub style: Style,
    /// Pedestrians: sideways shift from their path while stepping around something, and the
    /// shift they come back to (beside a companion in a group).
    pub offset: f64,
    pub home: f64,
    /// Pedestrians: seconds left during which one who stepped aside keeps to the new line
    /// rather than stepping straight back (which would make it shuffle to and fro on the spot).
    pub aside: f64,
    /// Seconds spent unable to move along the current path: held up by pedestrians (`stuck`),
    /// and by anything at all (`held`, vehicles).
    pub stuck: f64,
    pub held: f64,
    /// The vehicle it is held up by (a body in its way, or a crossing it waits for), if any.
    pub waits_for: Option<usize>,
    /// A moving vehicle's footprints along its path over the next 1.5 s, and how many of them
    /// (from the first) lie within its stopping distance: pedestrians wait for the former and
    /// never step into the latter.
    pub claim: Vec<[Point; 4]>,
    pub claim_stop: usize,
    /// A circle holding the whole claim: every pedestrian tests every claim every frame, and
    /// most claims are far from it.
    pub claim_circle: (Point, f64),
    pub stall: Option<usize>,
    pub parked: bool,
    driver_here: bool,
    pub active: bool,
    pub first_frame: Option<usize>,
    pub states: Vec<State>,
}

impl Agent {
    /// The part of the claim within its stopping distance.
    pub fn claim_to_stop(&self) -> &[[Point; 4]] {
        &self.claim[..self.claim_stop.min(self.claim.len())]
    }

    pub fn new(role: Role, agent_type: AgentType, size: [f64; 2], pose: Pose, style: Style, tasks: Vec<Task>) -> Agent {
        Agent {
            agent_type,
            size,
            role,
            x: pose.x,
            y: pose.y,
            heading: pose.theta,
            speed: 0.0,
            accel: [0.0; 2],
            tasks: tasks.into(),
            s: 0.0,
            v: 0.0,
            style,
            offset: 0.0,
            home: 0.0,
            aside: 0.0,
            stuck: 0.0,
            held: 0.0,
            waits_for: None,
            claim: Vec::new(),
            claim_stop: 0,
            claim_circle: ([0.0; 2], 0.0),
            stall: None,
            parked: false,
            driver_here: false,
            active: true,
            first_frame: None,
            states: Vec::new(),
        }
    }

    pub fn footprint(&self) -> [Point; 4] {
        rectangle(self.x, self.y, self.heading, self.size[0], self.size[1])
    }
}

/// The area a parking or leaving manoeuvre sweeps. Its vehicle announces it on the way (others
/// then stop short of it and leave it), starts when it is empty and holds it until done.
pub struct Zone {
    pub rect: [Point; 2],
    pub holder: usize,
    pub started: bool,
    pub alive: bool,
}

pub fn boxes_meet(a: &[Point; 2], b: &[Point; 2]) -> bool {
    a[0][0] <= b[1][0] && b[0][0] <= a[1][0] && a[0][1] <= b[1][1] && b[0][1] <= a[1][1]
}

/// What happened that the caller (the scheduler) must act on.
pub enum Event {
    /// A pedestrian walks from vehicle `car`'s stall to a lot edge.
    DriverOut { car: usize },
    /// A pedestrian walks from a lot edge to vehicle `car`.
    DriverIn { car: usize },
    /// Vehicle `car` must plan parking again.
    Replan { car: usize },
    /// Vehicle `car` wants to leave: plan it (`tries` failed before).
    Depart { car: usize, tries: u32 },
}

pub struct World<'a> {
    pub agents: Vec<Agent>,
    pub zones: Vec<Zone>,
    pub junctions: Vec<Junction>,
    pub statics: Statics,
    pub stalls: &'a [Stall],
    pub roads: &'a Roads,
    /// Per stall: taken by an obstacle, or by an agent parked or heading there.
    pub stall_taken: Vec<bool>,
    /// Frames since the start of the recording (negative during warm-up).
    pub frame: i64,
    /// Times a vehicle had to stop at once because the way was unexpectedly blocked.
    pub hard_stops: usize,
    /// Pedestrians who left the scene after being hemmed in for [`GIVE_UP`] seconds.
    pub gave_up: usize,
    /// Drivers who gave up on their stall after standing held up beyond their patience.
    pub impatient: usize,
}

impl World<'_> {
    /// Announces vehicle `i`'s manoeuvre zone (once) and returns its index.
    fn announce(&mut self, i: usize, rect: [Point; 2]) -> usize {
        match self.zones.iter().position(|z| z.alive && z.holder == i) {
            Some(z) => z,
            None => {
                self.zones.push(Zone { rect, holder: i, started: false, alive: true });
                self.zones.len() - 1
            }
        }
    }

    /// Whether vehicle `me` may start a manoeuvre sweeping `rect` (announced as zone `mine`, or
    /// not announced): no zone started or announced earlier meets it, no vehicle crosses into it,
    /// and nobody stands in it or could not stop before it.
    fn zone_free(&self, rect: &[Point; 2], me: usize, mine: Option<usize>) -> bool {
        let zone_busy =
            self.zones.iter().enumerate().any(|(k, o)| {
                o.alive && o.holder != me && (o.started || mine.is_none_or(|m| k < m)) && boxes_meet(&o.rect, rect)
            });
        let crossing = self.junctions.iter().any(|j| j.busy_near(rect, me));
        let occupied = self.agents.iter().enumerate().any(|(j, a)| {
            let moving = a.speed.abs() > 0.05;
            let claimed = moving && a.claim_to_stop().iter().any(|c| boxes_meet(&bounds(c), rect));
            j != me && a.active && !a.parked && (claimed || boxes_meet(&bounds(&a.footprint()), rect))
        });
        !zone_busy && !crossing && !occupied
    }

    /// Runs the front tasks of every active agent for one frame, then records the frame.
    /// Vehicles move first and claim where they could still stop; pedestrians then keep out of it.
    pub fn step(&mut self, events: &mut Vec<Event>) {
        for role in [Role::Vehicle, Role::Pedestrian] {
            for i in 0..self.agents.len() {
                if self.agents[i].active && self.agents[i].role == role {
                    self.act(i, events);
                }
            }
        }
        if self.frame >= 0 {
            let f = self.frame as usize;
            for a in self.agents.iter_mut().filter(|a| a.active) {
                a.first_frame.get_or_insert(f);
                a.states.push(State { x: a.x, y: a.y, heading: a.heading, speed: a.speed, accel: a.accel });
            }
        }
        self.frame += 1;
    }

    fn act(&mut self, i: usize, events: &mut Vec<Event>) {
        // Set again by whatever holds it up this frame.
        self.agents[i].waits_for = None;
        if self.out_of_patience(i) {
            // Whatever holds it up (a queue, a manoeuvre in its way), the driver tries another
            // stall from where it stands; the old plan, its zone and unentered junctions go.
            self.impatient += 1;
            self.agents[i].held = 0.0;
            self.agents[i].tasks.clear();
            for z in self.zones.iter_mut().filter(|z| z.holder == i && !z.started) {
                z.alive = false;
            }
            self.drop_unreached(i, &[]);
            if let Some(stall) = self.agents[i].stall.take() {
                self.stall_taken[stall] = false;
            }
            self.stand(i);
            // The new plan starts where the vehicle stands, at the start of its first path.
            self.agents[i].s = 0.0;
            events.push(Event::Replan { car: i });
            return;
        }
        // Instant tasks run in the same frame; a task that takes time ends the loop.
        loop {
            let Some(task) = self.agents[i].tasks.pop_front() else {
                self.agents[i].active = false;
                return;
            };
            let keep = match task {
                Task::Follow(path, vmax) => match self.agents[i].role {
                    Role::Vehicle if path.length() - self.agents[i].s < ANNOUNCE => {
                        if let Some(Task::Manoeuvre { zone, .. }) = self.agents[i].tasks.front() {
                            let zone = *zone;
                            self.announce(i, zone);
                        }
                        self.drive(i, &path, vmax, true)
                    }
                    Role::Vehicle => self.drive(i, &path, vmax, true),
                    Role::Pedestrian => self.walk(i, &path, vmax),
                }
                .then_some(Task::Follow(path, vmax)),
                Task::Exit(path) => {
                    if !self.drive(i, &path, f64::INFINITY, false) {
                        continue;
                    }
                    Some(Task::Exit(path))
                }
                Task::Manoeuvre { zone, paths, leaving } => {
                    // Arrivals announced their zone on the way; a vehicle leaving its stall waits
                    // for a gap in the traffic instead.
                    let announced = self.zones.iter().position(|z| z.alive && z.holder == i);
                    let size = self.agents[i].size;
                    let clear = paths.iter().all(|p| !self.parked_in_the_way(i, p, size));
                    if !clear {
                        if let Some(z) = announced {
                            self.zones[z].alive = false;
                        }
                        events.push(if leaving { Event::Depart { car: i, tries: 1 } } else { Event::Replan { car: i } });
                        None
                    } else if self.zone_free(&zone, i, announced) {
                        // The manoeuvre zone keeps others out; junctions are given back.
                        self.leave_junctions(i);
                        let z = self.announce(i, zone);
                        self.zones[z].started = true;
                        let a = &mut self.agents[i];
                        a.parked = false;
                        a.tasks.push_front(Task::Release(z));
                        for p in paths.into_iter().rev() {
                            a.tasks.push_front(Task::Follow(p, MANOEUVRE_SPEED));
                        }
                        continue;
                    } else {
                        self.stand(i);
                        self.agents[i].held += DT;
                        Some(Task::Manoeuvre { zone, paths, leaving })
                    }
                }
                Task::Release(z) => {
                    self.zones[z].alive = false;
                    continue;
                }
                Task::Wait(t) => {
                    self.stand(i);
                    (t > DT).then_some(Task::Wait(t - DT))
                }
                Task::SetParked(p) => {
                    self.agents[i].parked = p;
                    continue;
                }
                Task::CallDriver => {
                    events.push(Event::DriverIn { car: i });
                    continue;
                }
                Task::WaitForDriver => {
                    self.stand(i);
                    (!std::mem::take(&mut self.agents[i].driver_here)).then_some(Task::WaitForDriver)
                }
                Task::DriverGetsOut => {
                    events.push(Event::DriverOut { car: i });
                    continue;
                }
                Task::Notify(car) => {
                    self.agents[car].driver_here = true;
                    continue;
                }
                Task::Depart(tries) => {
                    self.stand(i);
                    events.push(Event::Depart { car: i, tries });
                    None
                }
                Task::Replan => {
                    events.push(Event::Replan { car: i });
                    None
                }
                Task::Leave => {
                    self.agents[i].active = false;
                    if let Some(stall) = self.agents[i].stall {
                        self.stall_taken[stall] = false;
                    }
                    self.leave_junctions(i);
                    for z in self.zones.iter_mut().filter(|z| z.holder == i) {
                        z.alive = false;
                    }
                    None
                }
            };
            if let Some(t) = keep {
                self.agents[i].tasks.push_front(t);
            }
            return;
        }
    }

    /// Whether vehicle `i`, on its way to a stall (or searching for one) and standing in an aisle
    /// along it, has been held up for longer than its driver's patience.
    fn out_of_patience(&self, i: usize) -> bool {
        let a = &self.agents[i];
        // Cheap checks first: this runs for every agent every frame.
        if a.role != Role::Vehicle || a.held <= a.style.patience {
            return false;
        }
        let on_the_way = a.stall.is_some_and(|_| a.tasks.iter().any(|t| matches!(t, Task::Manoeuvre { leaving: false, .. })))
            || a.tasks.iter().any(|t| matches!(t, Task::Replan));
        let in_aisle = crate::lot::AISLE_Y.iter().any(|y| (a.y - y).abs() < 3.0) && a.heading.sin().abs() < 0.15;
        let moving_task = matches!(a.tasks.front(), Some(Task::Follow(..) | Task::Exit(..) | Task::Manoeuvre { .. }));
        on_the_way && in_aisle && moving_task
    }

    pub(super) fn stand(&mut self, i: usize) {
        let a = &mut self.agents[i];
        a.claim.clear();
        a.accel = [0.0, -a.speed / DT];
        (a.v, a.speed) = (0.0, 0.0);
    }

    /// Whether a parked vehicle or a static outline now stands in the way of `path`.
    pub fn parked_in_the_way(&self, me: usize, path: &Path, size: [f64; 2]) -> bool {
        let parked: Vec<[Point; 4]> = self
            .agents
            .iter()
            .enumerate()
            .filter(|(j, a)| *j != me && a.active && a.parked)
            .map(|(_, a)| a.footprint())
            .collect();
        path.footprints(size, 0.25).any(|f| self.statics.hits(&f) || parked.iter().any(|o| overlap(&f, o)))
    }

    /// Whether `f` would overlap another active agent (or, for pedestrians, a static outline).
    pub(super) fn collides(&self, i: usize, f: &[Point; 4], with_statics: bool) -> bool {
        // Agents too far away to touch `f` are passed over before their footprints are made.
        let around = circle(f);
        let close = |a: &Agent| circles_meet(around, ([a.x, a.y], (a.size[0] * a.size[0] + a.size[1] * a.size[1]).sqrt() / 2.0));
        let others = self.agents.iter().enumerate().filter(|(j, a)| *j != i && a.active && close(a));
        others.map(|(_, a)| a.footprint()).any(|o| overlap(f, &o)) || (with_statics && self.statics.hits(f))
    }

    /// Whether a new agent's footprint `f` would be clear of everyone, with `margin` metres.
    pub fn clear_for(&self, f: &[Point; 4], margin: f64) -> bool {
        let grown = |r: &[Point; 4]| {
            let c = [(r[0][0] + r[2][0]) / 2.0, (r[0][1] + r[2][1]) / 2.0];
            r.map(|p| {
                let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
                let l = dx.hypot(dy).max(1e-9);
                [p[0] + dx / l * margin, p[1] + dy / l * margin]
            })
        };
        !self.collides(usize::MAX, &grown(f), false)
    }
}
