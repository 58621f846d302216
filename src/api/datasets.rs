//! Browsing a dataset: its recordings, its scenes (the paper's samples: one ego at one time),
//! paged and filtered, one scene with its agents and polylines in the world or the ego frame, and
//! a recording's whole map for drawing the lot.

use super::dto::{
    DatasetInfo, Frame, FrameQuery, MapLine, Pose, RecordingInfo, RecordingMap, Scene, SceneAgent, ScenePage, SceneQuery,
    SceneSummary,
};
use super::error::{ApiError, ApiResult};
use super::{AppState, Dataset};
use crate::sample::{EgoFrame, Sample, SplitName};
use crate::scene::{Class, Constraint};
use axum::Json;
use axum::extract::rejection::{PathRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The largest page of the scene list (the schema states it too).
pub const MAX_PAGE: usize = 500;
pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(list_datasets))
        .routes(routes!(list_scenes))
        .routes(routes!(get_scene))
        .routes(routes!(get_map))
}

fn split_of(d: &Dataset, recording: &str) -> &'static str {
    d.set.split.part_of(recording).unwrap_or(SplitName::Train).name()
}

pub fn info(d: &Dataset) -> DatasetInfo {
    let mut per_recording = vec![0usize; d.set.recordings.len()];
    for s in &d.set.samples {
        per_recording[s.recording as usize] += 1;
    }
    let c = &d.set.config;
    DatasetInfo {
        name: d.name.clone(),
        format: d.format.clone(),
        model: d.model.clone(),
        content_hash: d.hash.clone(),
        samples: d.set.samples.len(),
        history: c.history,
        future: c.future,
        dt: c.dt,
        radius: c.radius,
        recordings: d
            .set
            .recordings
            .iter()
            .zip(per_recording)
            .map(|(r, samples)| RecordingInfo { name: r.name.clone(), split: split_of(d, &r.name).into(), samples })
            .collect(),
    }
}

/// The datasets this server browses and predicts on.
#[utoipa::path(get, path = "/datasets", tag = "datasets", responses(
    (status = 200, description = "The datasets", body = Vec<DatasetInfo>),
    (status = 503, description = "Still loading", body = ApiError),
))]
async fn list_datasets(State(state): State<AppState>) -> ApiResult<Json<Vec<DatasetInfo>>> {
    Ok(Json(state.loaded()?.datasets.iter().map(|d| info(d)).collect()))
}

fn count(sample: &Sample, class: Class) -> usize {
    sample.agents.iter().filter(|a| a.agent_type.class() == class).count()
}

/// The scenes of a dataset, in recording and ego order (consecutive scenes of one ego play back
/// its drive), paged and filtered.
#[utoipa::path(get, path = "/datasets/{dataset}/scenes", tag = "datasets",
    params(("dataset" = String, Path, description = "Dataset name"), SceneQuery),
    responses(
        (status = 200, description = "One page of scenes", body = ScenePage),
        (status = 404, description = "No such dataset", body = ApiError),
        (status = 422, description = "A bad filter (named)", body = ApiError),
        (status = 503, description = "Still loading", body = ApiError),
    ))]
async fn list_scenes(
    State(state): State<AppState>,
    dataset: Result<Path<String>, PathRejection>,
    query: Result<Query<SceneQuery>, QueryRejection>,
) -> ApiResult<Json<ScenePage>> {
    let (Path(dataset), Query(q)) = (dataset?, query?);
    let d = state.dataset(&dataset)?;
    let limit = q.limit.unwrap_or(50);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(ApiError::invalid(format!("limit: {limit} is not in 1..={MAX_PAGE}")));
    }
    let class = q.class.map(|c| c.class());
    let recording = match &q.recording {
        Some(name) => Some(
            d.set
                .recordings
                .iter()
                .position(|r| &r.name == name)
                .ok_or_else(|| ApiError::not_found(format!("recording `{name}` in dataset `{dataset}`")))?,
        ),
        None => None,
    };
    let passing: Vec<(usize, &Sample)> = d
        .set
        .samples
        .iter()
        .enumerate()
        .filter(|(_, s)| recording.is_none_or(|r| s.recording as usize == r))
        .filter(|(_, s)| q.min_agents.is_none_or(|m| s.agents.len() >= m) && q.max_agents.is_none_or(|m| s.agents.len() <= m))
        .filter(|(_, s)| class.is_none_or(|c| count(s, c) > 0))
        .collect();
    let offset = q.offset.unwrap_or(0);
    let scenes = passing
        .iter()
        .skip(offset)
        .take(limit)
        .map(|&(id, s)| {
            let name = &d.set.recordings[s.recording as usize].name;
            SceneSummary {
                id,
                recording: name.clone(),
                frame: s.frame,
                split: split_of(&d, name).into(),
                ego_track: s.agents[0].track,
                agents: s.agents.len(),
                vehicles: count(s, Class::Vehicle),
                pedestrians: count(s, Class::Pedestrian),
                cyclists: count(s, Class::Cyclist),
            }
        })
        .collect();
    Ok(Json(ScenePage { total: passing.len(), offset, limit, scenes }))
}

