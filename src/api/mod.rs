//! The HTTP API: `app(state) -> Router` is the one seam that `serve` and the tests use.
//! Resources live one per file ([`health`], [`models`], [`datasets`], [`predict`],
//! [`evaluations`]); [`dto`] holds the plain request and response types, [`error`] the one
//! error shape and its status table, [`worker`] the bounded model compute and [`telemetry`] the
//! Prometheus metrics. The API reaches the model only through the predictor and the worker.

pub mod batch;
pub mod body;
pub mod catalog;
pub mod datasets;
pub mod dto;
pub mod error;
pub mod evaluations;
pub mod health;
pub mod info;
pub mod models;
pub mod posted;
pub mod predict;
pub mod request_id;
pub mod stream;
pub mod telemetry;
pub mod worker;

use crate::model::ParkDiffusion;
use crate::sample::SampleSet;
use crate::train::checkpoint::Checkpoint;
use axum::Router;
use axum::extract::DefaultBodyLimit;
use axum::http::HeaderValue;
use error::{ApiError, ApiResult, ErrorKind};
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};
use std::time::Duration;
use tower_http::cors::CorsLayer;
use tower_http::services::ServeDir;
use tower_http::trace::{DefaultOnFailure, TraceLayer};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;
use utoipa_swagger_ui::SwaggerUi;

/// Documented limits of a posted scene (beyond them: `too_large`).
pub const MAX_AGENTS: usize = 64;
pub const MAX_POLYLINES: usize = 256;
pub const MAX_POINTS: usize = 512;
/// Every posted point lies within this many metres of the ego's current position. Coordinates
/// themselves may be large (UTM eastings), but a parking lot is a few hundred metres across and
/// the model sees 20 m around the ego, so 1 km leaves room for any crop of a map while bounding
/// the work one polyline can cause.
pub const MAX_EXTENT: f64 = 1000.0;
/// Pieces a posted map may be cut into (polylines are cut every few metres for the map encoder):
/// 256 polylines of a lot's size fit many times over.
pub const MAX_PIECES: usize = 8192;
/// Default request body limit, bytes.
pub const BODY_LIMIT: usize = 1 << 20;

#[derive(Clone, Debug)]
pub struct ServerConfig {
    pub body_limit: usize,
    /// Origins allowed by CORS; none: same-origin only.
    pub cors_origins: Vec<String>,
    /// Agents that may be in inference at once.
    pub inference_agents: u32,
    pub queue_wait: Duration,
    pub timeout: Duration,
    pub static_dir: PathBuf,
    /// A connection whose request headers take longer than this to arrive (the first request's or,
    /// kept alive, the next one's) is closed.
    pub header_timeout: Duration,
    /// A request whose body takes longer than this to arrive is answered 408.
    pub body_timeout: Duration,
    /// Connections served at once; more wait in the listen backlog.
    pub max_connections: usize,
    /// After SIGINT / SIGTERM, requests in flight get this long before the server exits anyway.
    pub shutdown_grace: Duration,
    /// Stream sessions open at once, and how long one may stay silent before it is closed.
    pub max_streams: usize,
    pub stream_idle: Duration,
}

impl Default for ServerConfig {
    fn default() -> ServerConfig {
        ServerConfig {
            body_limit: BODY_LIMIT,
            cors_origins: Vec::new(),
            inference_agents: 256,
            queue_wait: Duration::from_millis(250),
            timeout: Duration::from_secs(10),
            static_dir: PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/static")),
            header_timeout: Duration::from_secs(10),
            body_timeout: Duration::from_secs(30),
            max_connections: 1024,
            shutdown_grace: Duration::from_secs(10),
            max_streams: 16,
            stream_idle: Duration::from_secs(30),
        }
    }
}

