//! The paper's ego-centric samples (Sec. III-B): for each ego vehicle and current time with a
//! full history, every vehicle, pedestrian and cyclist within the radius in the ego frame, with
//! the 12-dimensional state per history step, the future to predict, and the nearest soft and
//! hard map polylines (or, for data without an ego, centred on every agent: [`Centre`]). Built from [`crate::scene::Recording`]s, split by recording, cached in a
//! compact binary file so that training never re-parses JSON.

mod build;
mod cache;
mod features;
mod frame;
mod padded;
mod polylines;
mod split;

pub use build::{BuildStats, build_recording, build_set, frame_step, scene_sample, scene_sample_with};
pub use cache::{content_hash_of, read_cache, read_cache_split, write_cache};
pub use features::{FEATURES, agent_features};
pub use frame::EgoFrame;
pub use padded::Padded;
pub use polylines::{Piece, pieces};
pub use split::{Split, SplitName, content_hash};

use crate::scene::{AgentType, Constraint};
use serde::{Deserialize, Serialize};

/// Everything that decides what a sample is. Stored with every cache and model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SampleConfig {
    /// T_p: history steps, the current one included.
    pub history: usize,
    /// T_f: future steps to predict.
    pub future: usize,
    /// Seconds between steps.
    pub dt: f64,
    /// Agents and polylines within this distance of the ego (at the current time) are included.
    pub radius: f64,
    /// Agents beyond this many (the farthest) are left out; counted.
    pub max_agents: usize,
    pub max_soft: usize,
    pub max_hard: usize,
    /// Points per polyline piece.
    pub polyline_points: usize,
    /// Open polylines are cut into pieces of at most this length, metres.
    pub piece_length: f64,
    /// Current times are every `stride` steps.
    pub stride: usize,
    /// An ego that gets less than this far from where it was at the start of the window (metres,
    /// over history and future) gives no sample: parked egos would make the task trivial.
    pub min_ego_travel: f64,
    /// Whose frame samples are centred on. Left out of the stored JSON when it is the paper's
    /// choice, so that caches made before it existed keep their content hash.
    #[serde(skip_serializing_if = "Centre::is_vehicles")]
    pub centre: Centre,
}

/// The agents that samples are centred on (each such agent is a sample's ego, `agents[0]`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Centre {
    /// Every moving vehicle (the paper's ego vehicles, Sec. III-B).
    #[default]
    Vehicles,
    /// Every vehicle, pedestrian and cyclist with a complete window: for data without an ego,
    /// such as pedestrian-only tables.
    Agents,
}

impl Centre {
    fn is_vehicles(&self) -> bool {
        *self == Centre::Vehicles
    }

    /// Whether an agent of `class` centres samples.
    pub fn takes(self, class: crate::scene::Class) -> bool {
        use crate::scene::Class;
        match self {
            Centre::Vehicles => class == Class::Vehicle,
            Centre::Agents => class != Class::Other,
        }
    }
}

impl Default for SampleConfig {
    fn default() -> SampleConfig {
        SampleConfig {
            history: 10,
            future: 10,
            dt: 0.4,
            radius: 20.0,
            max_agents: 64,
            max_soft: 64,
            max_hard: 48,
            polyline_points: 8,
            piece_length: 6.0,
            stride: 1,
            min_ego_travel: 1.0,
            centre: Centre::Vehicles,
        }
    }
}

impl SampleConfig {
    /// The pedestrian benchmarks' settings (ETH/UCY): 8 observed steps (the current one included)
    /// and 12 predicted, 0.4 s apart, centred on every agent whatever it does.
    pub fn pedestrian_benchmark() -> SampleConfig {
        SampleConfig { history: 8, future: 12, dt: 0.4, centre: Centre::Agents, min_ego_travel: 0.0, ..SampleConfig::default() }
    }

    pub fn validate(&self) -> crate::Result<()> {
        let bad = |what: &str| Err(crate::Error::Invalid(format!("sample configuration: {what}")));
        if self.history < 2 || self.future < 1 {
            return bad("history must be at least 2 steps and future at least 1");
        }
        if !(self.dt > 0.0 && self.radius > 0.0 && self.piece_length > 0.0 && self.min_ego_travel >= 0.0) {
            return bad("dt, radius and piece_length must be positive, min_ego_travel not negative");
        }
        if self.polyline_points < 2 || self.stride == 0 || self.max_agents == 0 {
            return bad("polyline_points must be at least 2, stride and max_agents at least 1");
        }
        Ok(())
    }
}

/// One agent of a sample, in the sample's ego frame.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentSample {
    /// Index of the agent's track in its recording.
    pub track: u32,
    pub agent_type: AgentType,
    pub size: [f32; 2],
    /// T_p × [`FEATURES`] (see [`agent_features`]); rows of invalid steps are zero.
    pub history: Vec<[f32; FEATURES]>,
    pub history_valid: Vec<bool>,
    /// T_f future positions; entries of invalid steps are zero.
    pub future: Vec<[f32; 2]>,
    pub future_valid: Vec<bool>,
}

