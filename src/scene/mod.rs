//! What a recording is (paper Sec. III-A): agents with a type, a size and per-frame states;
//! static obstacles; and the map, split into soft polylines (painted lines that may be crossed)
//! and hard polylines (parked vehicles, curbs and walls that may not). Imports nothing else of
//! the crate, so every reader, the simulator and the sample builder share one vocabulary.

pub mod geometry;
mod motion;

pub use motion::{MIN_STEP, states_from_positions};

use geometry::Point;
use serde::{Deserialize, Serialize};

/// The agent types of the DLP files. Type strings a reader does not know map to `Undefined`
/// (readers count them); the paper's classes are derived by [`AgentType::class`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum AgentType {
    Car,
    MediumVehicle,
    Bus,
    Pedestrian,
    Bicycle,
    Motorcycle,
    Undefined,
}

impl AgentType {
    pub const ALL: [AgentType; 7] = [
        AgentType::Car,
        AgentType::MediumVehicle,
        AgentType::Bus,
        AgentType::Pedestrian,
        AgentType::Bicycle,
        AgentType::Motorcycle,
        AgentType::Undefined,
    ];

    /// The spelling used by the DLP files.
    pub fn name(self) -> &'static str {
        match self {
            AgentType::Car => "Car",
            AgentType::MediumVehicle => "Medium Vehicle",
            AgentType::Bus => "Bus",
            AgentType::Pedestrian => "Pedestrian",
            AgentType::Bicycle => "Bicycle",
            AgentType::Motorcycle => "Motorcycle",
            AgentType::Undefined => "Undefined",
        }
    }

    pub fn from_name(name: &str) -> Option<AgentType> {
        AgentType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The paper's classes: vehicle = Car + Medium Vehicle + Bus (Sec. IV, DLP); two-wheelers are
    /// cyclists; Undefined is `Other` and is not predicted.
    pub fn class(self) -> Class {
        match self {
            AgentType::Car | AgentType::MediumVehicle | AgentType::Bus => Class::Vehicle,
            AgentType::Pedestrian => Class::Pedestrian,
            AgentType::Bicycle | AgentType::Motorcycle => Class::Cyclist,
            AgentType::Undefined => Class::Other,
        }
    }
}

/// The classes that the paper's tables report.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Class {
    Vehicle,
    Pedestrian,
    Cyclist,
    Other,
}

impl Class {
    pub const ALL: [Class; 4] = [Class::Vehicle, Class::Pedestrian, Class::Cyclist, Class::Other];

    pub fn name(self) -> &'static str {
        match self {
            Class::Vehicle => "vehicle",
            Class::Pedestrian => "pedestrian",
            Class::Cyclist => "cyclist",
            Class::Other => "other",
        }
    }
}

/// One agent at one frame, in the recording's metric frame. `speed` is SIGNED: negative while
/// reversing. `accel` is [lateral, tangential] in m/s², as the DLP files record it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct State {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub speed: f64,
    pub accel: [f64; 2],
}

/// Frames over which [`sign_speeds`] measures the displacement: 0.4 s at DLP's 25 Hz, long
/// enough that a drone tracker's jitter of a few centimetres cannot flip a reversing vehicle's
/// sign, short enough to catch a change of gear.
pub const SIGN_WINDOW: usize = 10;

/// Gives each speed (taken as absolute) the sign of the motion, as DLP files require: negative
/// when the displacement over the last [`SIGN_WINDOW`] frames points against the current heading
/// (only past frames, so no state depends on the future); the first frames look ahead instead, as
/// far as the track goes. Standing still counts as forward.
pub fn sign_speeds(states: &mut [State]) {
    let n = states.len();
    let backwards = |from: &State, to: &State, heading: f64| {
        let (s, c) = heading.sin_cos();
        (to.x - from.x) * c + (to.y - from.y) * s < 0.0
    };
    let signs: Vec<bool> = (0..n)
        .map(|i| match i.checked_sub(SIGN_WINDOW) {
            Some(j) => backwards(&states[j], &states[i], states[i].heading),
            None if i > 0 && n <= SIGN_WINDOW => backwards(&states[0], &states[i], states[i].heading),
            None => n > 1 && backwards(&states[i], &states[(i + SIGN_WINDOW).min(n - 1)], states[i].heading),
        })
        .collect();
    for (s, reversing) in states.iter_mut().zip(signs) {
        s.speed = if reversing { -s.speed.abs() } else { s.speed.abs() };
    }
}

/// One agent's track: its states on consecutive frames from `first_frame`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Track {
    pub agent_type: AgentType,
    /// [length, width] in metres.
    pub size: [f64; 2],
    pub first_frame: usize,
    pub states: Vec<State>,
}

impl Track {
    /// The state at `frame`, when the track covers it.
    pub fn state_at(&self, frame: usize) -> Option<&State> {
        frame.checked_sub(self.first_frame).and_then(|i| self.states.get(i))
    }

    pub fn last_frame(&self) -> usize {
        self.first_frame + self.states.len().saturating_sub(1)
    }
}

/// Something that never moves during the recording (a parked vehicle), with one pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Obstacle {
    pub agent_type: AgentType,
    pub size: [f64; 2],
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

impl Obstacle {
    pub fn outline(&self) -> [Point; 4] {
        geometry::rectangle(self.x, self.y, self.heading, self.size[0], self.size[1])
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Constraint {
    /// Painted lines: stall lines, aisle and lot markings. May be crossed.
    Soft,
    /// Parked vehicles, curbs, walls. Must not be crossed.
    Hard,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Polyline {
    pub constraint: Constraint,
    /// A closed polyline (an outline) joins its last point to its first.
    pub closed: bool,
    pub points: Vec<Point>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Map {
    pub polylines: Vec<Polyline>,
}

impl Map {
    pub fn count(&self, constraint: Constraint) -> usize {
        self.polylines.iter().filter(|p| p.constraint == constraint).count()
    }

    /// The map plus every obstacle as a closed hard outline.
    pub fn with_obstacles(mut self, obstacles: &[Obstacle]) -> Map {
        let outlines =
            obstacles.iter().map(|o| Polyline { constraint: Constraint::Hard, closed: true, points: o.outline().to_vec() });
        self.polylines.extend(outlines);
        self
    }
}

/// One recording: frames at `frame_rate`, the agents' tracks, the obstacles and the map (which
/// holds the obstacles' outlines as hard polylines too).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recording {
    pub name: String,
    /// Wall-clock start as the source gives it (DLP: "2020-08-08 10:08:03").
    pub start_time: String,
    /// Seconds from the recording start, one per frame, increasing.
    pub frame_times: Vec<f64>,
    pub tracks: Vec<Track>,
    pub obstacles: Vec<Obstacle>,
    pub map: Map,
}

impl Recording {
    pub fn frame_count(&self) -> usize {
        self.frame_times.len()
    }

    pub fn duration(&self) -> f64 {
        match (self.frame_times.first(), self.frame_times.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    /// Frames per second, from the mean frame step.
    pub fn frame_rate(&self) -> f64 {
        let n = self.frame_times.len();
        if n < 2 { 0.0 } else { (n - 1) as f64 / self.duration() }
    }
}