/// A model a server predicts with.
pub struct ServedModel {
    pub name: String,
    pub model: ParkDiffusion,
    pub checkpoint: Checkpoint,
    pub parameters: usize,
    /// The first 16 hex digits of the SHA-1 of its weights file.
    pub checkpoint_hash: String,
    /// The directory's `report.json`, if it has one.
    pub report: Option<serde_json::Value>,
}

/// A dataset a server browses, and the model that serves it.
pub struct Dataset {
    pub name: String,
    /// The format it was read from (`dlp`, `ind`, `table`).
    pub format: String,
    /// The name of the served model that predicts its scenes.
    pub model: String,
    pub set: Arc<SampleSet>,
    pub hash: String,
    /// Where its recordings are read from (stream replays read them).
    pub source: crate::data::Source,
}

/// What a ready server holds: the models (the first is the default) and the datasets.
pub struct Loaded {
    pub models: Vec<Arc<ServedModel>>,
    pub datasets: Vec<Arc<Dataset>>,
}

struct Inner {
    config: ServerConfig,
    loaded: OnceLock<Loaded>,
    worker: worker::Worker,
    telemetry: telemetry::Telemetry,
    jobs: evaluations::Jobs,
    streams: stream::Streams,
}

#[derive(Clone)]
pub struct AppState(Arc<Inner>);

impl AppState {
    /// A server that is alive but not ready until [`AppState::set_loaded`].
    pub fn new(config: ServerConfig) -> AppState {
        let worker = worker::Worker::new(config.inference_agents, config.queue_wait, config.timeout);
        AppState(Arc::new(Inner {
            config,
            loaded: OnceLock::new(),
            worker,
            telemetry: Default::default(),
            jobs: Default::default(),
            streams: Default::default(),
        }))
    }

    /// Makes the server ready; a second call is ignored.
    pub fn set_loaded(&self, loaded: Loaded) {
        let _ = self.0.loaded.set(loaded);
    }

    pub fn loaded(&self) -> ApiResult<&Loaded> {
        self.0.loaded.get().ok_or_else(|| ApiError::new(ErrorKind::NotReady, "the model and data are still loading"))
    }

    /// A served model by name; `None` for the default (the first).
    pub fn model(&self, name: Option<&str>) -> ApiResult<Arc<ServedModel>> {
        let models = &self.loaded()?.models;
        let found = match name {
            None => models.first(),
            Some(n) => models.iter().find(|m| m.name == n),
        };
        found.cloned().ok_or_else(|| {
            let known: Vec<&str> = models.iter().map(|m| m.name.as_str()).collect();
            ApiError::not_found(format!("model `{}` (served: {})", name.unwrap_or("-"), known.join(", ")))
        })
    }

    pub fn dataset(&self, name: &str) -> ApiResult<Arc<Dataset>> {
        let loaded = self.loaded()?;
        loaded.datasets.iter().find(|d| d.name == name).cloned().ok_or_else(|| {
            let known: Vec<&str> = loaded.datasets.iter().map(|d| d.name.as_str()).collect();
            ApiError::not_found(format!("dataset `{name}` (known: {})", known.join(", ")))
        })
    }

    pub fn worker(&self) -> &worker::Worker {
        &self.0.worker
    }

    pub fn telemetry(&self) -> &telemetry::Telemetry {
        &self.0.telemetry
    }

    fn jobs(&self) -> &evaluations::Jobs {
        &self.0.jobs
    }

    pub fn streams(&self) -> &stream::Streams {
        &self.0.streams
    }

    pub fn config(&self) -> &ServerConfig {
        &self.0.config
    }
}

