//! What the server runs: the crate version, the git commit and profile of the build, its
//! threads, every limit a client can meet, and each served model with its checkpoint hash and
//! settings (as TEI's `/info` and the Open Inference Protocol's metadata tell).

use super::AppState;
use super::stream::{MAX_FRAME_AGENTS, MAX_MESSAGE};
use axum::Json;
use axum::extract::State;
use serde::Serialize;
use std::collections::BTreeMap;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub const VERSION: &str = env!("CARGO_PKG_VERSION");
pub const GIT_COMMIT: &str = env!("PARKDIFFUSION_GIT_COMMIT");
pub const PROFILE: &str = if cfg!(debug_assertions) { "debug" } else { "release" };

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(info))
}

#[derive(Serialize, ToSchema)]
pub struct Limits {
    pub agents_per_scene: usize,
    pub polylines_per_scene: usize,
    pub points_per_polyline: usize,
    /// Every posted point within this many metres of the ego (of a stream's first point).
    pub extent_m: f64,
    pub map_pieces: usize,
    pub body_bytes: usize,
    pub scenes_per_batch: usize,
    /// Agents the model may compute at once; more wait up to `queue_wait_ms`, then 429.
    pub inference_agents: u32,
    pub queue_wait_ms: u64,
    pub timeout_ms: u64,
    pub stream_sessions: usize,
    pub stream_agents_per_frame: usize,
    pub stream_message_bytes: usize,
    pub stream_idle_ms: u64,
}

#[derive(Serialize, ToSchema)]
pub struct ModelIdentity {
    pub name: String,
    /// The first 16 hex digits of the SHA-1 of its weights.
    pub checkpoint: String,
    pub parameters: usize,
    /// K, and the denoising steps by default and in training.
    pub modes: usize,
    pub inference_steps: usize,
    pub leapfrog_steps: usize,
    /// The temperature of the mode probabilities per class (p_k ∝ p_k^(1/T)), fitted on the
    /// validation split; a class not named has the probabilities as trained.
    #[schema(example = json!({"pedestrian": 1.26, "vehicle": 1.0}))]
    pub temperatures: BTreeMap<String, f64>,
    /// T_p and T_f steps of `dt` seconds; agents within `radius` metres of the ego.
    pub history: usize,
    pub future: usize,
    pub dt: f64,
    pub radius: f64,
}

#[derive(Serialize, ToSchema)]
#[schema(example = json!({"name": "parkdiffusion", "version": "0.1.0", "git_commit": "8ed0785c1a2b", "profile": "release",
    "threads": 2, "ready": true}))]
pub struct ServerInfo {
    pub name: String,
    pub version: String,
    pub git_commit: String,
    /// `release` or `debug`.
    pub profile: String,
    /// Threads of the compute pool.
    pub threads: usize,
    pub ready: bool,
    pub limits: Limits,
    /// Empty until the server is ready.
    pub models: Vec<ModelIdentity>,
}

/// The server's identity, limits and models.
#[utoipa::path(get, path = "/info", tag = "health", responses((status = 200, description = "The server", body = ServerInfo)))]
async fn info(State(state): State<AppState>) -> Json<ServerInfo> {
    let c = state.config();
    let models = state.loaded().map_or(Vec::new(), |l| {
        l.models
            .iter()
            .map(|m| {
                let (a, s) = (&m.model.config.architecture, &m.model.config.sample);
                ModelIdentity {
                    name: m.name.clone(),
                    checkpoint: m.checkpoint_hash.clone(),
                    parameters: m.parameters,
                    modes: a.modes,
                    inference_steps: a.inference_steps,
                    leapfrog_steps: a.leapfrog_steps,
                    temperatures: a.temperatures.iter().map(|(c, t)| (c.name().to_string(), *t)).collect(),
                    history: s.history,
                    future: s.future,
                    dt: s.dt,
                    radius: s.radius,
                }
            })
            .collect()
    });
    Json(ServerInfo {
        name: env!("CARGO_PKG_NAME").into(),
        version: VERSION.into(),
        git_commit: GIT_COMMIT.into(),
        profile: PROFILE.into(),
        threads: rayon::current_num_threads(),
        ready: state.loaded().is_ok(),
        limits: Limits {
            agents_per_scene: super::MAX_AGENTS,
            polylines_per_scene: super::MAX_POLYLINES,
            points_per_polyline: super::MAX_POINTS,
            extent_m: super::MAX_EXTENT,
            map_pieces: super::MAX_PIECES,
            body_bytes: c.body_limit,
            scenes_per_batch: super::batch::MAX_BATCH,
            inference_agents: c.inference_agents,
            queue_wait_ms: c.queue_wait.as_millis() as u64,
            timeout_ms: c.timeout.as_millis() as u64,
            stream_sessions: c.max_streams,
            stream_agents_per_frame: MAX_FRAME_AGENTS,
            stream_message_bytes: MAX_MESSAGE,
            stream_idle_ms: c.stream_idle.as_millis() as u64,
        },
        models,
    })
}
