//! What a stream session remembers: per tracker id the states of the last few seconds (bounded,
//! expiring), and the map, cut into the model's pieces once. Each frame becomes the model's
//! input by resampling every agent's states at the model's step (T_p steps of `dt`, the last at
//! the frame's time) and choosing centres for the ego-centric scenes so that every agent with
//! enough history lies within the radius of one.

use super::messages::StreamFrame;
use crate::api::MAX_EXTENT;
use crate::api::dto::{PostedAgent, PostedPolyline, PostedState, Skipped};
use crate::api::error::{ApiError, ApiResult, ErrorKind};
use crate::api::posted::{agent_type, map_of, recording, tracks_of};
use crate::sample::{RecordingMap, Sample, SampleConfig, SampleSet, pieces, scene_sample_with};
use crate::scene::{Class, Map, Recording};
use std::collections::{BTreeMap, VecDeque};
use std::sync::Arc;

/// Agents in one frame, and tracker ids remembered at once.
pub const MAX_FRAME_AGENTS: usize = 256;
pub const MAX_TRACKS: usize = 512;
/// States kept per agent: a whole history at up to 25 frames a second.
pub const MAX_STATES: usize = 128;

#[derive(Clone, Copy, Debug)]
struct Seen {
    time: f64,
    x: f64,
    y: f64,
    heading: Option<f64>,
    speed: Option<f64>,
}

struct History {
    agent_type: String,
    size: Option<[f64; 2]>,
    states: VecDeque<Seen>,
}

/// One frame made the model's input: the recording of T_p steps, its scenes, which scene and
/// place predicts each agent, and the agents left waiting.
pub struct Scenes {
    pub recording: Recording,
    /// The session's map, as the samples refer to it.
    pub set: Arc<SampleSet>,
    pub samples: Vec<Sample>,
    /// Per predicted agent: its id, its scene and its index there.
    pub predicted: Vec<(String, usize, usize)>,
    pub waiting: Vec<Skipped>,
}

pub struct Session {
    cfg: SampleConfig,
    tracks: BTreeMap<String, History>,
    /// No samples: the map pieces the scenes refer to.
    set: Arc<SampleSet>,
    /// The first point the session saw: every later one lies within the posted-scene extent of it.
    anchor: Option<[f64; 2]>,
    last_time: Option<f64>,
}

impl Session {
    pub fn new(cfg: SampleConfig) -> Session {
        let set = map_set(&cfg, &Map::default());
        Session { cfg, tracks: BTreeMap::new(), set, anchor: None, last_time: None }
    }

    /// Replaces the map (checked as a posted scene's polylines are, and cut once).
    pub fn set_map(&mut self, polylines: &[PostedPolyline]) -> ApiResult<()> {
        let anchor = *self.anchor.get_or_insert(polylines.first().and_then(|p| p.points.first().copied()).unwrap_or_default());
        self.set_trusted_map(&map_of(polylines, anchor, self.cfg.piece_length)?);
        Ok(())
    }

    /// Replaces the map with one read from a served dataset.
    pub fn set_trusted_map(&mut self, map: &Map) {
        self.set = map_set(&self.cfg, map);
    }