#[derive(OpenApi)]
#[openapi(
    info(
        title = "ParkDiffusion API",
        description = "Multi-agent, multi-modal trajectory prediction for parking lots (ParkDiffusion). \
Errors share one shape, `{kind, message, request_id}`; the status of each kind: malformed_json 400, invalid_field 422, too_large 422, \
payload_too_large 413, incomplete_body 408, not_found 404, upgrade_required 426, not_ready 503, busy 429 (with Retry-After), timeout 504, internal 500. \
Limits of a posted scene: 64 agents, T_p states per agent, 256 polylines of at most 512 points; request bodies \
up to 1 MiB by default (`serve --body-limit`). Coordinates are metres, angles radians, times seconds."
    ),
    components(schemas(error::ApiError, error::ErrorKind, dto::ClassName, stream::messages::ClientMessage, stream::messages::ServerMessage)),
    tags((name = "health"), (name = "models"), (name = "datasets"), (name = "predict"), (name = "evaluations"))
)]
struct ApiDoc;

/// The API routes and their OpenAPI document, from the same annotations.
fn api() -> (Router<AppState>, utoipa::openapi::OpenApi) {
    OpenApiRouter::with_openapi(ApiDoc::openapi())
        .nest(
            "/api/v1",
            OpenApiRouter::new()
                .merge(health::routes())
                .merge(info::routes())
                .merge(models::routes())
                .merge(datasets::routes())
                .merge(predict::routes())
                .merge(batch::routes())
                .merge(stream::routes())
                .merge(evaluations::routes()),
        )
        .split_for_parts()
}

/// The OpenAPI document that `openapi/openapi.json` holds.
pub fn openapi() -> utoipa::openapi::OpenApi {
    api().1
}

/// The whole server: the API, `/metrics`, Swagger UI at `/docs` and the demo page.
pub fn app(state: AppState) -> Router {
    let (api, spec) = api();
    let config = &state.0.config;
    let origins: Vec<HeaderValue> = config.cors_origins.iter().filter_map(|o| o.parse().ok()).collect();
    let cors = CorsLayer::new()
        .allow_origin(origins)
        .allow_methods([axum::http::Method::GET, axum::http::Method::POST])
        .allow_headers([axum::http::header::CONTENT_TYPE]);
    api.route("/metrics", axum::routing::get(metrics))
        .merge(SwaggerUi::new("/docs").url("/api/v1/openapi.json", spec))
        .fallback_service(ServeDir::new(&config.static_dir))
        .layer(axum::middleware::from_fn(request_id::scope))
        .layer(axum::middleware::from_fn_with_state(state.clone(), telemetry::track))
        .layer(DefaultBodyLimit::max(config.body_limit))
        .layer(tower_http::timeout::RequestBodyTimeoutLayer::new(config.body_timeout))
        .layer(cors)
        .layer(tower_http::compression::CompressionLayer::new())
        // 5xx answers are expected while loading (503) or saturated (504); internal errors are
        // logged with their detail where they happen, so the trace only warns.
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(|r: &axum::http::Request<_>| {
                    let id = r.headers().get(request_id::HEADER).and_then(|v| v.to_str().ok()).unwrap_or("-");
                    tracing::info_span!("request", id = %id, method = %r.method(), uri = %r.uri())
                })
                .on_failure(DefaultOnFailure::new().level(tracing::Level::WARN)),
        )
        .layer(tower_http::request_id::PropagateRequestIdLayer::x_request_id())
        .layer(tower_http::request_id::SetRequestIdLayer::x_request_id(request_id::Counter::default()))
        .layer(axum::middleware::from_fn(request_id::screen))
        .with_state(state)
}

