//! What a toolchain builds on: the server's identity (`/info`), request ids in headers and error
//! bodies, gzip for JSON, and the service metrics.

use crate::common::served::{loaded, ready_state};
use axum::body::Body;
use axum::http::{Request, StatusCode, header};
use http_body_util::BodyExt;
use parkdiffusion::api::{ServerConfig, app};
use serde_json::Value;
use tower::ServiceExt;

async fn get(uri: &str, headers: &[(&str, &str)]) -> (StatusCode, axum::http::HeaderMap, Vec<u8>) {
    let mut req = Request::builder().uri(uri);
    for (k, v) in headers {
        req = req.header(*k, *v);
    }
    let res = app(ready_state(ServerConfig::default())).oneshot(req.body(Body::empty()).unwrap()).await.unwrap();
    let (status, headers) = (res.status(), res.headers().clone());
    (status, headers, res.into_body().collect().await.unwrap().to_bytes().to_vec())
}

#[tokio::test]
async fn info_names_the_build_the_limits_and_the_models() {
    let (s, _, body) = get("/api/v1/info", &[]).await;
    assert_eq!(s, StatusCode::OK);
    let v: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!(v["version"], env!("CARGO_PKG_VERSION"));
    assert!(!v["git_commit"].as_str().unwrap().is_empty());
    assert!(["debug", "release"].contains(&v["profile"].as_str().unwrap()));
    assert_eq!(v["limits"]["agents_per_scene"], parkdiffusion::api::MAX_AGENTS);
    assert_eq!(v["limits"]["scenes_per_batch"], parkdiffusion::api::batch::MAX_BATCH);
    let (m, _) = loaded();
    assert_eq!(v["models"][0]["checkpoint"], m.checkpoint_hash.as_str());
    assert_eq!(m.checkpoint_hash.len(), 16);
    assert_eq!(v["models"][0]["inference_steps"], m.model.config.architecture.inference_steps);
    assert_eq!(v["ready"], true);
}

#[tokio::test]
async fn request_ids_are_kept_or_made_and_named_in_error_bodies() {
    let id = |h: &axum::http::HeaderMap| h.get("x-request-id").map(|v| v.to_str().unwrap().to_string());
    let (s, h, body) = get("/api/v1/datasets/nope/scenes", &[("x-request-id", "trace-42")]).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    let v: Value = serde_json::from_slice(&body).unwrap();
    assert_eq!((id(&h).as_deref(), v["request_id"].as_str()), (Some("trace-42"), Some("trace-42")));
    // None given, or one we do not keep: one is made, the same in the header and the body.
    for given in [None, Some("x".repeat(300))] {
        let headers: Vec<(&str, &str)> = given.iter().map(|g| ("x-request-id", g.as_str())).collect();
        let (_, h, body) = get("/api/v1/datasets/nope/scenes", &headers).await;
        let v: Value = serde_json::from_slice(&body).unwrap();
        let made = id(&h).expect("an id is made");
        assert_eq!(v["request_id"].as_str(), Some(made.as_str()));
        assert!(made.len() < 40, "{made}");
    }
    let (_, h1, _) = get("/api/v1/health", &[]).await;
    let (_, h2, _) = get("/api/v1/health", &[]).await;
    assert_ne!(id(&h1), id(&h2));
}

#[tokio::test]
async fn json_is_compressed_when_the_client_takes_gzip() {
    let uri = "/api/v1/datasets/sim/recordings/DJI_0001/map";
    let (s, plain_headers, plain) = get(uri, &[]).await;
    assert_eq!(s, StatusCode::OK, "{}", String::from_utf8_lossy(&plain));
    assert!(plain_headers.get(header::CONTENT_ENCODING).is_none());
    let (_, h, zipped) = get(uri, &[("accept-encoding", "gzip")]).await;
    assert_eq!(h.get(header::CONTENT_ENCODING).unwrap(), "gzip");
    assert!(zipped.len() * 3 < plain.len(), "{} vs {} bytes", zipped.len(), plain.len());
    assert_eq!(&zipped[..2], &[0x1f, 0x8b], "a gzip stream");
}

#[tokio::test]
async fn metrics_show_the_service_gauges_and_the_build() {
    let (_, _, body) = get("/metrics", &[]).await;
    let text = String::from_utf8(body).unwrap();
    for name in [
        "parkdiffusion_requests_in_flight 1",
        "parkdiffusion_inference_agents_in_use 0",
        "parkdiffusion_stream_sessions 0",
        "parkdiffusion_stream_dropped_total 0",
        "parkdiffusion_queue_seconds_count",
    ] {
        assert!(text.contains(name), "{name} missing");
    }
    assert!(text.contains(&format!("parkdiffusion_build_info{{version=\"{}\"", env!("CARGO_PKG_VERSION"))));
}