    /// Takes in a frame's states; agents not seen for a whole history are forgotten.
    pub fn observe(&mut self, frame: &StreamFrame) -> ApiResult<()> {
        if !frame.time.is_finite() || self.last_time.is_some_and(|t| frame.time <= t) {
            return Err(ApiError::invalid(format!(
                "time: {} is not after the previous frame's {}",
                frame.time,
                self.last_time.unwrap_or(f64::NAN)
            )));
        }
        if frame.agents.len() > MAX_FRAME_AGENTS {
            return Err(ApiError::new(
                ErrorKind::TooLarge,
                format!("agents: {} agents, the limit is {MAX_FRAME_AGENTS}", frame.agents.len()),
            ));
        }
        for (i, a) in frame.agents.iter().enumerate() {
            agent_type(&a.agent_type, &format!("agents[{i}].agent_type"))?;
            if frame.agents[..i].iter().any(|b| b.id == a.id) {
                return Err(ApiError::invalid(format!("agents[{i}].id: `{}` appears twice in the frame", a.id)));
            }
        }
        let horizon = frame.time - self.cfg.history as f64 * self.cfg.dt;
        self.tracks.retain(|_, h| h.states.back().is_some_and(|s| s.time >= horizon));
        let new = frame.agents.iter().filter(|a| !self.tracks.contains_key(&a.id)).count();
        if self.tracks.len() + new > MAX_TRACKS {
            return Err(ApiError::new(
                ErrorKind::TooLarge,
                format!("agents: more than {MAX_TRACKS} tracker ids within a history"),
            ));
        }
        let anchor = *self.anchor.get_or_insert(frame.agents.first().map(|a| [a.x, a.y]).unwrap_or_default());
        for (i, a) in frame.agents.iter().enumerate() {
            let d = (a.x - anchor[0]).hypot(a.y - anchor[1]);
            if d.is_nan() || d > MAX_EXTENT {
                return Err(ApiError::new(
                    ErrorKind::TooLarge,
                    format!("agents[{i}]: {d:.0} m from where the session started, the limit is {MAX_EXTENT} m"),
                ));
            }
        }
        for a in &frame.agents {
            let h = self.tracks.entry(a.id.clone()).or_insert_with(|| History {
                agent_type: a.agent_type.clone(),
                size: a.size,
                states: VecDeque::new(),
            });
            (h.agent_type, h.size) = (a.agent_type.clone(), a.size.or(h.size));
            h.states.push_back(Seen { time: frame.time, x: a.x, y: a.y, heading: a.heading, speed: a.speed });
            while h.states.len() > MAX_STATES || h.states.front().is_some_and(|s| s.time < horizon - self.cfg.dt) {
                h.states.pop_front();
            }
        }
        self.last_time = Some(frame.time);
        Ok(())
    }

    /// The agents of `frame` as the model's scenes.
    pub fn scenes(&self, frame: &StreamFrame) -> ApiResult<Scenes> {
        let (t_p, dt) = (self.cfg.history, self.cfg.dt);
        let agents: Vec<PostedAgent> = frame
            .agents
            .iter()
            .map(|a| {
                let h = &self.tracks[&a.id];
                PostedAgent {
                    id: Some(a.id.clone()),
                    agent_type: h.agent_type.clone(),
                    size: h.size,
                    history: resampled(h, frame.time, t_p, dt),
                }
            })
            .collect();
        let tracks = tracks_of(&agents, self.anchor.unwrap_or_default(), t_p, dt)?;
        let recording = recording(tracks, Default::default(), t_p, dt);
        let now = t_p - 1;
        // Centres, as few as cover every agent: agents seen over the whole history, each time the
        // one that brings the most agents not yet covered within the radius (ties: vehicles, then
        // those that moved most, as the model's egos do).
        let tracks = &recording.tracks;
        // Positions now, once: the cover below compares every candidate with every agent.
        let pos: Vec<[f64; 2]> = tracks.iter().map(|t| t.states.last().map_or([0.0, 0.0], |s| [s.x, s.y])).collect();
        let at = |i: usize| pos[i];
        let predictable = |i: usize| tracks[i].agent_type.class() != Class::Other;
        let mut candidates: Vec<(bool, f64, usize)> = (0..tracks.len())
            .filter(|&i| tracks[i].first_frame == 0 && predictable(i))
            .map(|i| {
                let (a, b) = (tracks[i].states[0], tracks[i].states[now]);
                (tracks[i].agent_type.class() != Class::Vehicle, -(b.x - a.x).hypot(b.y - a.y), i)
            })
            .collect();
        candidates.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut place: Vec<Option<(usize, usize)>> = vec![None; agents.len()];
        let mut samples = Vec::new();
        loop {
            let gain = |c: usize| {
                let p = at(c);
                (0..tracks.len())
                    .filter(|&i| {
                        place[i].is_none() && predictable(i) && (at(i)[0] - p[0]).hypot(at(i)[1] - p[1]) <= self.cfg.radius
                    })
                    .count()
            };
            // The first of the most gainful, in the order above.
            let Some((best, _)) =
                candidates.iter().map(|c| (c.2, gain(c.2))).filter(|(_, g)| *g > 0).rev().max_by_key(|(_, g)| *g)
            else {
                break;
            };
            let sample =
                scene_sample_with(&recording, &self.set.recordings[0], best, now, &self.cfg).map_err(ApiError::internal)?;
            for (k, a) in sample.agents.iter().enumerate() {
                place[a.track as usize].get_or_insert((samples.len(), k));
            }
            candidates.retain(|c| c.2 != best);
            samples.push(sample);
        }
        let (mut predicted, mut waiting) = (Vec::new(), Vec::new());
        for (i, a) in frame.agents.iter().enumerate() {
            match place[i] {
                Some((s, k)) => predicted.push((a.id.clone(), s, k)),
                None => waiting.push(Skipped { id: a.id.clone(), reason: waiting_reason(&recording, i, &self.cfg) }),
            }
        }
        Ok(Scenes { recording, set: self.set.clone(), samples, predicted, waiting })
    }
}

