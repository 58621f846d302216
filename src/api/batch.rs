//! Batch prediction: many posted scenes in one request, one result or one error each (in the
//! order sent), the scenes that ask for the same model and settings run through the model in one
//! batch (far above one scene at a time in throughput).

use super::body::json_body;
use super::dto::{PostedScene, Prediction};
use super::error::{ApiError, ApiResult, ErrorKind};
use super::predict::{Prepared, answer, map_set, prepare_scene};
use super::{AppState, ServedModel};
use crate::model::predictor::ModelPredictor;
use axum::Json;
use axum::body::Bytes;
use axum::extract::State;
use axum::extract::rejection::BytesRejection;
use axum::http::HeaderMap;
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use std::time::Instant;
use utoipa::ToSchema;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Scenes one batch may hold.
pub const MAX_BATCH: usize = 64;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(predict_batch))
}

#[derive(Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct BatchRequest {
    /// 1 to 64 scenes, each as `POST /predict` takes it.
    #[schema(min_items = 1, max_items = 64)]
    pub scenes: Vec<PostedScene>,
}

/// One scene's outcome: its prediction, or the error `POST /predict` would have answered.
#[derive(Serialize, ToSchema)]
pub struct BatchItem {
    /// The status `POST /predict` would have answered for this scene alone.
    pub status: u16,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub prediction: Option<Prediction>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<ApiError>,
}

#[derive(Serialize, ToSchema)]
pub struct BatchPrediction {
    /// In the order of the scenes sent.
    pub results: Vec<BatchItem>,
    /// Model batches run (one per model and settings) and the time the request spent in them.
    pub batches: usize,
    pub inference_ms: f64,
}

/// Predicts several posted scenes at once. A scene that is refused (a limit, an unknown model or
/// type) gets its error in its place and does not stop the others; the request itself fails when
/// it is not a list of 1 to 64 scenes of the documented shape.
#[utoipa::path(post, path = "/predict/batch", tag = "predict",
    request_body(content = BatchRequest, description = "The scenes"),
    responses(
        (status = 200, description = "One result or error per scene, in order", body = BatchPrediction),
        (status = 400, description = "Not JSON", body = ApiError),
        (status = 408, description = "The body did not arrive in time", body = ApiError),
        (status = 413, description = "Body over the limit", body = ApiError),
        (status = 422, description = "Not a list of 1 to 64 scenes", body = ApiError),
        (status = 429, description = "Busy: retry after the Retry-After seconds", body = ApiError),
        (status = 503, description = "Still loading", body = ApiError),
        (status = 504, description = "Over the server-side timeout", body = ApiError),
    ))]
async fn predict_batch(
    State(state): State<AppState>,
    headers: HeaderMap,
    body: Result<Bytes, BytesRejection>,
) -> ApiResult<Json<BatchPrediction>> {
    let bytes = json_body(&headers, body)?;
    state.loaded()?;
    let worker_state = state.clone();
    let prepared = state.worker().prepare(move || prepare_all(&worker_state, &bytes)).await??;
    let mut results: Vec<Option<BatchItem>> = Vec::new();
    let mut groups: Vec<Group> = Vec::new();
    for (i, p) in prepared.into_iter().enumerate() {
        results.push(None);
        match p {
            Err(e) => results[i] = Some(failed(e)),
            Ok(p) => {
                let key = (p.settings.modes, p.settings.steps, p.settings.hide.to_bits());
                match groups.iter_mut().find(|(m, k, _)| Arc::ptr_eq(m, &p.model) && *k == key) {
                    Some((_, _, members)) => members.push((i, p)),
                    None => groups.push((p.model.clone(), key, vec![(i, p)])),
                }
            }
        }
    }
    let (batches, started) = (groups.len(), Instant::now());
    let mut inference_s = 0.0;
    for (model, (modes, steps, hide), members) in groups {
        let agents = members.iter().map(|(_, p)| p.sample.agents.len()).sum();
        let (mut samples, mut maps) = (Vec::new(), Vec::new());
        for (n, (_, p)) in members.iter().enumerate() {
            let mut sample = p.sample.clone();
            sample.recording = n as u32;
            samples.push(sample);
            maps.push(p.map.clone());
        }
        let set = map_set(&model.model.config.sample, maps);
        let worker_model = model.clone();
        let hide = f64::from_bits(hide);
        let timed = state
            .worker()
            .run(agents, move || {
                let p = ModelPredictor { modes, steps, hide, ..ModelPredictor::new(&worker_model.model, &worker_model.name) };
                p.predict_many(&set, &samples.iter().collect::<Vec<_>>())
            })
            .await;
        let outcome = timed.and_then(|t| {
            state.telemetry().inference(agents, t.queue_s, t.compute_s);
            inference_s += t.compute_s;
            t.value.map(|v| (v, t.compute_s)).map_err(ApiError::internal)
        });
        for (n, (i, p)) in members.into_iter().enumerate() {
            results[i] = Some(match &outcome {
                Ok((predictions, compute_s)) => BatchItem {
                    status: 200,
                    prediction: Some(answer(&model, &p.sample, &predictions[n], p.ids, p.skipped, p.settings.frame, *compute_s)),
                    error: None,
                },
                Err(e) => failed(ApiError::new(e.kind, e.message.clone())),
            });
        }
    }
    tracing::debug!("batch of {} scenes in {batches} model batches, {:?}", results.len(), started.elapsed());
    let results = results.into_iter().map(|r| r.expect("every scene has its result")).collect();
    Ok(Json(BatchPrediction { results, batches, inference_ms: inference_s * 1e3 }))
}

