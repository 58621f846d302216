//! Prediction: for a stored scene, and for a scene the client posts in its own coordinates. Both
//! run the model through the shared predictor on the worker and answer, per agent, K trajectories
//! with probabilities, most probable first.

use super::body::{JsonBody, json_body};
use super::datasets::{placer, sample_of};
use super::dto::{AgentModes, Frame, Mode, PostedScene, PredictOptions, Prediction, Skipped};
use super::error::{ApiError, ApiResult};
use super::{AppState, ServedModel};
use crate::model::predictor::ModelPredictor;
use crate::predict::{AgentPrediction, Predictor};
use crate::sample::{EgoFrame, RecordingMap, Sample, SampleConfig, SampleSet, Split, scene_sample};
use crate::scene::{AgentType, Class};
use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, PathRejection};
use axum::extract::{Path, State};
use axum::http::HeaderMap;
use std::sync::Arc;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(predict_scene)).routes(routes!(predict_posted))
}

/// The checked options: K, denoising steps, the hidden share, the frame.
pub(crate) struct Settings {
    pub modes: usize,
    pub steps: usize,
    pub hide: f64,
    pub frame: Frame,
}

pub(crate) fn settings(model: &ServedModel, o: &PredictOptions, field: &str) -> ApiResult<Settings> {
    let c = &model.model.config.architecture;
    let modes = o.modes.unwrap_or(c.modes);
    if !(1..=c.modes).contains(&modes) {
        return Err(ApiError::invalid(format!("{field}.modes: {modes} is not in 1..={}", c.modes)));
    }
    let steps = o.steps.unwrap_or(c.inference_steps);
    if steps > c.diffusion_steps {
        return Err(ApiError::invalid(format!("{field}.steps: {steps} is over the {} diffusion steps", c.diffusion_steps)));
    }
    let hide = o.hide_polylines.unwrap_or(0.0);
    if !(0.0..=100.0).contains(&hide) {
        return Err(ApiError::invalid(format!("{field}.hide_polylines: {hide} is not a percentage in [0, 100]")));
    }
    Ok(Settings { modes, steps, hide: hide / 100.0, frame: o.frame.unwrap_or_default() })
}

/// Runs the model on `sample` of `set` on the worker and shapes the answer; `ids` names the
/// sample's agents.
async fn run(
    state: &AppState,
    model: Arc<ServedModel>,
    set: Arc<SampleSet>,
    sample: Sample,
    s: Settings,
    ids: Vec<String>,
    skipped: Vec<Skipped>,
) -> ApiResult<Json<Prediction>> {
    let agents = sample.agents.len();
    let (worker_model, Settings { modes, steps, hide, frame }) = (model.clone(), s);
    let timed = state
        .worker()
        .run(agents, move || {
            let p = ModelPredictor { modes, steps, hide, ..ModelPredictor::new(&worker_model.model, &worker_model.name) };
            p.predict(&set, &sample).map(|out| (out, sample))
        })
        .await?;
    state.telemetry().inference(agents, timed.queue_s, timed.compute_s);
    let (predictions, sample) = timed.value.map_err(ApiError::internal)?;
    Ok(Json(answer(&model, &sample, &predictions, ids, skipped, frame, timed.compute_s)))
}

/// The response for `sample`'s `predictions` (its agents named by `ids`).
pub(crate) fn answer(
    model: &ServedModel,
    sample: &Sample,
    predictions: &[AgentPrediction],
    ids: Vec<String>,
    skipped: Vec<Skipped>,
    frame: Frame,
    compute_s: f64,
) -> Prediction {
    let agents = predictions
        .iter()
        .zip(&sample.agents)
        .zip(ids)
        .map(|((p, a), id)| agent_modes(id, a.agent_type, p, sample.ego, frame))
        .collect();
    Prediction {
        model: model.name.clone(),
        checkpoint: model.checkpoint_hash.clone(),
        frame_of_reference: frame,
        dt: model.model.config.sample.dt,
        agents,
        skipped,
        inference_ms: compute_s * 1e3,
    }
}

/// One agent's modes, placed in `frame` (the sample's ego frame is `ego`).
pub(crate) fn agent_modes(id: String, agent_type: AgentType, p: &AgentPrediction, ego: EgoFrame, frame: Frame) -> AgentModes {
    let place = placer(ego, frame);
    let modes = p
        .modes
        .iter()
        .zip(&p.probabilities)
        .map(|(m, &probability)| Mode { probability, points: m.iter().map(|q| place([q[0] as f64, q[1] as f64])).collect() })
        .collect();
    AgentModes { id, agent_type: agent_type.name().into(), modes }
}

