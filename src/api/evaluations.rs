//! Evaluation on request: a job scores a predictor on a split of a dataset in the background
//! (one job at a time, on a pool of its own so that predictions keep their cores), its progress
//! and result are polled, and it can be cancelled. Finished jobs are kept for [`KEEP`] and at
//! most [`MAX_FINISHED`] of them.

use super::body::JsonBody;
use super::dto::{EvaluationJob, EvaluationRequest, JobState, PredictorName};
use super::error::{ApiError, ApiResult, ErrorKind};
use super::{AppState, ServedModel};
use crate::baselines::{ConstantVelocity, Ekf};
use crate::eval::report::{Report, predictor_report};
use crate::eval::{Progress, Scope, evaluate_some};
use crate::model::predictor::ModelPredictor;
use crate::predict::Predictor;
use crate::sample::SplitName;
use axum::Json;
use axum::extract::rejection::PathRejection;
use axum::extract::{Path, State};
use axum::http::StatusCode;
use std::collections::VecDeque;
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(start_evaluation, list_evaluations)).routes(routes!(get_evaluation, cancel_evaluation))
}

/// How long a finished job is kept, and how many finished jobs at most.
pub const KEEP: Duration = Duration::from_secs(3600);
pub const MAX_FINISHED: usize = 32;

struct Job {
    id: u64,
    request: EvaluationRequest,
    total: usize,
    progress: Progress,
    /// None while running; with the time it finished.
    outcome: Mutex<Option<(Result<serde_json::Value, String>, Instant)>>,
}

/// The jobs, oldest first, and the next id.
pub struct Jobs {
    list: Mutex<(VecDeque<Arc<Job>>, u64)>,
    pool: rayon::ThreadPool,
}

impl Default for Jobs {
    fn default() -> Jobs {
        // One thread: an evaluation never takes more than one core from the predictions.
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .thread_name(|_| "evaluation".into())
            .build()
            .expect("a one-thread pool can be built");
        Jobs { list: Mutex::new((VecDeque::new(), 0)), pool }
    }
}

impl Jobs {
    /// The jobs, with those finished too long ago or beyond [`MAX_FINISHED`] evicted first.
    fn list(&self) -> std::sync::MutexGuard<'_, (VecDeque<Arc<Job>>, u64)> {
        let mut guard = self.list.lock().unwrap_or_else(|p| p.into_inner());
        let finished_at = |j: &Job| outcome(j).map(|(_, at)| at);
        guard.0.retain(|j| finished_at(j).is_none_or(|at| at.elapsed() < KEEP));
        let mut finished = guard.0.iter().filter(|j| finished_at(j).is_some()).count();
        guard.0.retain(|j| {
            let evict = finished > MAX_FINISHED && finished_at(j).is_some();
            finished -= evict as usize;
            !evict
        });
        guard
    }

    fn find(&self, id: u64) -> ApiResult<Arc<Job>> {
        self.list().0.iter().find(|j| j.id == id).cloned().ok_or_else(|| ApiError::not_found(format!("evaluation job {id}")))
    }
}

fn outcome(job: &Job) -> Option<(Result<serde_json::Value, String>, Instant)> {
    job.outcome.lock().unwrap_or_else(|p| p.into_inner()).clone()
}

fn view(job: &Job, with_result: bool) -> EvaluationJob {
    let cancelled = job.progress.cancel.load(Ordering::Relaxed);
    let (state, result, error) = match outcome(job).map(|(r, _)| r) {
        None if cancelled => (JobState::Cancelled, None, None),
        None => (JobState::Running, None, None),
        Some(Ok(v)) => (JobState::Done, with_result.then_some(v), None),
        Some(Err(_)) if cancelled => (JobState::Cancelled, None, None),
        Some(Err(e)) => (JobState::Failed, None, Some(e)),
    };
    EvaluationJob {
        id: job.id,
        state,
        request: job.request.clone(),
        done: job.progress.done.load(Ordering::Relaxed),
        total: job.total,
        result,
        error,
    }
}

fn predictor<'a>(name: PredictorName, model: &'a ServedModel, hide: f64) -> Box<dyn Predictor + 'a> {
    match name {
        PredictorName::Cv => Box::new(ConstantVelocity),
        PredictorName::Ekf => Box::new(Ekf),
        PredictorName::Model => Box::new(ModelPredictor { hide, ..ModelPredictor::new(&model.model, &model.name) }),
    }
}

/// Starts scoring a predictor on a split (202 with the job); one job runs at a time.
#[utoipa::path(post, path = "/evaluations", tag = "evaluations",
    request_body(content = EvaluationRequest, description = "What to score"),
    responses(
        (status = 202, description = "The job, running", body = EvaluationJob),
        (status = 400, description = "Not JSON", body = ApiError),
        (status = 404, description = "No such dataset", body = ApiError),
        (status = 422, description = "A bad field (named)", body = ApiError),
        (status = 429, description = "A job is running: retry later", body = ApiError),
        (status = 503, description = "Still loading", body = ApiError),
    ))]
