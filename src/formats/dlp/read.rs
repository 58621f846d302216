//! Reads the five DLP files of a recording into a [`Recording`], following token links and
//! checking every field; each error names the file, the token and the field.

use super::{AgentRec, FrameRec, InstanceRec, ObstacleRec, SceneRec, Text, found, recording_names};
use crate::scene::{AgentType, Obstacle, Recording, State, Track};
use crate::{Error, Result};
use serde::Deserialize;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// What a reader met besides the recording itself: nothing is dropped without being counted here.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct ReadReport {
    /// Agent or obstacle type strings that are not DLP types, read as `Undefined`, with counts.
    pub unknown_types: BTreeMap<String, usize>,
    /// Frames in `_frames.json` that the scene's frame chain does not reach (not read).
    pub unlinked_frames: usize,
    /// Instances in `_instances.json` that no agent's instance chain reaches (not read).
    pub unlinked_instances: usize,
    /// Instances without `acceleration` (read as zero).
    pub missing_acceleration: usize,
}

fn json_error(path: &Path, e: serde_json::Error) -> Error {
    Error::format(path, format!("line {} column {}", e.line(), e.column()), format!("invalid JSON: {e}"))
}

/// Parses `bytes`, the file `path`: an object of records keyed by token, borrowing from the
/// bytes; an error names the token and the field.
fn parse_keyed<'a, T: Deserialize<'a>>(path: &Path, bytes: &'a [u8]) -> Result<HashMap<Text<'a>, T>> {
    // A well-formed file decodes in one pass; only a failing one is decoded again, record by
    // record, for an error that names the token and the field.
    if let Ok(records) = serde_json::from_slice(bytes) {
        return Ok(records);
    }
    let raw: HashMap<Text<'a>, &'a serde_json::value::RawValue> =
        serde_json::from_slice(bytes).map_err(|e| json_error(path, e))?;
    raw.into_iter()
        .map(|(token, value)| match crate::plain_json::decode(value.get().as_bytes()) {
            Ok(rec) => Ok((token, rec)),
            Err(f) => Err(Error::format(path, format!("token {}", &*token), format!("field `{}`: {}", f.field, f.words()))),
        })
        .collect()
}

/// Where a record is: its file and token, for error messages.
struct At<'a> {
    file: &'a Path,
    token: &'a str,
}

impl At<'_> {
    fn err(&self, message: impl Into<String>) -> Error {
        Error::format(self.file, format!("token {}", self.token), message)
    }

    fn req<T>(&self, value: Option<T>, field: &str) -> Result<T> {
        value.ok_or_else(|| self.err(format!("missing field `{field}`")))
    }

    fn finite(&self, value: Option<f64>, field: &str) -> Result<f64> {
        let v = self.req(value, field)?;
        if v.is_finite() { Ok(v) } else { Err(self.err(format!("field `{field}` is not a finite number"))) }
    }

    fn pair(&self, value: Option<&[f64]>, field: &str) -> Result<[f64; 2]> {
        match self.req(value, field)? {
            [a, b] if a.is_finite() && b.is_finite() => Ok([*a, *b]),
            [_, _] => Err(self.err(format!("field `{field}` holds a value that is not a finite number"))),
            other => Err(self.err(format!("field `{field}` must hold 2 numbers, found {}", other.len()))),
        }
    }

    fn size(&self, value: Option<&[f64]>) -> Result<[f64; 2]> {
        let size = self.pair(value, "size")?;
        if size.iter().any(|v| *v < 0.0) { Err(self.err("field `size` is negative")) } else { Ok(size) }
    }

    fn agent_type(&self, value: Option<&str>, report: &mut ReadReport) -> Result<AgentType> {
        let name = self.req(value, "type")?;
        Ok(AgentType::from_name(name).unwrap_or_else(|| {
            *report.unknown_types.entry(name.to_string()).or_default() += 1;
            AgentType::Undefined
        }))
    }
}