/// Scene `id` of a dataset, or `not_found`.
pub fn sample_of(d: &Dataset, id: usize) -> ApiResult<&Sample> {
    d.set
        .samples
        .get(id)
        .ok_or_else(|| ApiError::not_found(format!("scene {id} (dataset `{}` has {} scenes)", d.name, d.set.samples.len())))
}

/// Turns ego-frame points into the requested frame.
pub fn placer(ego: EgoFrame, frame: Frame) -> impl Fn([f64; 2]) -> [f64; 2] {
    move |p| if frame == Frame::World { ego.to_world(p) } else { p }
}

/// One scene: every agent with its type, size, history and ground-truth future, and the soft
/// and hard polylines the model sees.
#[utoipa::path(get, path = "/datasets/{dataset}/scenes/{id}", tag = "datasets",
    params(("dataset" = String, Path, description = "Dataset name"), ("id" = usize, Path, description = "Scene id"), FrameQuery),
    responses(
        (status = 200, description = "The scene", body = Scene),
        (status = 404, description = "No such dataset or scene", body = ApiError),
        (status = 422, description = "A bad parameter (named)", body = ApiError),
        (status = 503, description = "Still loading", body = ApiError),
    ))]
async fn get_scene(
    State(state): State<AppState>,
    path: Result<Path<(String, usize)>, PathRejection>,
    query: Result<Query<FrameQuery>, QueryRejection>,
) -> ApiResult<Json<Scene>> {
    let (Path((dataset, id)), Query(q)) = (path?, query?);
    let d = state.dataset(&dataset)?;
    let s = sample_of(&d, id)?;
    let frame = q.frame.unwrap_or_default();
    let place = placer(s.ego, frame);
    let heading = |h: f64| if frame == Frame::World { s.ego.heading_to_world(h) } else { h };
    let agents = s
        .agents
        .iter()
        .map(|a| SceneAgent {
            track: a.track,
            agent_type: a.agent_type.name().into(),
            class: a.agent_type.class().name().into(),
            size: a.size,
            history: a
                .history
                .iter()
                .zip(&a.history_valid)
                .map(|(f, ok)| {
                    let [x, y] = place([f[0] as f64, f[1] as f64]);
                    ok.then_some(Pose { x, y, heading: heading(f[2] as f64), speed: f[3] as f64 })
                })
                .collect(),
            future: a.future.iter().zip(&a.future_valid).map(|(p, ok)| ok.then(|| place([p[0] as f64, p[1] as f64]))).collect(),
            scored: a.scored(),
        })
        .collect();
    let lines = |c: Constraint| -> Vec<MapLine> {
        let to_view = |p: &[f64; 2]| place(s.ego.to_ego(*p));
        d.set.pieces(s, c).map(|p| MapLine { points: p.points.iter().map(to_view).collect(), closed: p.closed }).collect()
    };
    Ok(Json(Scene {
        id,
        recording: d.set.recordings[s.recording as usize].name.clone(),
        frame: s.frame,
        frame_of_reference: frame,
        ego: Pose {
            x: s.ego.x,
            y: s.ego.y,
            heading: s.ego.heading,
            speed: s.agents[0].history.last().map_or(0.0, |f| f[3] as f64),
        },
        dt: d.set.config.dt,
        agents,
        soft_polylines: lines(Constraint::Soft),
        hard_polylines: lines(Constraint::Hard),
    }))
}

/// A recording's whole map (world frame): every soft and hard polyline piece.
#[utoipa::path(get, path = "/datasets/{dataset}/recordings/{recording}/map", tag = "datasets",
    params(("dataset" = String, Path, description = "Dataset name"), ("recording" = String, Path, description = "Recording name")),
    responses(
        (status = 200, description = "The map", body = RecordingMap),
        (status = 404, description = "No such dataset or recording", body = ApiError),
        (status = 503, description = "Still loading", body = ApiError),
    ))]
async fn get_map(
    State(state): State<AppState>,
    path: Result<Path<(String, String)>, PathRejection>,
) -> ApiResult<Json<RecordingMap>> {
    let Path((dataset, recording)) = path?;
    let d = state.dataset(&dataset)?;
    let r = d
        .set
        .recordings
        .iter()
        .find(|r| r.name == recording)
        .ok_or_else(|| ApiError::not_found(format!("recording `{recording}` in dataset `{dataset}`")))?;
    let lines = |c: Constraint| {
        r.pieces.iter().filter(|p| p.constraint == c).map(|p| MapLine { points: p.points.clone(), closed: p.closed }).collect()
    };
    Ok(Json(RecordingMap { recording, soft_polylines: lines(Constraint::Soft), hard_polylines: lines(Constraint::Hard) }))
}
