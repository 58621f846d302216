//! The API's request and response types: plain data with their OpenAPI schemas and examples, the
//! small boundary between HTTP and the model. Coordinates say their frame; times are seconds,
//! distances metres, angles radians.

use serde::{Deserialize, Serialize};
use utoipa::{IntoParams, ToSchema};

/// The frame of the coordinates in a response.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum Frame {
    /// The dataset's (or the caller's) coordinates.
    #[default]
    World,
    /// The ego-centric frame: the ego at the origin, heading along +x (paper Sec. III-B).
    Ego,
}

#[derive(Serialize, ToSchema)]
#[schema(example = json!({"status": "ok"}))]
pub struct Health {
    pub status: String,
}

#[derive(Serialize, ToSchema)]
#[schema(example = json!({"ready": false, "models": [], "datasets": [], "progress": [{"stage": "simulating", "done": 1, "total": 3, "eta_s": 30.5}]}))]
pub struct Readiness {
    pub ready: bool,
    pub models: Vec<String>,
    pub datasets: Vec<String>,
    /// While loading: the work under way (the first start simulates its data and builds samples).
    pub progress: Vec<crate::progress::Stage>,
}

/// A served model: its configuration, training provenance and shipped report.
#[derive(Serialize, ToSchema)]
pub struct ModelInfo {
    pub name: String,
    pub parameters: usize,
    /// The model configuration (`config.json` → `model`).
    #[schema(value_type = Object)]
    pub config: serde_json::Value,
    /// Seed, git commit, data hash and split (`config.json` → `provenance`).
    #[schema(value_type = Object)]
    pub provenance: serde_json::Value,
    /// The training settings (`config.json` → `training`).
    #[schema(value_type = Object)]
    pub training: serde_json::Value,
    /// The shipped evaluation report (`report.json`), when the model directory has one.
    #[schema(value_type = Option<Object>)]
    pub report: Option<serde_json::Value>,
}

#[derive(Serialize, ToSchema)]
pub struct RecordingInfo {
    pub name: String,
    /// train, val or test.
    pub split: String,
    pub samples: usize,
}

#[derive(Serialize, ToSchema)]
#[schema(example = json!({"name": "dlp-sim", "format": "dlp", "model": "parkdiffusion-sim", "content_hash": "9b59b7c0b7bfbf1f", "samples": 91768,
    "history": 10, "future": 10, "dt": 0.4, "radius": 20.0, "recordings": [{"name": "DJI_0001", "split": "train", "samples": 3012}]}))]
pub struct DatasetInfo {
    pub name: String,
    pub format: String,
    /// The model that predicts its scenes.
    pub model: String,
    pub content_hash: String,
    pub samples: usize,
    /// T_p and T_f, steps of `dt` seconds.
    pub history: usize,
    pub future: usize,
    pub dt: f64,
    /// Agents and polylines within this distance of the ego make a scene.
    pub radius: f64,
    pub recordings: Vec<RecordingInfo>,
}

/// Filters and paging for the scene list.
#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct SceneQuery {
    /// First scene to return (default 0).
    pub offset: Option<usize>,
    /// Scenes per page (default 50, at most 500).
    #[param(minimum = 1, maximum = 500)]
    pub limit: Option<usize>,
    /// Only scenes with at least this many agents (the ego included).
    pub min_agents: Option<usize>,
    pub max_agents: Option<usize>,
    /// Only scenes with at least one agent of this class.
    pub class: Option<ClassName>,
    /// Only scenes of this recording.
    pub recording: Option<String>,
}

/// An agent class of the paper: Car, Medium Vehicle and Bus are vehicles; Bicycle and Motorcycle
/// cyclists.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum ClassName {
    Vehicle,
    Pedestrian,
    Cyclist,
}

impl ClassName {
    pub fn class(self) -> crate::scene::Class {
        match self {
            ClassName::Vehicle => crate::scene::Class::Vehicle,
            ClassName::Pedestrian => crate::scene::Class::Pedestrian,
            ClassName::Cyclist => crate::scene::Class::Cyclist,
        }
    }
}

#[derive(Serialize, ToSchema)]
pub struct SceneSummary {
    pub id: usize,
    pub recording: String,
    /// The current time as a frame index of the recording.
    pub frame: u32,
    pub split: String,
    /// The ego's track index in its recording (scenes of one ego in a row play back its drive).
    pub ego_track: u32,
    pub agents: usize,
    pub vehicles: usize,
    pub pedestrians: usize,
    pub cyclists: usize,
}