/// A sample set holding no samples, only `map` cut into the model's pieces.
fn map_set(cfg: &SampleConfig, map: &Map) -> Arc<SampleSet> {
    let pieces = pieces(map, cfg.piece_length, cfg.polyline_points);
    Arc::new(crate::api::predict::map_set(cfg, vec![RecordingMap { name: "stream".into(), pieces }]))
}

fn waiting_reason(recording: &Recording, i: usize, cfg: &SampleConfig) -> String {
    let t = &recording.tracks[i];
    if t.agent_type.class() == Class::Other {
        return "agents of type Undefined are not predicted".into();
    }
    format!(
        "seen for {} of {} history steps, and no agent seen for all of them is within {} m",
        t.states.len(),
        cfg.history,
        cfg.radius
    )
}

/// The states of `h` at the T_p times `dt` apart that end at `now`, oldest first, as far back as
/// they reach without a gap: a state at a time itself, or linearly between the two around it when
/// they are at most two steps apart.
fn resampled(h: &History, now: f64, t_p: usize, dt: f64) -> Vec<PostedState> {
    let mut out = Vec::with_capacity(t_p);
    for k in 0..t_p {
        let at = now - k as f64 * dt;
        match state_at(&h.states, at, dt) {
            Some(s) => out.push(s),
            None => break,
        }
    }
    out.reverse();
    out
}

fn state_at(states: &VecDeque<Seen>, at: f64, dt: f64) -> Option<PostedState> {
    const SAME: f64 = 1e-3;
    let after = states.iter().position(|s| s.time >= at - SAME)?;
    let b = states[after];
    if (b.time - at).abs() <= SAME {
        return Some(PostedState { x: b.x, y: b.y, heading: b.heading, speed: b.speed, acceleration: None });
    }
    let a = states[after.checked_sub(1)?];
    if b.time - a.time > 2.0 * dt {
        return None;
    }
    let w = (at - a.time) / (b.time - a.time);
    let mix = |p: f64, q: f64| p + w * (q - p);
    let heading = match (a.heading, b.heading) {
        (Some(p), Some(q)) => Some(p + w * crate::scene::geometry::wrap_angle(q - p)),
        _ => None,
    };
    let speed = a.speed.zip(b.speed).map(|(p, q)| mix(p, q));
    Some(PostedState { x: mix(a.x, b.x), y: mix(a.y, b.y), heading, speed, acceleration: None })
}