fn lookup<'m, T>(records: &'m HashMap<Text<'_>, T>, token: &str, file: &Path, from: &At, field: &str) -> Result<&'m T> {
    records
        .get(token)
        .ok_or_else(|| from.err(format!("field `{field}` points to token {token}, which is not in {}", file.display())))
}

/// Reads the recording `name` from `dir`.
pub fn read_recording(dir: &Path, name: &str) -> Result<(Recording, ReadReport)> {
    let mut report = ReadReport::default();
    let scene_path = found(dir, name, "scene");
    let scene: SceneRec = crate::error::read_json(&scene_path)?;
    let at = At { file: &scene_path, token: scene.scene_token.as_deref().unwrap_or("(scene)") };
    let (frame_times, frame_index) = read_frames(dir, name, &scene, &at, &mut report)?;

    let agents_path = found(dir, name, "agents");
    let agent_bytes = crate::error::read_file(&agents_path)?;
    let agents: HashMap<Text, AgentRec> = parse_keyed(&agents_path, &agent_bytes)?;
    let instances_path = found(dir, name, "instances");
    let instance_bytes = crate::error::read_file(&instances_path)?;
    let instances: HashMap<Text, InstanceRec> = parse_keyed(&instances_path, &instance_bytes)?;
    let mut tracks = Vec::new();
    let mut linked = 0;
    for token in at.req(scene.agents, "agents")? {
        let agent = lookup(&agents, &token, &agents_path, &at, "agents")?;
        let a = At { file: &agents_path, token: &token };
        let track = read_track(&token, agent, &a, &instances, &instances_path, &frame_index, &mut report)?;
        linked += track.states.len();
        tracks.push(track);
    }
    report.unlinked_instances = instances.len().saturating_sub(linked);

    let obstacles_path = found(dir, name, "obstacles");
    let obstacle_bytes = crate::error::read_file(&obstacles_path)?;
    let obstacle_recs: HashMap<Text, ObstacleRec> = parse_keyed(&obstacles_path, &obstacle_bytes)?;
    let mut obstacles = Vec::new();
    for token in at.req(scene.obstacles, "obstacles")? {
        let o = lookup(&obstacle_recs, &token, &obstacles_path, &at, "obstacles")?;
        let oa = At { file: &obstacles_path, token: &token };
        let [x, y] = oa.pair(o.coords.as_deref(), "coords")?;
        obstacles.push(Obstacle {
            agent_type: oa.agent_type(o.obstacle_type.as_deref(), &mut report)?,
            size: oa.size(o.size.as_deref())?,
            x,
            y,
            heading: oa.finite(o.heading, "heading")?,
        });
    }

    let map = crate::lot::map().with_obstacles(&obstacles);
    let recording = Recording {
        name: at.req(scene.filename, "filename")?,
        start_time: at.req(scene.timestamp, "timestamp")?,
        frame_times,
        tracks,
        obstacles,
        map,
    };
    Ok((recording, report))
}

/// Follows the frame chain from `first_frame`; returns the frame times and token → index.
fn read_frames(
    dir: &Path,
    name: &str,
    scene: &SceneRec,
    at: &At,
    report: &mut ReadReport,
) -> Result<(Vec<f64>, HashMap<String, usize>)> {
    let path = found(dir, name, "frames");
    let bytes = crate::error::read_file(&path)?;
    let frames: HashMap<Text, FrameRec> = parse_keyed(&path, &bytes)?;
    let mut times: Vec<f64> = Vec::new();
    let mut index = HashMap::new();
    let mut token = at.req(scene.first_frame.clone(), "first_frame")?;
    // Who pointed at `token`: (file, token, field), for the error when it points nowhere.
    let mut referrer = (at.file.to_path_buf(), at.token.to_string(), "first_frame");
    let mut last = String::new();
    while !token.is_empty() {
        let from = At { file: &referrer.0, token: &referrer.1 };
        let frame = lookup(&frames, &token, &path, &from, referrer.2)?;
        let fa = At { file: &path, token: &token };
        let t = fa.finite(frame.timestamp, "timestamp")?;
        if let Some(prev) = times.last()
            && t <= *prev
        {
            return Err(fa.err(format!("frames out of order: timestamp {t} does not follow {prev} of the previous frame")));
        }
        if index.insert(token.clone(), times.len()).is_some() {
            return Err(fa.err("the frame chain loops back to this frame"));
        }
        times.push(t);
        let next = fa.req(frame.next.as_deref(), "next")?.to_string();
        referrer = (path.clone(), token.clone(), "next");
        last = std::mem::replace(&mut token, next);
    }
    let expected = at.req(scene.last_frame.clone(), "last_frame")?;
    if last != expected {
        return Err(at.err(format!("field `last_frame` is {expected}, but the frame chain ends at {last}")));
    }
    report.unlinked_frames = frames.len() - times.len();
    Ok((times, index))
}