#[derive(Serialize, ToSchema)]
pub struct ScenePage {
    /// Scenes that pass the filters.
    pub total: usize,
    pub offset: usize,
    pub limit: usize,
    pub scenes: Vec<SceneSummary>,
}

#[derive(Deserialize, IntoParams)]
#[into_params(parameter_in = Query)]
pub struct FrameQuery {
    /// world (default) or ego.
    pub frame: Option<Frame>,
}

#[derive(Clone, Copy, Serialize, ToSchema)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    /// Signed: negative when reversing.
    pub speed: f64,
}

#[derive(Serialize, ToSchema)]
pub struct SceneAgent {
    /// The track index in the recording.
    pub track: u32,
    /// DLP spelling: Car, Medium Vehicle, Bus, Pedestrian, Bicycle, Motorcycle.
    pub agent_type: String,
    pub class: String,
    /// Length and width.
    pub size: [f32; 2],
    /// T_p poses, oldest first; null where the agent was not yet there.
    pub history: Vec<Option<Pose>>,
    /// T_f ground-truth positions; null where the recording ends.
    pub future: Vec<Option<[f64; 2]>>,
    /// Whether the whole future is known (only such agents are scored).
    pub scored: bool,
}

#[derive(Serialize, ToSchema)]
pub struct Scene {
    pub id: usize,
    pub recording: String,
    pub frame: u32,
    pub frame_of_reference: Frame,
    /// The ego's pose in world coordinates (the ego frame's origin).
    pub ego: Pose,
    pub dt: f64,
    /// The ego first.
    pub agents: Vec<SceneAgent>,
    pub soft_polylines: Vec<MapLine>,
    pub hard_polylines: Vec<MapLine>,
}

/// A recording's whole map, world frame, for drawing the lot.
#[derive(Serialize, ToSchema)]
pub struct RecordingMap {
    pub recording: String,
    pub soft_polylines: Vec<MapLine>,
    pub hard_polylines: Vec<MapLine>,
}

/// One map piece as the model sees it: up to a few metres of a line, or a whole outline.
#[derive(Serialize, ToSchema)]
pub struct MapLine {
    pub points: Vec<[f64; 2]>,
    /// An outline (a parked car, a curb island): the last point joins the first.
    pub closed: bool,
}

/// Settings of a prediction; every field may be left out.
#[derive(Clone, Debug, Default, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"modes": 6, "hide_polylines": 0.0, "frame": "world"}))]
pub struct PredictOptions {
    /// K, 1 to the model's trained K (default: trained K).
    #[schema(minimum = 1)]
    pub modes: Option<usize>,
    /// Denoising steps, 0 to the model's diffusion steps (default: its inference steps, as `/info` gives them).
    pub steps: Option<usize>,
    /// Percentage of the scene's polylines hidden from the model (Table IV's context masking).
    #[schema(minimum = 0, maximum = 100)]
    pub hide_polylines: Option<f64>,
    pub frame: Option<Frame>,
}

#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PostedState {
    pub x: f64,
    pub y: f64,
    /// Radians; from the motion when left out.
    pub heading: Option<f64>,
    /// Metres per second, signed; from the motion when left out.
    pub speed: Option<f64>,
    /// [lateral, longitudinal] m/s² in the agent's own axes, as DLP files record it (0 when left
    /// out). The model reads it only for an agent's first posted state: later ones take the
    /// change of velocity from the state before.
    pub acceleration: Option<[f64; 2]>,
}

#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PostedAgent {
    /// The caller's name for the agent, echoed in the response (default: its index).
    pub id: Option<String>,
    /// Car, Medium Vehicle, Bus, Pedestrian, Bicycle or Motorcycle.
    pub agent_type: String,
    /// Length and width; defaults by type.
    pub size: Option<[f64; 2]>,
    /// Up to T_p states `dt` seconds apart, oldest first, the last at the current time. Fewer
    /// states mean the agent appeared later.
    pub history: Vec<PostedState>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum PolylineKind {
    /// Drivable markings: lane lines, stall lines.
    Soft,
    /// Obstacles: curbs, parked vehicles.
    Hard,
}

#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct PostedPolyline {
    pub kind: PolylineKind,
    #[serde(default)]
    pub closed: bool,
    /// 2 to 512 points, each within 1 km of the ego's current position.
    #[schema(min_items = 2, max_items = 512)]
    pub points: Vec<[f64; 2]>,
}