/// Predicts every agent of a stored scene (ids are track indices).
#[utoipa::path(post, path = "/datasets/{dataset}/scenes/{id}/predict", tag = "predict",
    params(("dataset" = String, Path, description = "Dataset name"), ("id" = usize, Path, description = "Scene id")),
    request_body(content = PredictOptions, description = "Settings; `{}` for the defaults"),
    responses(
        (status = 200, description = "K modes per agent", body = Prediction),
        (status = 400, description = "Not JSON", body = ApiError),
        (status = 404, description = "No such dataset or scene", body = ApiError),
        (status = 408, description = "The body did not arrive in time", body = ApiError),
        (status = 413, description = "Body over the limit", body = ApiError),
        (status = 422, description = "A bad setting (named)", body = ApiError),
        (status = 429, description = "Busy: retry after the Retry-After seconds", body = ApiError),
        (status = 503, description = "Still loading", body = ApiError),
        (status = 504, description = "Over the server-side timeout", body = ApiError),
    ))]
async fn predict_scene(
    State(state): State<AppState>,
    path: Result<Path<(String, usize)>, PathRejection>,
    body: Result<JsonBody<PredictOptions>, ApiError>,
) -> ApiResult<Json<Prediction>> {
    let (Path((dataset, id)), JsonBody(options)) = (path?, body?);
    let d = state.dataset(&dataset)?;
    let model = state.model(Some(&d.model))?;
    let s = settings(&model, &options, "body")?;
    let sample = sample_of(&d, id)?.clone();
    let ids = sample.agents.iter().map(|a| a.track.to_string()).collect();
    run(&state, model, d.set.clone(), sample, s, ids, Vec::new()).await
}

/// Predicts every agent of a scene in the caller's coordinates: up to T_p states per agent
/// (`dt` apart, the last at the current time), optional polylines, optional settings. Agents the
/// model does not predict (beyond the radius from the ego, or of type Undefined) are listed in
/// `skipped` with the reason.
#[utoipa::path(post, path = "/predict", tag = "predict",
    request_body(content = PostedScene, description = "The scene"),
    responses(
        (status = 200, description = "K modes per agent, in the caller's coordinates", body = Prediction),
        (status = 400, description = "Not JSON", body = ApiError),
        (status = 404, description = "No such model", body = ApiError),
        (status = 408, description = "The body did not arrive in time", body = ApiError),
        (status = 413, description = "Body over the limit", body = ApiError),
        (status = 422, description = "A bad field or a documented limit passed (named)", body = ApiError),
        (status = 429, description = "Busy: retry after the Retry-After seconds", body = ApiError),
        (status = 503, description = "Still loading", body = ApiError),
        (status = 504, description = "Over the server-side timeout", body = ApiError),
    ))]
async fn predict_posted(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Json<Prediction>> {
    let bytes = json_body(&headers, body)?;
    let worker_state = state.clone();
    // Decoding, checking and cutting the map run off the async threads, inside the timeout.
    let p = state.worker().prepare(move || prepare_scene(&worker_state, super::body::decode(&bytes)?)).await??;
    let set = Arc::new(map_set(&p.model.model.config.sample, vec![p.map]));
    run(&state, p.model, set, p.sample, p.settings, p.ids, p.skipped).await
}

/// A posted scene made the model's input: its sample and map, its agents' ids and the agents
/// skipped, with the model and settings it asks for.
pub(crate) struct Prepared {
    pub model: Arc<ServedModel>,
    pub settings: Settings,
    pub map: RecordingMap,
    pub sample: Sample,
    pub ids: Vec<String>,
    pub skipped: Vec<Skipped>,
}

/// A sample set of no samples holding `maps`, which samples refer to by index.
pub(crate) fn map_set(cfg: &SampleConfig, maps: Vec<RecordingMap>) -> SampleSet {
    SampleSet {
        config: cfg.clone(),
        recordings: maps,
        samples: Vec::new(),
        split: Split { train: vec![], val: vec![], test: vec![] },
    }
}

/// The posted scene checked and made a sample.
pub(crate) fn prepare_scene(state: &AppState, scene: PostedScene) -> ApiResult<Prepared> {
    let model = state.model(scene.model.as_deref())?;
    let settings = settings(&model, &scene.options, "options")?;
    let cfg = &model.model.config.sample;
    let (recording, ids, ego) = super::posted::recording_of(&scene, cfg.history, cfg.dt, cfg.piece_length)?;
    let (map, sample) = scene_sample(&recording, ego, cfg.history - 1, cfg)
        .map_err(|e| ApiError::invalid(format!("{e} (agents[{ego}] has {} states)", scene.agents[ego].history.len())))?;
    let skipped = (0..recording.tracks.len())
        .filter(|i| !sample.agents.iter().any(|a| a.track as usize == *i))
        .map(|i| Skipped {
            id: ids[i].clone(),
            reason: if recording.tracks[i].agent_type.class() == Class::Other {
                "agents of type Undefined are not predicted".into()
            } else {
                format!("farther than {} m from the ego at the current time", cfg.radius)
            },
        })
        .collect();
    let ids = sample.agents.iter().map(|a| ids[a.track as usize].clone()).collect();
    Ok(Prepared { model, settings, map, sample, ids, skipped })
}
