//! The Dragon Lake Parking (DLP) JSON layout: per recording `DJI_00NN`, five
//! files — `_scene.json` (one object) and `_frames`, `_agents`, `_instances`, `_obstacles`
//! (objects keyed by 40-hex tokens, linked by `prev`/`next`, `""` marking an end). 25 Hz frames.
//!
//! The files store `speed` as an absolute value; the reader recovers its sign from the heading
//! and the displacement (backward difference, so no later frame is consulted), because the paper
//! needs signed velocity for reversing (Sec. III-B). The map is not in the files: it is the
//! project's own description of the lot ([`crate::lot`]) plus the obstacles' outlines.

mod read;
mod write;

pub use read::{ReadReport, read_dir, read_recording};
pub use write::write_recording;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The path of one of a recording's five files.
fn file_of(dir: &Path, name: &str, kind: &str) -> PathBuf {
    dir.join(format!("{name}_{kind}.json"))
}

/// The names of the recordings in `dir`: every `NAME_scene.json`, sorted.
pub fn recording_names(dir: &Path) -> crate::Result<Vec<String>> {
    super::names_before(dir, "_scene.json")
}

// Records as they appear in the files. Fields are optional here so that a missing one is reported
// with its file, token and name rather than as a bare parser position.

#[derive(Serialize, Deserialize)]
struct SceneRec {
    scene_token: Option<String>,
    filename: Option<String>,
    timestamp: Option<String>,
    first_frame: Option<String>,
    last_frame: Option<String>,
    agents: Option<Vec<String>>,
    obstacles: Option<Vec<String>>,
}

#[derive(Serialize, Deserialize)]
struct FrameRec {
    frame_token: Option<String>,
    scene_token: Option<String>,
    timestamp: Option<f64>,
    prev: Option<String>,
    next: Option<String>,
    instances: Option<Vec<String>>,
}

#[derive(Serialize, Deserialize)]
struct AgentRec {
    agent_token: Option<String>,
    scene_token: Option<String>,
    #[serde(rename = "type")]
    agent_type: Option<String>,
    size: Option<Vec<f64>>,
    first_instance: Option<String>,
    last_instance: Option<String>,
}

#[derive(Serialize, Deserialize)]
struct InstanceRec {
    instance_token: Option<String>,
    agent_token: Option<String>,
    frame_token: Option<String>,
    coords: Option<Vec<f64>>,
    heading: Option<f64>,
    speed: Option<f64>,
    acceleration: Option<Vec<f64>>,
    mode: Option<String>,
    prev: Option<String>,
    next: Option<String>,
}

#[derive(Serialize, Deserialize)]
struct ObstacleRec {
    obstacle_token: Option<String>,
    scene_token: Option<String>,
    #[serde(rename = "type")]
    obstacle_type: Option<String>,
    size: Option<Vec<f64>>,
    coords: Option<Vec<f64>>,
    heading: Option<f64>,
}