/// A scene from the client, in its own coordinates.
#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({
    "agents": [
        {"id": "ego", "agent_type": "Car", "history": [
            {"x": 0.0, "y": 0.0}, {"x": 1.0, "y": 0.0}, {"x": 2.0, "y": 0.0}, {"x": 3.0, "y": 0.0}, {"x": 4.0, "y": 0.0},
            {"x": 5.0, "y": 0.0}, {"x": 6.0, "y": 0.0}, {"x": 7.0, "y": 0.0}, {"x": 8.0, "y": 0.0}, {"x": 9.0, "y": 0.0}]},
        {"id": "walker", "agent_type": "Pedestrian", "history": [{"x": 12.0, "y": 3.0}, {"x": 12.0, "y": 2.5}]}
    ],
    "polylines": [{"kind": "hard", "closed": true, "points": [[15.0, 5.0], [19.8, 5.0], [19.8, 7.0], [15.0, 7.0]]}],
    "options": {"modes": 3}
}))]
pub struct PostedScene {
    /// 1 to 64 agents.
    #[schema(min_items = 1, max_items = 64)]
    pub agents: Vec<PostedAgent>,
    /// Index of the agent whose frame the model works in (default 0); it needs all T_p states.
    pub ego: Option<usize>,
    /// The model to predict with, as `/models` names it (default: the first).
    pub model: Option<String>,
    /// At most 256 polylines, cutting into at most 8,192 pieces.
    #[serde(default)]
    #[schema(max_items = 256)]
    pub polylines: Vec<PostedPolyline>,
    #[serde(default)]
    pub options: PredictOptions,
}

#[derive(Serialize, ToSchema)]
pub struct Mode {
    pub probability: f32,
    /// T_f positions, `dt` seconds apart.
    pub points: Vec<[f64; 2]>,
}

#[derive(Serialize, ToSchema)]
pub struct AgentModes {
    /// The track index (stored scenes) or the caller's id (posted scenes).
    pub id: String,
    pub agent_type: String,
    /// Most probable first.
    pub modes: Vec<Mode>,
}

/// An agent the model did not predict, and why.
#[derive(Serialize, ToSchema)]
pub struct Skipped {
    pub id: String,
    pub reason: String,
}

#[derive(Serialize, ToSchema)]
#[schema(example = json!({"model": "parkdiffusion-sim", "checkpoint": "3f2a9c0d11b2e4f5", "frame_of_reference": "world", "dt": 0.4, "inference_ms": 3.9,
    "agents": [{"id": "ego", "agent_type": "Car", "modes": [{"probability": 0.61, "points": [[10.0, 0.0], [11.0, 0.0]]}]}],
    "skipped": []}))]
pub struct Prediction {
    pub model: String,
    /// The served checkpoint's content hash (the SHA-1 of its weights, 16 hex digits).
    pub checkpoint: String,
    pub frame_of_reference: Frame,
    pub dt: f64,
    pub agents: Vec<AgentModes>,
    pub skipped: Vec<Skipped>,
    pub inference_ms: f64,
}

/// Which predictor an evaluation job scores.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum PredictorName {
    Cv,
    Ekf,
    Model,
}

#[derive(Clone, Debug, Deserialize, Serialize, ToSchema)]
#[serde(deny_unknown_fields)]
#[schema(example = json!({"dataset": "dlp-sim", "split": "val", "predictor": "model", "hide_polylines": 0.0, "limit": 500, "protocol": "samples"}))]
pub struct EvaluationRequest {
    pub dataset: String,
    /// train, val, test or all (default val); a served dataset holds the scenes of its served split only.
    pub split: Option<String>,
    pub predictor: PredictorName,
    /// Percentage of polylines hidden from the model.
    #[schema(minimum = 0, maximum = 100)]
    pub hide_polylines: Option<f64>,
    /// Score only the first this many scenes of the split.
    pub limit: Option<usize>,
    /// `samples` (default, the paper's: every agent of every scene) or `once` (every agent once
    /// per window start).
    pub protocol: Option<crate::eval::Protocol>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    Running,
    Done,
    Failed,
    /// Stopped by `DELETE /evaluations/{id}`.
    Cancelled,
}

#[derive(Serialize, ToSchema)]
pub struct EvaluationJob {
    pub id: u64,
    pub state: JobState,
    pub request: EvaluationRequest,
    /// Scenes scored so far, of `total`.
    pub done: usize,
    pub total: usize,
    /// The Table I / Table V report, once done (left out of the job list).
    #[schema(value_type = Option<Object>)]
    pub result: Option<serde_json::Value>,
    pub error: Option<String>,
}
