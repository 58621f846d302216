//! The Dragon Lake Parking (DLP) JSON layout: per recording `DJI_00NN`, five
//! files — `_scene.json` (one object) and `_frames`, `_agents`, `_instances`, `_obstacles`
//! (objects keyed by 40-hex tokens, linked by `prev`/`next`, `""` marking an end). 25 Hz frames.
//! Any of the files may be gzip-compressed (`.json.gz`): the built-in set is kept that way.
//!
//! The files store `speed` as an absolute value; the reader recovers its sign from the heading
//! and the displacement (backward difference, so no later frame is consulted), because the paper
//! needs signed velocity for reversing (Sec. III-B). The map is not in the files: it is the
//! project's own description of the lot ([`crate::lot`]) plus the obstacles' outlines.

mod read;
mod write;

pub use read::{ReadReport, read_dir, read_recording};
pub use write::{write_recording, write_recording_gzip};

use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::path::{Path, PathBuf};

/// The path of one of a recording's five files, as written: gzip-compressed (`.json.gz`) or not.
fn file_of(dir: &Path, name: &str, kind: &str, gzip: bool) -> PathBuf {
    dir.join(format!("{name}_{kind}.json{}", if gzip { ".gz" } else { "" }))
}

/// The path of one of a recording's five files to read: `.json`, or `.json.gz` when only that
/// is there (the error then names the `.json` it looked for first).
fn found(dir: &Path, name: &str, kind: &str) -> PathBuf {
    let plain = file_of(dir, name, kind, false);
    let packed = file_of(dir, name, kind, true);
    if !plain.exists() && packed.exists() { packed } else { plain }
}

/// The names of the recordings in `dir`: every `NAME_scene.json` (or `.json.gz`), sorted.
pub fn recording_names(dir: &Path) -> crate::Result<Vec<String>> {
    let mut names = super::names_before(dir, "_scene.json")?;
    names.extend(super::names_before(dir, "_scene.json.gz")?);
    names.sort();
    names.dedup();
    Ok(names)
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

// The keyed records borrow their strings from the file's bytes: a recording holds millions of
// tokens, and reading was mostly allocating and freeing them.

#[derive(Serialize, Deserialize)]
#[serde(bound(deserialize = "'de: 'a"))]
struct FrameRec<'a> {
    frame_token: Option<Text<'a>>,
    scene_token: Option<Text<'a>>,
    timestamp: Option<f64>,
    prev: Option<Text<'a>>,
    next: Option<Text<'a>>,
    instances: Option<Vec<Text<'a>>>,
}

#[derive(Serialize, Deserialize)]
#[serde(bound(deserialize = "'de: 'a"))]
struct AgentRec<'a> {
    agent_token: Option<Text<'a>>,
    scene_token: Option<Text<'a>>,
    #[serde(rename = "type")]
    agent_type: Option<Text<'a>>,
    size: Option<Vec<f64>>,
    first_instance: Option<Text<'a>>,
    last_instance: Option<Text<'a>>,
}

#[derive(Serialize, Deserialize)]
#[serde(bound(deserialize = "'de: 'a"))]
struct InstanceRec<'a> {
    instance_token: Option<Text<'a>>,
    agent_token: Option<Text<'a>>,
    frame_token: Option<Text<'a>>,
    coords: Option<Vec<f64>>,
    heading: Option<f64>,
    speed: Option<f64>,
    acceleration: Option<Vec<f64>>,
    mode: Option<Text<'a>>,
    prev: Option<Text<'a>>,
    next: Option<Text<'a>>,
}

#[derive(Serialize, Deserialize)]
#[serde(bound(deserialize = "'de: 'a"))]
struct ObstacleRec<'a> {
    obstacle_token: Option<Text<'a>>,
    scene_token: Option<Text<'a>>,
    #[serde(rename = "type")]
    obstacle_type: Option<Text<'a>>,
    size: Option<Vec<f64>>,
    coords: Option<Vec<f64>>,
    heading: Option<f64>,
}

/// A string of a record: borrowed from the file where it has no escapes, owned otherwise. (A
/// plain `Cow` field is always owned once inside an `Option` or a `Vec`.)
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(transparent)]
struct Text<'a>(Cow<'a, str>);

impl std::ops::Deref for Text<'_> {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl std::borrow::Borrow<str> for Text<'_> {
    fn borrow(&self) -> &str {
        &self.0
    }
}

impl<'a> From<&'a str> for Text<'a> {
    fn from(s: &'a str) -> Text<'a> {
        Text(Cow::Borrowed(s))
    }
}

impl<'de: 'a, 'a> Deserialize<'de> for Text<'a> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Text<'a>, D::Error> {
        struct Visitor;
        impl<'de> serde::de::Visitor<'de> for Visitor {
            type Value = Text<'de>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a string")
            }
            fn visit_borrowed_str<E>(self, s: &'de str) -> Result<Text<'de>, E> {
                Ok(Text(Cow::Borrowed(s)))
            }
            fn visit_str<E>(self, s: &str) -> Result<Text<'de>, E> {
                Ok(Text(Cow::Owned(s.to_string())))
            }
        }
        d.deserialize_str(Visitor)
    }
}