/// Scenes that run in one model batch: the model, the settings (K, steps, hidden share as bits)
/// and the members with their places in the request.
type Group = (Arc<ServedModel>, (usize, usize, u64), Vec<(usize, Prepared)>);

fn failed(e: ApiError) -> BatchItem {
    BatchItem { status: e.kind.status().as_u16(), prediction: None, error: Some(e) }
}

/// What the schema states of a scene beyond its shape (item counts, `modes` ≥ 1, the hidden
/// share in [0, 100]): a scene that breaks it fails the whole request, as the schema says; the
/// limits the schema cannot state (history lengths, types, the model's K) are per scene.
fn conforms(scene: &PostedScene) -> Result<(), String> {
    use super::{MAX_AGENTS, MAX_POINTS, MAX_POLYLINES};
    if !(1..=MAX_AGENTS).contains(&scene.agents.len()) {
        return Err(format!("agents: {} agents, 1 to {MAX_AGENTS} are taken", scene.agents.len()));
    }
    if scene.polylines.len() > MAX_POLYLINES {
        return Err(format!("polylines: {} polylines, at most {MAX_POLYLINES} are taken", scene.polylines.len()));
    }
    if let Some((k, p)) = scene.polylines.iter().enumerate().find(|(_, p)| !(2..=MAX_POINTS).contains(&p.points.len())) {
        return Err(format!("polylines[{k}].points: {} points, 2 to {MAX_POINTS} are taken", p.points.len()));
    }
    if scene.options.modes == Some(0) {
        return Err("options.modes: 0 is under 1".into());
    }
    match scene.options.hide_polylines {
        Some(h) if !(0.0..=100.0).contains(&h) => Err(format!("options.hide_polylines: {h} is not in [0, 100]")),
        _ => Ok(()),
    }
}

/// The body decoded as a list of scenes (a scene of the wrong shape fails the request, as the
/// schema says), each then checked and made a sample on its own (its errors name `scenes[i]`).
fn prepare_all(state: &AppState, bytes: &[u8]) -> ApiResult<Vec<ApiResult<Prepared>>> {
    let request: BatchRequest = super::body::decode(bytes)?;
    if request.scenes.is_empty() || request.scenes.len() > MAX_BATCH {
        let kind = if request.scenes.is_empty() { ErrorKind::InvalidField } else { ErrorKind::TooLarge };
        return Err(ApiError::new(kind, format!("scenes: {} scenes, 1 to {MAX_BATCH} are taken", request.scenes.len())));
    }
    for (i, scene) in request.scenes.iter().enumerate() {
        conforms(scene).map_err(|m| ApiError::invalid(format!("scenes[{i}].{m}")))?;
    }
    Ok(request
        .scenes
        .into_iter()
        .enumerate()
        .map(|(i, scene)| prepare_scene(state, scene).map_err(|e| ApiError::new(e.kind, format!("scenes[{i}]: {}", e.message))))
        .collect())
}
