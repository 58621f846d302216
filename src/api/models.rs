//! The served models: configuration, components, parameter count, provenance and the shipped
//! training report.

use super::dto::ModelInfo;
use super::error::{ApiError, ApiResult};
use super::{AppState, ServedModel};
use axum::Json;
use axum::extract::{Path, State};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(list_models)).routes(routes!(model_report))
}

fn info(m: &ServedModel) -> ApiResult<ModelInfo> {
    let value = |v: serde_json::Result<serde_json::Value>| v.map_err(ApiError::internal);
    Ok(ModelInfo {
        name: m.name.clone(),
        parameters: m.parameters,
        config: value(serde_json::to_value(&m.checkpoint.model))?,
        provenance: value(serde_json::to_value(&m.checkpoint.provenance))?,
        training: value(serde_json::to_value(&m.checkpoint.training))?,
        report: m.report.clone(),
    })
}

/// The models this server predicts with; the first is the default for posted scenes.
#[utoipa::path(get, path = "/models", tag = "models", responses(
    (status = 200, description = "The served models", body = Vec<ModelInfo>),
    (status = 503, description = "Still loading", body = ApiError),
))]
async fn list_models(State(state): State<AppState>) -> ApiResult<Json<Vec<ModelInfo>>> {
    state.loaded()?.models.iter().map(|m| info(m)).collect::<ApiResult<Vec<_>>>().map(Json)
}

/// The shipped evaluation report of a model (Tables I, III, IV and V).
#[utoipa::path(get, path = "/models/{model}/report", tag = "models",
    params(("model" = String, Path, description = "Model name, as `/models` lists it")),
    responses(
        (status = 200, description = "The report (`report.json`)", body = Object),
        (status = 404, description = "No such model, or it has no report", body = ApiError),
        (status = 503, description = "Still loading", body = ApiError),
    ))]
async fn model_report(State(state): State<AppState>, Path(model): Path<String>) -> ApiResult<Json<serde_json::Value>> {
    let m = state.model(Some(&model))?;
    m.report.clone().map(Json).ok_or_else(|| ApiError::not_found(format!("model `{model}` has no report.json")))
}
