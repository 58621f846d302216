//! Liveness (the process answers) and readiness (the model and data are loaded); both open.

use super::AppState;
use super::dto::{Health, Readiness};
use axum::Json;
use axum::extract::State;
use axum::http::StatusCode;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn routes() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(health)).routes(routes!(ready))
}

/// Liveness: 200 while the process serves requests.
#[utoipa::path(get, path = "/health", tag = "health", responses((status = 200, description = "Alive", body = Health)))]
async fn health() -> Json<Health> {
    Json(Health { status: "ok".into() })
}

/// Readiness: 200 once the model and the datasets are loaded, 503 before.
#[utoipa::path(get, path = "/ready", tag = "health", responses(
    (status = 200, description = "Ready to predict", body = Readiness),
    (status = 503, description = "Still loading", body = Readiness),
))]
async fn ready(State(state): State<AppState>) -> (StatusCode, Json<Readiness>) {
    match state.loaded() {
        Ok(l) => (
            StatusCode::OK,
            Json(Readiness {
                ready: true,
                models: l.models.iter().map(|m| m.name.clone()).collect(),
                datasets: l.datasets.iter().map(|d| d.name.clone()).collect(),
                progress: Vec::new(),
            }),
        ),
        Err(_) => {
            let loading =
                Readiness { ready: false, models: Vec::new(), datasets: Vec::new(), progress: crate::progress::active() };
            (StatusCode::SERVICE_UNAVAILABLE, Json(loading))
        }
    }
}