/// An agent that stays within this distance of its current position over its whole window
/// (history and future) stands still, metres: well outside a tracker's jitter, well inside the
/// travel of anything that moves at walking pace for a second.
pub const STILL_RADIUS: f32 = 0.5;

impl AgentSample {
    /// Whether the whole future is known: only such agents are scored.
    pub fn scored(&self) -> bool {
        self.future_valid.iter().all(|v| *v)
    }

    /// Whether the agent stands still over its whole window (see [`STILL_RADIUS`]).
    pub fn still(&self) -> bool {
        let Some(now) = self.history.last().map(|h| [h[0], h[1]]) else {
            return true;
        };
        let near = |p: [f32; 2]| (p[0] - now[0]).hypot(p[1] - now[1]) <= STILL_RADIUS;
        let past = self.history.iter().zip(&self.history_valid).filter(|(_, v)| **v).all(|(h, _)| near([h[0], h[1]]));
        let future = self.future.iter().zip(&self.future_valid).filter(|(_, v)| **v).all(|(p, _)| near(*p));
        past && future
    }
}

/// One sample: the ego (always `agents[0]`) at `frame` of recording `recording`.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub recording: u32,
    pub frame: u32,
    pub ego: EgoFrame,
    pub agents: Vec<AgentSample>,
    /// Indices into the recording's polyline pieces, nearest first.
    pub soft: Vec<u32>,
    pub hard: Vec<u32>,
}

/// A recording's name and its map cut into pieces (world frame), shared by its samples.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingMap {
    pub name: String,
    pub pieces: Vec<Piece>,
}

/// Samples with everything needed to use them: their configuration, the recordings' maps and
/// the split.
#[derive(Clone, Debug, PartialEq)]
pub struct SampleSet {
    pub config: SampleConfig,
    pub recordings: Vec<RecordingMap>,
    pub samples: Vec<Sample>,
    pub split: Split,
}

impl SampleSet {
    /// A sample's polylines of one kind in its ego frame.
    pub fn polylines(&self, sample: &Sample, constraint: Constraint) -> Vec<Vec<[f32; 2]>> {
        self.pieces(sample, constraint)
            .map(|p| p.points.iter().map(|&q| sample.ego.to_ego(q).map(|v| v as f32)).collect())
            .collect()
    }

    /// The map pieces of `constraint` that `sample` sees, nearest first (world coordinates).
    pub fn pieces<'s>(&'s self, sample: &'s Sample, constraint: Constraint) -> impl Iterator<Item = &'s Piece> + 's {
        let ids = if constraint == Constraint::Soft { &sample.soft } else { &sample.hard };
        let pieces = &self.recordings[sample.recording as usize].pieces;
        ids.iter().map(move |&i| &pieces[i as usize])
    }

    /// The set with the samples of one split only.
    pub fn keep(mut self, which: SplitName) -> SampleSet {
        let (split, recordings) = (&self.split, &self.recordings);
        self.samples.retain(|s| split.contains(which, &recordings[s.recording as usize].name));
        self
    }

    /// The set without the samples of one split.
    pub fn without(mut self, which: SplitName) -> SampleSet {
        let (split, recordings) = (&self.split, &self.recordings);
        self.samples.retain(|s| !split.contains(which, &recordings[s.recording as usize].name));
        self
    }

    /// The samples of one split.
    pub fn of_split(&self, which: SplitName) -> impl Iterator<Item = &Sample> {
        self.samples.iter().filter(move |s| self.split.contains(which, &self.recordings[s.recording as usize].name))
    }
}

/// The paper's agent-count buckets (Table V).
pub const BUCKETS: [(usize, usize); 6] = [(1, 4), (5, 9), (10, 14), (15, 19), (20, 24), (25, usize::MAX)];

/// The Table V bucket of a sample with `agents` agents (the ego included).
pub fn bucket_of(agents: usize) -> usize {
    BUCKETS.iter().position(|(lo, hi)| (*lo..=*hi).contains(&agents)).unwrap_or(0)
}

/// How many of `samples` fall in each Table V bucket.
pub fn bucket_counts<'a>(samples: impl Iterator<Item = &'a Sample>) -> [usize; BUCKETS.len()] {
    let mut counts = [0; BUCKETS.len()];
    samples.for_each(|s| counts[bucket_of(s.agents.len())] += 1);
    counts
}

pub fn bucket_label(b: usize) -> String {
    match BUCKETS[b] {
        (lo, usize::MAX) => format!(">={lo}"),
        (lo, hi) => format!("{lo}-{hi}"),
    }
}