async fn metrics(axum::extract::State(state): axum::extract::State<AppState>) -> impl axum::response::IntoResponse {
    use std::fmt::Write;
    use std::sync::atomic::Ordering::Relaxed;
    let mut out = state.telemetry().render();
    let streams = state.streams();
    let gauges = [
        (
            "parkdiffusion_inference_agents_in_use",
            "gauge",
            "Agents in inference now, of the compute budget.",
            state.worker().in_use() as u64,
        ),
        ("parkdiffusion_stream_sessions", "gauge", "Stream sessions open.", streams.open() as u64),
        ("parkdiffusion_stream_frames_total", "counter", "Frames received by stream sessions.", streams.frames.load(Relaxed)),
        (
            "parkdiffusion_stream_predicted_total",
            "counter",
            "Stream frames answered with a prediction.",
            streams.predicted.load(Relaxed),
        ),
        (
            "parkdiffusion_stream_dropped_total",
            "counter",
            "Stream frames not predicted: a newer one came first.",
            streams.dropped.load(Relaxed),
        ),
    ];
    for (name, kind, help, value) in gauges {
        let _ = writeln!(out, "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}");
    }
    let _ = writeln!(
        out,
        "# HELP parkdiffusion_build_info The build.\n# TYPE parkdiffusion_build_info gauge\n\
         parkdiffusion_build_info{{version=\"{}\",commit=\"{}\",profile=\"{}\"}} 1",
        info::VERSION,
        info::GIT_COMMIT,
        info::PROFILE
    );
    ([(axum::http::header::CONTENT_TYPE, "text/plain; version=0.0.4")], out)
}

/// Serves `app(state)` on `listener` until SIGINT or SIGTERM (or `stop`), then lets the requests
/// in flight finish for at most the shutdown grace. Connections are capped, and one that does not
/// send its headers within the header timeout is closed (hyper's HTTP/1 server does both ends of
/// that; the body timeout is a tower-http layer of [`app`]).
pub async fn serve(state: AppState, listener: tokio::net::TcpListener) -> std::io::Result<()> {
    serve_until(state, listener, shutdown()).await
}

/// [`serve`], stopping when `stop` completes.
pub async fn serve_until(
    state: AppState,
    listener: tokio::net::TcpListener,
    stop: impl std::future::Future<Output = ()>,
) -> std::io::Result<()> {
    use hyper_util::rt::{TokioIo, TokioTimer};
    let config = state.0.config.clone();
    let service = hyper_util::service::TowerToHyperService::new(app(state));
    let slots = Arc::new(tokio::sync::Semaphore::new(config.max_connections.max(1)));
    // hyper-util's graceful watcher does not take connections that may be upgraded (the stream's
    // WebSockets), so each connection watches the stop signal itself; the slots tell when all
    // have finished.
    let (stopping, stop_signal) = tokio::sync::watch::channel(false);
    let mut stop = std::pin::pin!(stop);
    loop {
        let permit = tokio::select! {
            p = slots.clone().acquire_owned() => p.map_err(std::io::Error::other)?,
            _ = &mut stop => break,
        };
        let stream = tokio::select! {
            accepted = listener.accept() => match accepted {
                Ok((stream, _)) => stream,
                // A failed accept (out of descriptors, a reset) ends that connection, not the server.
                Err(e) => {
                    tracing::warn!("accepting a connection: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = &mut stop => break,
        };
        let connection = hyper::server::conn::http1::Builder::new()
            .timer(TokioTimer::new())
            .header_read_timeout(config.header_timeout)
            .serve_connection(TokioIo::new(stream), service.clone())
            .with_upgrades();
        let mut stop_signal = stop_signal.clone();
        tokio::spawn(async move {
            let mut connection = std::pin::pin!(connection);
            let finished = tokio::select! {
                finished = connection.as_mut() => finished,
                _ = async { stop_signal.wait_for(|stopping| *stopping).await.is_ok() } => {
                    connection.as_mut().graceful_shutdown();
                    connection.await
                }
            };
            if let Err(e) = finished {
                tracing::debug!("connection: {e}");
            }
            drop(permit);
        });
    }
    tracing::info!("shutting down: finishing the requests in flight");
    let _ = stopping.send(true);
    let all = u32::try_from(config.max_connections.max(1)).unwrap_or(u32::MAX);
    if tokio::time::timeout(config.shutdown_grace, slots.acquire_many(all)).await.is_err() {
        tracing::warn!("requests still in flight after {:?}; exiting anyway", config.shutdown_grace);
    }
    Ok(())
}

async fn shutdown() {
    let interrupt = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! { _ = interrupt => {}, _ = terminate => {} }
}
