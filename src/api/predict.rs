//! Prediction: for a stored scene, and for a scene the client posts in its own coordinates. Both
//! run the model through the shared predictor on the worker and answer, per agent, K trajectories
//! with probabilities, most probable first.

use super::datasets::{placer, sample_of};
use super::dto::{AgentModes, Frame, Mode, PostedScene, PredictOptions, Prediction, Skipped};
use super::error::{ApiError, ApiResult, ErrorKind};
use super::{AppState, MAX_AGENTS, MAX_EXTENT, MAX_PIECES, MAX_POINTS, MAX_POLYLINES, ServedModel};
use crate::model::predictor::ModelPredictor;
use crate::predict::Predictor;
use crate::sample::{Sample, SampleSet, Split, scene_sample};
use crate::scene::{AgentType, Class, Constraint, Map, Polyline, Recording, State as AgentState, Track};
use axum::Json;
use axum::body::Bytes;
use axum::extract::rejection::{BytesRejection, JsonRejection, PathRejection};
use axum::extract::{Path, State};
use axum::http::{HeaderMap, header};
use std::sync::Arc;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(predict_scene)).routes(routes!(predict_posted))
}

/// The checked options: K, denoising steps, the hidden share, the frame.
struct Settings {
    modes: usize,
    steps: usize,
    hide: f64,
    frame: Frame,
}

fn settings(model: &ServedModel, o: &PredictOptions, field: &str) -> ApiResult<Settings> {
    let c = &model.model.config.architecture;
    let modes = o.modes.unwrap_or(c.modes);
    if !(1..=c.modes).contains(&modes) {
        return Err(ApiError::invalid(format!("{field}.modes: {modes} is not in 1..={}", c.modes)));
    }
    let steps = o.steps.unwrap_or(c.leapfrog_steps);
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
    let place = placer(sample.ego, frame);
    let agents = predictions
        .into_iter()
        .zip(&sample.agents)
        .zip(ids)
        .map(|((p, a), id)| AgentModes {
            id,
            agent_type: a.agent_type.name().into(),
            modes: p
                .modes
                .iter()
                .zip(&p.probabilities)
                .map(|(m, &probability)| Mode {
                    probability,
                    points: m.iter().map(|q| place([q[0] as f64, q[1] as f64])).collect(),
                })
                .collect(),
        })
        .collect();
    Ok(Json(Prediction {
        model: model.name.clone(),
        frame_of_reference: frame,
        dt: model.model.config.sample.dt,
        agents,
        skipped,
        inference_ms: timed.compute_s * 1e3,
    }))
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
    body: Result<Json<PredictOptions>, JsonRejection>,
) -> ApiResult<Json<Prediction>> {
    let (Path((dataset, id)), Json(options)) = (path?, body?);
    let d = state.dataset(&dataset)?;
    let model = state.model(Some(&d.model))?;
    let s = settings(&model, &options, "body")?;
    let sample = sample_of(&d, id)?.clone();
    let ids = sample.agents.iter().map(|a| a.track.to_string()).collect();
    run(&state, model, d.set.clone(), sample, s, ids, Vec::new()).await
}

fn default_size(t: AgentType) -> [f64; 2] {
    match t {
        AgentType::Car => [4.6, 1.9],
        AgentType::MediumVehicle => [5.5, 2.1],
        AgentType::Bus => [12.0, 2.6],
        AgentType::Pedestrian => [0.5, 0.5],
        AgentType::Bicycle => [1.8, 0.6],
        AgentType::Motorcycle | AgentType::Undefined => [2.2, 0.8],
    }
}

fn finite(v: f64, field: &str) -> ApiResult<f64> {
    if v.is_finite() && v.abs() <= 1e7 {
        Ok(v)
    } else {
        Err(ApiError::invalid(format!("{field}: {v} is not a finite coordinate")))
    }
}

