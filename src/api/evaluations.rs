//! Evaluation on request: a job scores a predictor on a split of a dataset in the background
//! (one job at a time), and its progress and result are polled.

use super::dto::{EvaluationJob, EvaluationRequest, JobState, PredictorName};
use super::error::{ApiError, ApiResult, ErrorKind};
use super::{AppState, ServedModel};
use crate::baselines::{ConstantVelocity, Ekf};
use crate::eval::report::{Report, predictor_report};
use crate::eval::{Scope, evaluate_some};
use crate::model::predictor::ModelPredictor;
use crate::predict::Predictor;
use crate::sample::SplitName;
use axum::Json;
use axum::extract::rejection::{JsonRejection, PathRejection};
use axum::extract::{Path, State};
use axum::http::StatusCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(start_evaluation)).routes(routes!(get_evaluation))
}

struct Job {
    request: EvaluationRequest,
    total: usize,
    done: AtomicUsize,
    /// None while running.
    outcome: Mutex<Option<Result<serde_json::Value, String>>>,
}

#[derive(Default)]
pub struct Jobs(Mutex<Vec<Arc<Job>>>);

impl Jobs {
    fn list(&self) -> std::sync::MutexGuard<'_, Vec<Arc<Job>>> {
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }
}

fn outcome(job: &Job) -> Option<Result<serde_json::Value, String>> {
    job.outcome.lock().unwrap_or_else(|p| p.into_inner()).clone()
}

fn view(id: usize, job: &Job) -> EvaluationJob {
    let (state, result, error) = match outcome(job) {
        None => (JobState::Running, None, None),
        Some(Ok(v)) => (JobState::Done, Some(v), None),
        Some(Err(e)) => (JobState::Failed, None, Some(e)),
    };
    EvaluationJob {
        id,
        state,
        request: job.request.clone(),
        done: job.done.load(Ordering::Relaxed),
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
    body: Result<Json<EvaluationRequest>, JsonRejection>,
) -> ApiResult<(StatusCode, Json<EvaluationJob>)> {
    let Json(request) = body?;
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
    let job = Arc::new(Job { request, total, done: AtomicUsize::new(0), outcome: Mutex::new(None) });
    let id = {
        let mut jobs = state.jobs().list();
        if jobs.iter().any(|j| outcome(j).is_none()) {
            return Err(ApiError::new(ErrorKind::Busy, "an evaluation is running; poll it and retry when it is done"));
        }
        jobs.push(job.clone());
        jobs.len() - 1
    };
    let worker_job = job.clone();
    tokio::task::spawn_blocking(move || {
        let j = &worker_job;
        let p = predictor(j.request.predictor, &model, hide / 100.0);
        let result = evaluate_some(
            &d.set,
            p.as_ref(),
            Scope { split, limit: j.request.limit, protocol: j.request.protocol.unwrap_or_default() },
            None,
            &j.done,
        )
        .map(|e| Report::new(&d.set, &d.hash, split, e.samples, vec![predictor_report(&p.name(), &e)]))
        .map_err(|e| e.to_string())
        .and_then(|r| serde_json::to_value(r).map_err(|e| e.to_string()));
        *j.outcome.lock().unwrap_or_else(|p| p.into_inner()) = Some(result);
    });
    Ok((StatusCode::ACCEPTED, Json(view(id, &job))))
}

/// An evaluation job: its progress, and its Table I / Table V report once done.
#[utoipa::path(get, path = "/evaluations/{id}", tag = "evaluations",
    params(("id" = usize, Path, description = "Job id")),
    responses(
        (status = 200, description = "The job", body = EvaluationJob),
        (status = 404, description = "No such job", body = ApiError),
        (status = 422, description = "A bad id", body = ApiError),
    ))]
async fn get_evaluation(
    State(state): State<AppState>,
    path: Result<Path<usize>, PathRejection>,
) -> ApiResult<Json<EvaluationJob>> {
    let Path(id) = path?;
    let jobs = state.jobs().list();
    let job = jobs.get(id).ok_or_else(|| ApiError::not_found(format!("evaluation job {id}")))?;
    Ok(Json(view(id, job)))
}