async fn start_evaluation(
    State(state): State<AppState>,
    body: Result<JsonBody<EvaluationRequest>, ApiError>,
) -> ApiResult<(StatusCode, Json<EvaluationJob>)> {
    let JsonBody(request) = body?;
    let d = state.dataset(&request.dataset)?;
    let model = state.model(Some(&d.model))?;
    let split = match request.split.as_deref().unwrap_or("val") {
        "train" => SplitName::Train,
        "val" => SplitName::Val,
        "test" => SplitName::Test,
        "all" => SplitName::All,
        other => return Err(ApiError::invalid(format!("split: `{other}` is not train, val, test or all"))),
    };
    let hide = request.hide_polylines.unwrap_or(0.0);
    if !(0.0..=100.0).contains(&hide) {
        return Err(ApiError::invalid(format!("hide_polylines: {hide} is not a percentage in [0, 100]")));
    }
    let in_split = d.set.of_split(split).count();
    let total = request.limit.map_or(in_split, |l| l.min(in_split));
    if total == 0 {
        return Err(ApiError::invalid(format!("split: the {split:?} split of `{}` holds no scenes to score", d.name)));
    }
    let job = {
        let mut jobs = state.jobs().list();
        if jobs.0.iter().any(|j| outcome(j).is_none()) {
            return Err(ApiError::new(ErrorKind::Busy, "an evaluation is running; poll it and retry when it is done"));
        }
        jobs.1 += 1;
        let job = Arc::new(Job { id: jobs.1, request, total, progress: Progress::default(), outcome: Mutex::new(None) });
        jobs.0.push_back(job.clone());
        job
    };
    let worker_job = job.clone();
    state.jobs().pool.spawn(move || {
        let j = &worker_job;
        let p = predictor(j.request.predictor, &model, hide / 100.0);
        let result = evaluate_some(
            &d.set,
            p.as_ref(),
            Scope { split, limit: j.request.limit, protocol: j.request.protocol.unwrap_or_default() },
            None,
            &j.progress,
        )
        .map(|e| Report::new(&d.set, &d.hash, split, e.samples, vec![predictor_report(&p.name(), &e)]))
        .map_err(|e| e.to_string())
        .and_then(|r| serde_json::to_value(r).map_err(|e| e.to_string()));
        *j.outcome.lock().unwrap_or_else(|p| p.into_inner()) = Some((result, Instant::now()));
    });
    Ok((StatusCode::ACCEPTED, Json(view(&job, true))))
}

/// The jobs kept (running first or not, oldest first), without their reports.
#[utoipa::path(get, path = "/evaluations", tag = "evaluations",
    responses((status = 200, description = "The jobs", body = Vec<EvaluationJob>)))]
async fn list_evaluations(State(state): State<AppState>) -> Json<Vec<EvaluationJob>> {
    Json(state.jobs().list().0.iter().map(|j| view(j, false)).collect())
}

/// Deletes a job: a running one is cancelled (it stops within a scene or so), and either way it
/// is forgotten at once; the answer is the job as it stood.
#[utoipa::path(delete, path = "/evaluations/{id}", tag = "evaluations",
    params(("id" = u64, Path, description = "Job id")),
    responses(
        (status = 200, description = "Deleted (and cancelled if it was running): the job as it stood", body = EvaluationJob),
        (status = 404, description = "No such job", body = ApiError),
        (status = 422, description = "A bad id", body = ApiError),
    ))]
async fn cancel_evaluation(
    State(state): State<AppState>,
    path: Result<Path<u64>, PathRejection>,
) -> ApiResult<Json<EvaluationJob>> {
    let Path(id) = path?;
    let job = state.jobs().find(id)?;
    job.progress.cancel.store(true, Ordering::Relaxed);
    let stood = view(&job, false);
    state.jobs().list().0.retain(|j| j.id != id);
    Ok(Json(stood))
}

/// An evaluation job: its progress, and its Table I / Table V report once done.
#[utoipa::path(get, path = "/evaluations/{id}", tag = "evaluations",
    params(("id" = u64, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job", body = EvaluationJob),
        (status = 404, description = "No such job", body = ApiError),
        (status = 422, description = "A bad id", body = ApiError),
    ))]
async fn get_evaluation(State(state): State<AppState>, path: Result<Path<u64>, PathRejection>) -> ApiResult<Json<EvaluationJob>> {
    let Path(id) = path?;
    Ok(Json(view(&*state.jobs().find(id)?, true)))
}
