//! The messages of the live stream, JSON text frames tagged by `type`. The client sends `map`
//! (once, or again to replace it), `frame` (every tracker cycle) or `replay` (the server then
//! plays a stored recording itself); the server answers every predicted frame with
//! `prediction`, a refused message with `error`, and says `end` when a replay is over.

use crate::api::dto::{AgentModes, PostedPolyline, Skipped};
use crate::api::error::ApiError;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

/// One agent as the tracker sees it now, in the session's coordinates.
#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StreamAgent {
    /// The tracker's id: the same agent keeps it from frame to frame.
    pub id: String,
    /// Car, Medium Vehicle, Bus, Pedestrian, Bicycle, Motorcycle or Undefined (not predicted).
    pub agent_type: String,
    pub x: f64,
    pub y: f64,
    /// Radians; from the motion when left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading: Option<f64>,
    /// Metres per second, signed; from the motion when left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// Length and width; defaults by type.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<[f64; 2]>,
}

/// What the tracker saw at one time.
#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct StreamFrame {
    /// The client's frame id, echoed in the prediction.
    pub id: u64,
    /// Seconds on the client's clock, increasing from frame to frame.
    pub time: f64,
    /// Every agent seen now; an agent left out is not there (its history expires).
    pub agents: Vec<StreamAgent>,
}

/// Play a recording of a served dataset through this session at real time (10 frames a second).
#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ReplayRequest {
    pub dataset: String,
    pub recording: String,
    /// Seconds into the recording to start at (default 0).
    #[serde(default)]
    pub start: f64,
    /// Seconds to play (default: to the end).
    pub seconds: Option<f64>,
    /// Playback speed, 1 = real time (default), up to 10.
    pub speed: Option<f64>,
}

#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum ClientMessage {
    /// The session's map; replaces any earlier one.
    Map {
        /// At most 256 polylines, cutting into at most 8,192 pieces.
        polylines: Vec<PostedPolyline>,
    },
    Frame(StreamFrame),
    Replay(ReplayRequest),
}

/// The modes of every agent that has enough history, for one frame.
#[derive(Serialize, ToSchema)]
pub struct FramePrediction {
    /// The frame's id and time as sent (or as the replay numbered them).
    pub frame: u64,
    pub time: f64,
    pub model: String,
    /// The served checkpoint's content hash.
    pub checkpoint: String,
    /// Positions in the session's coordinates, `dt` seconds apart.
    pub dt: f64,
    pub agents: Vec<AgentModes>,
    /// Agents seen now without a prediction, and why.
    pub waiting: Vec<Skipped>,
    /// Replay only: the agents as they were sent to the predictor, for drawing.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub observed: Vec<StreamAgent>,
    /// Frames of this session not predicted so far because a newer one arrived first.
    pub dropped_frames: u64,
    /// From the frame's arrival to this answer, and the model's share of it, milliseconds.
    pub latency_ms: f64,
    pub inference_ms: f64,
}

#[derive(Serialize, ToSchema)]
#[serde(tag = "type", rename_all = "lowercase")]
pub enum ServerMessage {
    Prediction(FramePrediction),
    /// A message refused; the session goes on. `frame` names the refused frame, if it was one.
    Error {
        frame: Option<u64>,
        error: ApiError,
    },
    /// A replay has played to its end (or was stopped by an error).
    End {
        frames: u64,
        dropped_frames: u64,
    },
}
