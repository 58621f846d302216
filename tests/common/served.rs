//! One tiny trained model and a dataset of two simulated recordings (written as DLP files, so
//! that stream replays can read them), built once per test binary; a server state holding them and
//! requests to it through `app(state)`.

use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use parkdiffusion::api::catalog::served_model;
use parkdiffusion::api::{AppState, Dataset, Loaded, ServedModel, ServerConfig, app};
use parkdiffusion::data::Source;
use parkdiffusion::sample::{SampleConfig, Split, build_set};
use parkdiffusion::scene::Recording;
use parkdiffusion::sim::{SimConfig, simulate_recording};
use parkdiffusion::train::train;
use serde_json::Value;
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};
use tower::ServiceExt;

/// Where the tiny model was trained to.
pub fn model_dir() -> PathBuf {
    std::env::temp_dir().join(format!("pd-served-{}", std::process::id()))
}

/// The served dataset's recordings.
pub fn recordings() -> &'static [Recording] {
    static ONCE: OnceLock<Vec<Recording>> = OnceLock::new();
    ONCE.get_or_init(|| {
        let cfg = SimConfig { recordings: 2, minutes: 0.5, warmup_s: 90.0, ..SimConfig::default() };
        (0..2).map(|i| simulate_recording(&cfg, i).0).collect()
    })
}

pub fn loaded() -> &'static (Arc<ServedModel>, Arc<Dataset>) {
    static ONCE: OnceLock<(Arc<ServedModel>, Arc<Dataset>)> = OnceLock::new();
    ONCE.get_or_init(|| {
        let recs = recordings();
        let data = model_dir().join("dlp");
        for r in recs {
            parkdiffusion::formats::dlp::write_recording(&data, r).unwrap();
        }
        let names: Vec<String> = recs.iter().map(|r| r.name.clone()).collect();
        let set = build_set(recs, &SampleConfig::default(), Split::by_tenths(&names)).unwrap().0;
        let dir = model_dir().join("model");
        train(&set, "hash", &super::tiny_training(), &dir, false).unwrap();
        let mut served = served_model("tiny".into(), &dir).unwrap();
        served.report = Some(serde_json::json!({"table_1": {}}));
        let dataset = Dataset {
            name: "sim".into(),
            format: "dlp".into(),
            model: "tiny".into(),
            set: Arc::new(set),
            hash: "hash".into(),
            source: Source { data: Some(data), ..Source::default() },
        };
        (Arc::new(served), Arc::new(dataset))
    })
}

/// A server state, ready, serving [`loaded`].
pub fn ready_state(config: ServerConfig) -> AppState {
    let state = AppState::new(config);
    let (m, d) = loaded();
    state.set_loaded(Loaded { models: vec![m.clone()], datasets: vec![d.clone()] });
    state
}

pub async fn call(state: &AppState, method: &str, uri: &str, body: Option<&str>) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    let mut req = Request::builder().method(method).uri(uri);
    if body.is_some() {
        req = req.header(header::CONTENT_TYPE, "application/json");
    }
    let req = req.body(body.map_or(Body::empty(), |b| Body::from(b.to_string()))).unwrap();
    let res = app(state.clone()).oneshot(req).await.unwrap();
    let (status, headers) = (res.status(), res.headers().clone());
    (status, headers, res.into_body().collect().await.unwrap().to_bytes().to_vec())
}

pub async fn json_of(state: &AppState, method: &str, uri: &str, body: Option<&str>) -> (StatusCode, Value) {
    let (s, _, b) = call(state, method, uri, body).await;
    (s, serde_json::from_slice(&b).unwrap_or_else(|_| panic!("{uri}: not JSON: {}", String::from_utf8_lossy(&b))))
}