fn read_track(
    agent_token: &str,
    agent: &AgentRec,
    a: &At,
    instances: &HashMap<Text, InstanceRec>,
    path: &Path,
    frame_index: &HashMap<String, usize>,
    report: &mut ReadReport,
) -> Result<Track> {
    let agent_type = a.agent_type(agent.agent_type.as_deref(), report)?;
    let size = a.size(agent.size.as_deref())?;
    let mut states: Vec<State> = Vec::new();
    let mut first_frame = 0;
    let mut token = a.req(agent.first_instance.as_deref(), "first_instance")?;
    let (mut prev_token, mut field) = (agent_token, "first_instance");
    let mut prev_file = a.file;
    while !token.is_empty() {
        let from = At { file: prev_file, token: prev_token };
        let inst = lookup(instances, token, path, &from, field)?;
        let ia = At { file: path, token };
        if ia.req(inst.agent_token.as_deref(), "agent_token")? != agent_token {
            return Err(ia.err(format!("field `agent_token` does not name agent {agent_token}, whose chain reaches it")));
        }
        let frame_token = ia.req(inst.frame_token.as_deref(), "frame_token")?;
        let frame = *frame_index
            .get(frame_token)
            .ok_or_else(|| ia.err(format!("field `frame_token` points to {frame_token}, which is not a frame of this scene")))?;
        if states.is_empty() {
            first_frame = frame;
        } else if frame != first_frame + states.len() {
            return Err(ia.err(format!(
                "field `frame_token`: frame {frame} does not follow frame {} of the previous instance",
                first_frame + states.len() - 1
            )));
        }
        let [x, y] = ia.pair(inst.coords.as_deref(), "coords")?;
        let speed = ia.finite(inst.speed, "speed")?;
        if speed < 0.0 {
            return Err(ia.err("field `speed` is negative; DLP stores the absolute speed"));
        }
        let accel = match &inst.acceleration {
            Some(accel) => ia.pair(Some(accel), "acceleration")?,
            None => {
                report.missing_acceleration += 1;
                [0.0, 0.0]
            }
        };
        states.push(State { x, y, heading: ia.finite(inst.heading, "heading")?, speed, accel });
        if states.len() > frame_index.len() {
            return Err(ia.err("the instance chain is longer than the recording: it loops"));
        }
        let next = ia.req(inst.next.as_deref(), "next")?;
        (prev_token, field, prev_file) = (token, "next", path);
        token = next;
    }
    let last = a.req(agent.last_instance.as_deref(), "last_instance")?;
    if !states.is_empty() && last != prev_token {
        return Err(a.err(format!("field `last_instance` is {last}, but the instance chain ends at {prev_token}")));
    }
    crate::scene::sign_speeds(&mut states);
    Ok(Track { agent_type, size, first_frame, states })
}

/// Reads every recording in `dir` (see [`recording_names`]).
pub fn read_dir(dir: &Path) -> Result<Vec<(Recording, ReadReport)>> {
    let names = recording_names(dir)?;
    if names.is_empty() {
        return Err(Error::format(dir, "directory", "no DLP recording found (no file named *_scene.json)"));
    }
    names.iter().map(|n| read_recording(dir, n)).collect()
}