/// Whether `p` lies within [`MAX_EXTENT`] of `centre`.
fn within(p: [f64; 2], centre: [f64; 2], field: &str) -> ApiResult<()> {
    let d = (p[0] - centre[0]).hypot(p[1] - centre[1]);
    if d <= MAX_EXTENT {
        Ok(())
    } else {
        Err(ApiError::new(ErrorKind::TooLarge, format!("{field}: {d:.0} m from the ego, the limit is {MAX_EXTENT} m")))
    }
}

/// The posted scene as a recording of T_p frames `dt` apart, the last at the current time, its
/// ids, and the ego's index. Every point must lie within [`MAX_EXTENT`] of the ego's current
/// position, and the map must cut into at most [`MAX_PIECES`] pieces of `piece_length`.
fn recording_of(scene: &PostedScene, history: usize, dt: f64, piece_length: f64) -> ApiResult<(Recording, Vec<String>, usize)> {
    let too_large = |m: String| ApiError::new(ErrorKind::TooLarge, m);
    if scene.agents.is_empty() {
        return Err(ApiError::invalid("agents: at least one agent is needed"));
    }
    let ego = scene.ego.unwrap_or(0);
    let Some(ego_agent) = scene.agents.get(ego) else {
        return Err(ApiError::invalid(format!("ego: {ego} is not an agent index (0..{})", scene.agents.len())));
    };
    if AgentType::from_name(&ego_agent.agent_type).is_some_and(|t| t.class() == Class::Other) {
        return Err(ApiError::invalid(format!("ego: agents[{ego}] is of type Undefined, which the model does not predict")));
    }
    let centre = ego_agent.history.last().map(|s| [s.x, s.y]).unwrap_or_default();
    if scene.agents.len() > MAX_AGENTS {
        return Err(too_large(format!("agents: {} agents, the limit is {MAX_AGENTS}", scene.agents.len())));
    }
    if scene.polylines.len() > MAX_POLYLINES {
        return Err(too_large(format!("polylines: {} polylines, the limit is {MAX_POLYLINES}", scene.polylines.len())));
    }
    let mut tracks = Vec::new();
    for (i, a) in scene.agents.iter().enumerate() {
        let field = format!("agents[{i}]");
        let agent_type = AgentType::from_name(&a.agent_type).ok_or_else(|| {
            let known: Vec<&str> = AgentType::ALL.iter().map(|t| t.name()).collect();
            ApiError::invalid(format!("{field}.agent_type: `{}` is not one of {}", a.agent_type, known.join(", ")))
        })?;
        if a.history.is_empty() || a.history.len() > history {
            return Err(ApiError::new(
                if a.history.is_empty() { ErrorKind::InvalidField } else { ErrorKind::TooLarge },
                format!("{field}.history: {} states, 1 to {history} are taken", a.history.len()),
            ));
        }
        let size = a.size.unwrap_or(default_size(agent_type));
        for (k, v) in size.iter().enumerate() {
            if !(v.is_finite() && *v > 0.0 && *v < 100.0) {
                return Err(ApiError::invalid(format!("{field}.size[{k}]: {v} is not a length in metres")));
            }
        }
        let points = a
            .history
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let p = [finite(s.x, &format!("{field}.history[{k}].x"))?, finite(s.y, &format!("{field}.history[{k}].y"))?];
                within(p, centre, &format!("{field}.history[{k}]"))?;
                Ok(p)
            })
            .collect::<ApiResult<Vec<[f64; 2]>>>()?;
        let mut states: Vec<AgentState> = Vec::new();
        for (k, s) in a.history.iter().enumerate() {
            let (from, to) = if k == 0 { (0, 1.min(points.len() - 1)) } else { (k - 1, k) };
            let d = [points[to][0] - points[from][0], points[to][1] - points[from][1]];
            let moving = d[0].hypot(d[1]) > 1e-3;
            let previous = states.last().map_or(0.0, |p| p.heading);
            let heading = match s.heading {
                Some(h) => finite(h, &format!("{field}.history[{k}].heading"))?,
                None if moving => d[1].atan2(d[0]),
                None => previous,
            };
            let along = (d[0] * heading.cos() + d[1] * heading.sin()) / dt;
            let speed = match s.speed {
                Some(v) => finite(v, &format!("{field}.history[{k}].speed"))?,
                None => along,
            };
            states.push(AgentState { x: points[k][0], y: points[k][1], heading, speed, accel: [0.0, 0.0] });
        }
        tracks.push(Track { agent_type, size, first_frame: history - states.len(), states });
    }
    let mut map = Map::default();
    let mut pieces = 0usize;
    for (i, p) in scene.polylines.iter().enumerate() {
        if p.points.len() < 2 || p.points.len() > MAX_POINTS {
            return Err(ApiError::new(
                if p.points.len() < 2 { ErrorKind::InvalidField } else { ErrorKind::TooLarge },
                format!("polylines[{i}].points: {} points, 2 to {MAX_POINTS} are taken", p.points.len()),
            ));
        }
        let points = p
            .points
            .iter()
            .enumerate()
            .map(|(k, q)| {
                let point = [
                    finite(q[0], &format!("polylines[{i}].points[{k}][0]"))?,
                    finite(q[1], &format!("polylines[{i}].points[{k}][1]"))?,
                ];
                within(point, centre, &format!("polylines[{i}].points[{k}]"))?;
                Ok(point)
            })
            .collect::<ApiResult<Vec<_>>>()?;
        pieces +=
            if p.closed { 1 } else { (crate::scene::geometry::polyline_length(&points, false) / piece_length).ceil() as usize };
        if pieces > MAX_PIECES {
            return Err(too_large(format!("polylines: the map cuts into more than {MAX_PIECES} pieces of {piece_length} m")));
        }
        let constraint = if p.kind == super::dto::PolylineKind::Soft { Constraint::Soft } else { Constraint::Hard };
        map.polylines.push(Polyline { constraint, closed: p.closed, points });
    }
    let ids = scene.agents.iter().enumerate().map(|(i, a)| a.id.clone().unwrap_or_else(|| i.to_string())).collect();
    let recording = Recording {
        name: "posted".into(),
        start_time: String::new(),
        frame_times: (0..history).map(|k| k as f64 * dt).collect(),
        tracks,
        obstacles: Vec::new(),
        map,
    };
    Ok((recording, ids, ego))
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
    let bytes = body?;
    let json = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).is_some_and(|v| v.starts_with("application/json"));
    if !json {
        return Err(ApiError::new(ErrorKind::MalformedJson, "expected a body with Content-Type: application/json"));
    }
    let worker_state = state.clone();
    // Decoding, checking and cutting the map run off the async threads, inside the timeout.
    let (model, s, set, sample, sample_ids, skipped) =
        state.worker().prepare(move || prepare_posted(&worker_state, &bytes)).await??;
    run(&state, model, Arc::new(set), sample, s, sample_ids, skipped).await
}

type Prepared = (Arc<ServedModel>, Settings, SampleSet, Sample, Vec<String>, Vec<Skipped>);

/// The posted scene decoded, checked and made a sample, with its ids and the agents skipped.
fn prepare_posted(state: &AppState, bytes: &[u8]) -> ApiResult<Prepared> {
    let scene: PostedScene = super::dto::decode(bytes)?;
    let model = state.model(scene.model.as_deref())?;
    let s = settings(&model, &scene.options, "options")?;
    let cfg = &model.model.config.sample;
    let (recording, ids, ego) = recording_of(&scene, cfg.history, cfg.dt, cfg.piece_length)?;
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
    let sample_ids = sample.agents.iter().map(|a| ids[a.track as usize].clone()).collect();
    let set = SampleSet {
        config: cfg.clone(),
        recordings: vec![map],
        samples: Vec::new(),
        split: Split { train: vec![], val: vec![], test: vec![] },
    };
    Ok((model, s, set, sample, sample_ids, skipped))
}
