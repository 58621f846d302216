//! The HTTP API through `app(state)` (no socket): every endpoint, every documented error, the
//! limits, the worker's bounds, the metrics and the OpenAPI drift check.

mod common;

use axum::http::{StatusCode, header};
use parkdiffusion::api::error::ErrorKind;
use parkdiffusion::api::worker::Worker;
use parkdiffusion::api::{AppState, Dataset, Loaded, ServerConfig};
use serde_json::{Value, json};
use std::sync::Arc;
use std::time::Duration;

use common::served::{call, json_of, loaded, model_dir, ready_state};

/// An error answer: its status and kind, and a message naming `needle`.
async fn expect_error(
    state: &AppState,
    method: &str,
    uri: &str,
    body: Option<&str>,
    status: StatusCode,
    kind: &str,
    needle: &str,
) {
    let (s, v) = json_of(state, method, uri, body).await;
    assert_eq!(s, status, "{uri}: {v}");
    assert_eq!(v["kind"], kind, "{uri}: {v}");
    let message = v["message"].as_str().unwrap();
    assert!(message.contains(needle), "{uri}: `{message}` does not name `{needle}`");
    assert!(!message.contains("panicked") && !message.contains("backtrace"), "{message}");
    // In the words of JSON, not of the Rust types behind it.
    for internal in ["struct ", "usize", "u64", "f64", "sequence", "PostedState", "PostedAgent"] {
        assert!(!message.contains(internal), "{uri}: `{message}` speaks of `{internal}`");
    }
}

#[tokio::test]
async fn health_and_readiness() {
    let state = AppState::new(ServerConfig::default());
    assert_eq!(json_of(&state, "GET", "/api/v1/health", None).await.0, StatusCode::OK);
    let (s, v) = json_of(&state, "GET", "/api/v1/ready", None).await;
    assert_eq!((s, v["ready"].clone()), (StatusCode::SERVICE_UNAVAILABLE, json!(false)));
    expect_error(&state, "GET", "/api/v1/datasets", None, StatusCode::SERVICE_UNAVAILABLE, "not_ready", "loading").await;
    let state = ready_state(ServerConfig::default());
    let (s, v) = json_of(&state, "GET", "/api/v1/ready", None).await;
    assert_eq!((s, v["models"].clone()), (StatusCode::OK, json!(["tiny"])));
}

#[tokio::test]
async fn models_and_reports() {
    let state = ready_state(ServerConfig::default());
    let (s, v) = json_of(&state, "GET", "/api/v1/models", None).await;
    assert_eq!(s, StatusCode::OK);
    assert!(v[0]["parameters"].as_u64().unwrap() > 1000);
    assert_eq!(v[0]["config"]["architecture"]["modes"], 3);
    assert_eq!(v[0]["provenance"]["data_hash"], "hash");
    assert_eq!(json_of(&state, "GET", "/api/v1/models/tiny/report", None).await.0, StatusCode::OK);
    expect_error(&state, "GET", "/api/v1/models/other/report", None, StatusCode::NOT_FOUND, "not_found", "other").await;
}

#[tokio::test]
async fn datasets_scenes_and_maps() {
    let state = ready_state(ServerConfig::default());
    let (_, d) = loaded();
    let (s, v) = json_of(&state, "GET", "/api/v1/datasets", None).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(v[0]["samples"].as_u64().unwrap() as usize, d.set.samples.len());
    let (_, page) = json_of(&state, "GET", "/api/v1/datasets/sim/scenes?limit=2&offset=1", None).await;
    assert_eq!(page["scenes"].as_array().unwrap().len(), 2);
    assert_eq!(page["scenes"][0]["id"], 1);
    assert_eq!(page["total"].as_u64().unwrap() as usize, d.set.samples.len());
    let (_, busy) = json_of(&state, "GET", "/api/v1/datasets/sim/scenes?min_agents=5&class=pedestrian&limit=500", None).await;
    for s in busy["scenes"].as_array().unwrap() {
        assert!(s["agents"].as_u64().unwrap() >= 5 && s["pedestrians"].as_u64().unwrap() >= 1);
    }
    assert!(busy["total"].as_u64().unwrap() < page["total"].as_u64().unwrap());
    let bad = StatusCode::UNPROCESSABLE_ENTITY;
    expect_error(&state, "GET", "/api/v1/datasets/sim/scenes?class=horse", None, bad, "invalid_field", "class").await;
    expect_error(&state, "GET", "/api/v1/datasets/sim/scenes?limit=0", None, bad, "invalid_field", "limit").await;
    expect_error(&state, "GET", "/api/v1/datasets/sim/scenes?limit=abc", None, bad, "invalid_field", "limit").await;
    expect_error(&state, "GET", "/api/v1/datasets/none/scenes", None, StatusCode::NOT_FOUND, "not_found", "none").await;
    expect_error(&state, "GET", "/api/v1/datasets/sim/scenes?recording=X", None, StatusCode::NOT_FOUND, "not_found", "X").await;

    let (s, world) = json_of(&state, "GET", "/api/v1/datasets/sim/scenes/3", None).await;
    assert_eq!(s, StatusCode::OK);
    let (_, ego) = json_of(&state, "GET", "/api/v1/datasets/sim/scenes/3?frame=ego", None).await;
    let now = |v: &Value| v["agents"][0]["history"].as_array().unwrap().last().unwrap().clone();
    assert!(now(&ego)["x"].as_f64().unwrap().abs() < 1e-4 && now(&ego)["heading"].as_f64().unwrap().abs() < 1e-4);
    assert!((now(&world)["x"].as_f64().unwrap() - world["ego"]["x"].as_f64().unwrap()).abs() < 1e-3);
    assert_eq!(world["agents"].as_array().unwrap().len(), d.set.samples[3].agents.len());
    assert_eq!(world["agents"][0]["future"].as_array().unwrap().len(), 10);
    let n = d.set.samples.len();
    expect_error(&state, "GET", &format!("/api/v1/datasets/sim/scenes/{n}"), None, StatusCode::NOT_FOUND, "not_found", "scene")
        .await;
    expect_error(&state, "GET", "/api/v1/datasets/sim/scenes/abc", None, bad, "invalid_field", "path").await;
    expect_error(&state, "GET", "/api/v1/datasets/sim/scenes/1?frame=moon", None, bad, "invalid_field", "frame").await;

    let rec = &d.set.recordings[0].name;
    let (s, map) = json_of(&state, "GET", &format!("/api/v1/datasets/sim/recordings/{rec}/map"), None).await;
    assert_eq!(s, StatusCode::OK);
    let hard = map["hard_polylines"].as_array().unwrap();
    assert!(hard.len() > 100);
    // Parked cars are closed outlines, kept closed end to end; lane lines are cut open.
    let closed = |lines: &[Value]| lines.iter().filter(|l| l["closed"] == true).count();
    assert!(closed(hard) > 50, "{} closed of {}", closed(hard), hard.len());
    assert_eq!(closed(map["soft_polylines"].as_array().unwrap()), 0);
    expect_error(&state, "GET", "/api/v1/datasets/sim/recordings/nope/map", None, StatusCode::NOT_FOUND, "not_found", "nope")
        .await;
}

fn check_modes(prediction: &Value, k: usize) {
    for a in prediction["agents"].as_array().unwrap() {
        let modes = a["modes"].as_array().unwrap();
        assert_eq!(modes.len(), k);
        let p: Vec<f64> = modes.iter().map(|m| m["probability"].as_f64().unwrap()).collect();
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-3 && p.windows(2).all(|w| w[0] >= w[1]), "{p:?}");
        for m in modes {
            assert_eq!(m["points"].as_array().unwrap().len(), 10);
        }
    }
}

#[tokio::test]
async fn predicting_a_stored_scene() {
    let state = ready_state(ServerConfig::default());
    let (s, v) = json_of(&state, "POST", "/api/v1/datasets/sim/scenes/2/predict", Some("{}")).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["agents"].as_array().unwrap().len(), loaded().1.set.samples[2].agents.len());
    check_modes(&v, 3);
    let (_, two) =
        json_of(&state, "POST", "/api/v1/datasets/sim/scenes/2/predict", Some(r#"{"modes": 2, "hide_polylines": 50}"#)).await;
    check_modes(&two, 2);
    // No denoising step at all leaves the initializer's proposal.
    let (s, proposal) = json_of(&state, "POST", "/api/v1/datasets/sim/scenes/2/predict", Some(r#"{"steps": 0}"#)).await;
    assert_eq!(s, StatusCode::OK, "{proposal}");
    check_modes(&proposal, 3);
    let (_, ego) = json_of(&state, "POST", "/api/v1/datasets/sim/scenes/2/predict", Some(r#"{"frame": "ego"}"#)).await;
    assert_eq!(ego["frame_of_reference"], "ego");

    let (bad, url) = (StatusCode::UNPROCESSABLE_ENTITY, "/api/v1/datasets/sim/scenes/2/predict");
    expect_error(&state, "POST", url, Some(r#"{"modes": 0}"#), bad, "invalid_field", "modes").await;
    expect_error(&state, "POST", url, Some(r#"{"modes": 4}"#), bad, "invalid_field", "modes").await;
    expect_error(&state, "POST", url, Some(r#"{"steps": 1000}"#), bad, "invalid_field", "steps").await;
    expect_error(&state, "POST", url, Some(r#"{"hide_polylines": 150}"#), bad, "invalid_field", "hide_polylines").await;
    expect_error(&state, "POST", url, Some(r#"{"colour": 1}"#), bad, "invalid_field", "colour").await;
    expect_error(&state, "POST", url, Some(r#"{"modes": "six"}"#), bad, "invalid_field", "modes").await;
    expect_error(&state, "POST", url, Some("{nope"), StatusCode::BAD_REQUEST, "malformed_json", "").await;
    expect_error(&state, "POST", url, None, StatusCode::BAD_REQUEST, "malformed_json", "Content-Type").await;
    let missing = "/api/v1/datasets/sim/scenes/999999/predict";
    expect_error(&state, "POST", missing, Some("{}"), StatusCode::NOT_FOUND, "not_found", "999999").await;
}

fn walker(x: f64, y: f64, n: usize) -> Value {
    json!({"agent_type": "Pedestrian", "history": (0..n).map(|k| json!({"x": x, "y": y + 0.5 * k as f64})).collect::<Vec<_>>()})
}

fn posted(dx: f64, dy: f64) -> Value {
    let ego: Vec<Value> = (0..10).map(|k| json!({"x": dx + k as f64, "y": dy})).collect();
    let mut far = walker(dx + 100.0, dy, 3);
    far["id"] = json!("far");
    json!({
        "agents": [{"id": "ego", "agent_type": "Car", "history": ego}, walker(dx + 12.0, dy + 3.0, 4), far,
                   {"id": "thing", "agent_type": "Undefined", "history": [{"x": dx + 5.0, "y": dy + 2.0}]}],
        "polylines": [{"kind": "hard", "closed": true, "points": [[dx + 15.0, dy + 5.0], [dx + 19.8, dy + 5.0], [dx + 19.8, dy + 7.0]]},
                      {"kind": "soft", "points": [[dx, dy - 3.0], [dx + 30.0, dy - 3.0]]}],
        "options": {"modes": 3}
    })
}

#[tokio::test]
async fn predicting_a_posted_scene() {
    let state = ready_state(ServerConfig::default());
    let (s, v) = json_of(&state, "POST", "/api/v1/predict", Some(&posted(0.0, 0.0).to_string())).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let ids: Vec<&str> = v["agents"].as_array().unwrap().iter().map(|a| a["id"].as_str().unwrap()).collect();
    assert_eq!(ids, ["ego", "1"]);
    let skipped: Vec<&str> = v["skipped"].as_array().unwrap().iter().map(|a| a["id"].as_str().unwrap()).collect();
    assert_eq!(skipped, ["far", "thing"]);
    check_modes(&v, 3);
    // The same scene moved: the predictions move with it (they are in the caller's frame).
    let (_, moved) = json_of(&state, "POST", "/api/v1/predict", Some(&posted(250.0, -40.0).to_string())).await;
    for (a, b) in v["agents"].as_array().unwrap().iter().zip(moved["agents"].as_array().unwrap()) {
        let (p, q) = (&a["modes"][0]["points"][9], &b["modes"][0]["points"][9]);
        assert!((q[0].as_f64().unwrap() - p[0].as_f64().unwrap() - 250.0).abs() < 1e-2, "{p} {q}");
        assert!((q[1].as_f64().unwrap() - p[1].as_f64().unwrap() + 40.0).abs() < 1e-2, "{p} {q}");
    }

    let (bad, url) = (StatusCode::UNPROCESSABLE_ENTITY, "/api/v1/predict");
    let with = |f: &dyn Fn(&mut Value)| {
        let mut v = posted(0.0, 0.0);
        f(&mut v);
        v.to_string()
    };
    let cases: Vec<(String, &str, &str)> = vec![
        (with(&|v| v["agents"] = json!([])), "invalid_field", "agents"),
        (with(&|v| v["agents"] = json!((0..65).map(|i| walker(i as f64, 0.0, 2)).collect::<Vec<_>>())), "too_large", "agents"),
        (with(&|v| v["agents"][1] = walker(1.0, 1.0, 11)), "too_large", "agents[1].history"),
        (with(&|v| v["agents"][1]["history"] = json!([])), "invalid_field", "agents[1].history"),
        (with(&|v| v["agents"][1]["agent_type"] = json!("Horse")), "invalid_field", "agents[1].agent_type"),
        (with(&|v| v["agents"][0]["history"][3]["x"] = json!(1e300)), "invalid_field", "agents[0].history[3].x"),
        (with(&|v| v["agents"][1]["size"] = json!([-1.0, 1.0])), "invalid_field", "agents[1].size[0]"),
        (with(&|v| v["ego"] = json!(1)), "invalid_field", "ego"),
        (with(&|v| v["ego"] = json!(9)), "invalid_field", "ego"),
        (with(&|v| v["polylines"][0]["points"] = json!([[1.0, 2.0]])), "invalid_field", "polylines[0].points"),
        (with(&|v| v["polylines"][0]["kind"] = json!("wall")), "invalid_field", "polylines[0].kind"),
        (with(&|v| v["options"]["modes"] = json!(7)), "invalid_field", "options.modes"),
        (with(&|v| v["agents"][0]["history"][0]["y"] = json!("north")), "invalid_field", "agents[0].history[0].y"),
        (with(&|v| v["ego"] = json!(3)), "invalid_field", "Undefined"),
        (with(&|v| v["agents"][1]["size"] = json!([1.0, 2.0, 3.0])), "invalid_field", "agents[1].size"),
        (with(&|v| v["agents"][1]["size"] = json!([1.0])), "invalid_field", "agents[1].size"),
        (with(&|v| v["agents"][1]["history"][0] = json!([1.0, 2.0])), "invalid_field", "agents[1].history[0]: 2 elements"),
        (with(&|v| v["ego"] = json!(-1)), "invalid_field", "ego: the number -1 is out of range"),
        (with(&|v| v["agents"] = json!("all")), "invalid_field", "expected an array"),
        (with(&|v| v["agents"][1]["history"][0]["x"] = json!(2000.0)), "too_large", "agents[1].history[0]"),
        // A map that would cut into too many pieces: 256 lines zigzagging 900 m each way.
        (
            with(&|v| {
                v["polylines"] = json!(
                    (0..256)
                        .map(|_| json!({"kind": "soft", "points": [[0.0, 0.0], [900.0, 0.0], [0.0, 1.0]]}))
                        .collect::<Vec<_>>()
                )
            }),
            "too_large",
            "pieces",
        ),
    ];
    for (body, kind, field) in cases {
        expect_error(&state, "POST", url, Some(&body), bad, kind, field).await;
    }
    // Ten segments of 20,000 km (a body of a few hundred bytes) are refused at once, before any
    // map is cut (it used to hold a core for seconds and grow the server by a gigabyte).
    let hostile = with(&|v| {
        v["polylines"] =
            json!((0..10).map(|i| json!({"kind": "hard", "points": [[-1.0e7, i as f64], [1.0e7, i as f64]]})).collect::<Vec<_>>())
    });
    let started = std::time::Instant::now();
    expect_error(&state, "POST", url, Some(&hostile), bad, "too_large", "polylines[0].points[0]").await;
    assert!(started.elapsed() < std::time::Duration::from_secs(1), "the hostile map took {:?}", started.elapsed());
    // JSON has no NaN or infinity; such numbers are not JSON.
    let nan = posted(0.0, 0.0).to_string().replacen("0.0", "NaN", 1);
    expect_error(&state, "POST", url, Some(&nan), StatusCode::BAD_REQUEST, "malformed_json", "").await;
    let inf = posted(0.0, 0.0).to_string().replacen("1.0", "1e999", 1);
    let (s, v) = json_of(&state, "POST", url, Some(&inf)).await;
    assert!(s.is_client_error() && v["kind"].is_string(), "{s} {v}");
}

#[tokio::test]
async fn no_input_makes_the_server_fail() {
    let state = ready_state(ServerConfig::default());
    let base = posted(0.0, 0.0).to_string();
    let mut rng = 0x9e37_79b9_7f4a_7c15u64;
    for i in 0..200 {
        // Cut, duplicate and substitute bytes of a valid body.
        let mut bytes = base.clone().into_bytes();
        for _ in 0..1 + i % 4 {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            let at = (rng as usize) % bytes.len();
            match rng % 3 {
                0 => bytes.truncate(at.max(1)),
                1 => bytes[at] = b"0123456789-.e,:[]{}\"x"[(rng >> 8) as usize % 21],
                _ => bytes.insert(at, b'9'),
            }
        }
        let body = String::from_utf8_lossy(&bytes).to_string();
        let (s, _, b) = call(&state, "POST", "/api/v1/predict", Some(&body)).await;
        assert!(s == StatusCode::OK || s.is_client_error(), "{s} for {body}");
        if s != StatusCode::OK {
            let v: Value = serde_json::from_slice(&b).unwrap();
            assert!(v["kind"].is_string() && v["message"].is_string());
        }
    }
}

#[tokio::test]
async fn the_body_limit_answers_413() {
    let state = ready_state(ServerConfig { body_limit: 2_000, ..Default::default() });
    let (s, v) = json_of(&state, "POST", "/api/v1/predict", Some(&posted(0.0, 0.0).to_string().repeat(4))).await;
    assert_eq!((s, v["kind"].clone()), (StatusCode::PAYLOAD_TOO_LARGE, json!("payload_too_large")));
}

#[tokio::test]
async fn the_worker_is_bounded_and_times_out() {
    let worker = Arc::new(Worker::new(4, Duration::from_millis(20), Duration::from_millis(300)));
    let slow = worker.clone();
    let hold = tokio::spawn(async move { slow.run(4, || std::thread::sleep(Duration::from_millis(200))).await.is_ok() });
    tokio::time::sleep(Duration::from_millis(50)).await;
    let busy = worker.run(1, || ()).await.err().expect("all agents are taken");
    assert_eq!(busy.kind, ErrorKind::Busy);
    let response = axum::response::IntoResponse::into_response(busy);
    assert_eq!(response.status(), StatusCode::TOO_MANY_REQUESTS);
    assert!(response.headers().contains_key(header::RETRY_AFTER));
    assert!(hold.await.unwrap());
    assert!(worker.run(2, || ()).await.is_ok(), "the agents are free again");
    let late = worker.run(1, || std::thread::sleep(Duration::from_millis(600))).await.err().expect("over the timeout");
    assert_eq!((late.kind, late.kind.status()), (ErrorKind::Timeout, StatusCode::GATEWAY_TIMEOUT));
}

/// Starts an evaluation job and polls it until it ends; the finished job.
async fn finished_job(state: &AppState, body: &str) -> Value {
    let (s, job) = json_of(state, "POST", "/api/v1/evaluations", Some(body)).await;
    assert_eq!((s, job["total"].clone()), (StatusCode::ACCEPTED, json!(12)));
    let id = job["id"].as_u64().unwrap();
    for _ in 0..200 {
        let (_, v) = json_of(state, "GET", &format!("/api/v1/evaluations/{id}"), None).await;
        if v["state"] != "running" {
            return v;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    panic!("job {id} did not finish");
}

#[tokio::test]
async fn evaluation_jobs_report_progress_and_results() {
    let state = ready_state(ServerConfig::default());
    let done = finished_job(&state, r#"{"dataset": "sim", "split": "all", "predictor": "model", "limit": 12}"#).await;
    assert_eq!(done["state"], "done", "{done}");
    assert_eq!(done["done"], 12);
    assert_eq!(done["result"]["data"]["samples"], 12);
    assert!(done["result"]["predictors"][0]["groups"]["all"]["min_fde"].as_f64().unwrap().is_finite());
    assert_eq!(done["result"]["predictors"][0]["repeated_agents"], 0);
    // Once per window start: agents near several egos are scored once.
    let once =
        finished_job(&state, r#"{"dataset": "sim", "split": "all", "predictor": "cv", "limit": 12, "protocol": "once"}"#).await;
    let p = &once["result"]["predictors"][0];
    let every = done["result"]["predictors"][0]["groups"]["all"]["agents"].as_u64().unwrap();
    assert_eq!(p["groups"]["all"]["agents"].as_u64().unwrap() + p["repeated_agents"].as_u64().unwrap(), every, "{once}");
    let bad = StatusCode::UNPROCESSABLE_ENTITY;
    let url = "/api/v1/evaluations";
    expect_error(&state, "POST", url, Some(r#"{"dataset": "sim", "predictor": "oracle"}"#), bad, "invalid_field", "predictor")
        .await;
    expect_error(
        &state,
        "POST",
        url,
        Some(r#"{"dataset": "sim", "predictor": "cv", "split": "x"}"#),
        bad,
        "invalid_field",
        "split",
    )
    .await;
    expect_error(&state, "POST", url, Some(r#"{"dataset": "x", "predictor": "cv"}"#), StatusCode::NOT_FOUND, "not_found", "x")
        .await;
    expect_error(&state, "GET", "/api/v1/evaluations/99", None, StatusCode::NOT_FOUND, "not_found", "99").await;

    // The list holds both jobs, without their reports; a finished job can be forgotten.
    let (s, list) = json_of(&state, "GET", url, None).await;
    assert_eq!(s, StatusCode::OK);
    let ids: Vec<u64> = list.as_array().unwrap().iter().map(|j| j["id"].as_u64().unwrap()).collect();
    assert_eq!(ids.len(), 2, "{list}");
    assert!(list[0]["result"].is_null() && list[0]["state"] == "done");
    let (s, gone) = json_of(&state, "DELETE", &format!("{url}/{}", ids[0]), None).await;
    assert_eq!((s, gone["state"].as_str()), (StatusCode::OK, Some("done")));
    expect_error(&state, "GET", &format!("{url}/{}", ids[0]), None, StatusCode::NOT_FOUND, "not_found", "").await;
}

#[tokio::test]
async fn evaluation_jobs_are_cancelled_and_evicted() {
    let state = ready_state(ServerConfig::default());
    let url = "/api/v1/evaluations";
    // A long job (every scene of the set with the model), cancelled at once.
    let (s, job) = json_of(&state, "POST", url, Some(r#"{"dataset": "sim", "split": "all", "predictor": "model"}"#)).await;
    assert_eq!(s, StatusCode::ACCEPTED);
    let id = job["id"].as_u64().unwrap();
    let (s, last) = json_of(&state, "DELETE", &format!("{url}/{id}"), None).await;
    assert_eq!((s, last["state"].as_str()), (StatusCode::OK, Some("cancelled")), "{last}");
    assert!(last["done"].as_u64().unwrap() < last["total"].as_u64().unwrap(), "{last}");
    // Deleted is gone, and the cancelled job leaves the single job thread to the next one soon.
    expect_error(&state, "GET", &format!("{url}/{id}"), None, StatusCode::NOT_FOUND, "not_found", "").await;
    // Many short jobs: only the newest finished ones are kept.
    for _ in 0..parkdiffusion::api::evaluations::MAX_FINISHED + 5 {
        let body = r#"{"dataset": "sim", "split": "all", "predictor": "cv", "limit": 1}"#;
        loop {
            let (s, _) = json_of(&state, "POST", url, Some(body)).await;
            if s == StatusCode::ACCEPTED {
                break;
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    let list = json_of(&state, "GET", url, None).await.1;
    assert!(
        list.as_array().unwrap().len() <= parkdiffusion::api::evaluations::MAX_FINISHED + 1,
        "{}",
        list.as_array().unwrap().len()
    );
    expect_error(&state, "DELETE", &format!("{url}/{id}"), None, StatusCode::NOT_FOUND, "not_found", "").await;
}

#[tokio::test]
async fn metrics_docs_and_the_page() {
    let state = ready_state(ServerConfig::default());
    json_of(&state, "GET", "/api/v1/health", None).await;
    json_of(&state, "POST", "/api/v1/datasets/sim/scenes/1/predict", Some("{}")).await;
    let (s, headers, body) = call(&state, "GET", "/metrics", None).await;
    let text = String::from_utf8(body).unwrap();
    assert_eq!(s, StatusCode::OK);
    assert!(headers[header::CONTENT_TYPE].to_str().unwrap().starts_with("text/plain"));
    assert!(text.contains(r#"parkdiffusion_requests_total{method="GET",route="/api/v1/health",status="2xx"} 1"#), "{text}");
    assert!(text.contains("parkdiffusion_inference_seconds_count 1"), "{text}");
    assert!(text.contains("parkdiffusion_agents_per_prediction_bucket"), "{text}");
    let (s, _, page) = call(&state, "GET", "/", None).await;
    assert!(s == StatusCode::OK && String::from_utf8_lossy(&page).contains("<canvas"));
    let (s, _, js) = call(&state, "GET", "/app.js", None).await;
    assert!(s == StatusCode::OK && String::from_utf8_lossy(&js).contains("selftest"));
    let (s, _, docs) = call(&state, "GET", "/docs/", None).await;
    assert!(s == StatusCode::OK && String::from_utf8_lossy(&docs).contains("swagger"), "{s}");
    let (s, spec) = json_of(&state, "GET", "/api/v1/openapi.json", None).await;
    assert!(s == StatusCode::OK && spec["paths"]["/api/v1/predict"].is_object());
}

/// The limits the schema states are the ones the code checks.
#[test]
fn the_schema_states_the_limits_the_code_checks() {
    use parkdiffusion::api::{MAX_AGENTS, MAX_POINTS, MAX_POLYLINES};
    let spec: Value = serde_json::from_str(&parkdiffusion::api::openapi().to_json().unwrap()).unwrap();
    let schemas = &spec["components"]["schemas"];
    let scene = &schemas["PostedScene"]["properties"];
    assert_eq!((scene["agents"]["minItems"].as_u64(), scene["agents"]["maxItems"].as_u64()), (Some(1), Some(MAX_AGENTS as u64)));
    assert_eq!(scene["polylines"]["maxItems"].as_u64(), Some(MAX_POLYLINES as u64));
    let points = &schemas["PostedPolyline"]["properties"]["points"];
    assert_eq!((points["minItems"].as_u64(), points["maxItems"].as_u64()), (Some(2), Some(MAX_POINTS as u64)));
    assert_eq!(schemas["PredictOptions"]["properties"]["modes"]["minimum"].as_f64(), Some(1.0));
    let list = &spec["paths"]["/api/v1/datasets/{dataset}/scenes"]["get"]["parameters"];
    let limit = list.as_array().unwrap().iter().find(|p| p["name"] == "limit").unwrap();
    assert_eq!(limit["schema"]["maximum"].as_f64(), Some(parkdiffusion::api::datasets::MAX_PAGE as f64));
}

#[test]
fn the_committed_openapi_document_matches_the_code() {
    let generated = parkdiffusion::api::openapi().to_pretty_json().unwrap() + "\n";
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/openapi/openapi.json");
    let committed = std::fs::read_to_string(path).unwrap_or_default();
    assert!(
        generated == committed,
        "openapi/openapi.json is out of date: run `cargo run --release -- openapi --out openapi/openapi.json`"
    );
    // Every error response names the shared error shape, and every response has a description.
    let spec: Value = serde_json::from_str(&generated).unwrap();
    for (path, item) in spec["paths"].as_object().unwrap() {
        for (method, op) in item.as_object().unwrap() {
            for (code, response) in op["responses"].as_object().unwrap() {
                assert!(response["description"].as_str().is_some_and(|d| !d.is_empty()), "{method} {path} {code}");
                if code.starts_with('4') || code.starts_with('5') {
                    let schema = &response["content"]["application/json"]["schema"];
                    let named = schema["$ref"].as_str().is_some_and(|r| r.ends_with("ApiError")) || path.ends_with("/ready");
                    assert!(named, "{method} {path} {code}: {schema}");
                }
            }
        }
    }
}

#[tokio::test]
async fn several_models_and_datasets_are_served_side_by_side() {
    let (m, d) = loaded();
    let other = Arc::new(parkdiffusion::api::catalog::served_model("other".into(), &model_dir().join("model")).unwrap());
    let second = Arc::new(Dataset {
        name: "sim2".into(),
        model: "other".into(),
        format: "ind".into(),
        set: d.set.clone(),
        hash: "h2".into(),
        source: d.source.clone(),
    });
    let state = AppState::new(ServerConfig::default());
    state.set_loaded(Loaded { models: vec![m.clone(), other], datasets: vec![d.clone(), second] });

    let (_, v) = json_of(&state, "GET", "/api/v1/ready", None).await;
    assert_eq!(v["models"], json!(["tiny", "other"]));
    let (_, v) = json_of(&state, "GET", "/api/v1/models", None).await;
    assert_eq!(v.as_array().unwrap().len(), 2);
    let (_, v) = json_of(&state, "GET", "/api/v1/datasets", None).await;
    assert_eq!((v[1]["model"].clone(), v[1]["format"].clone()), (json!("other"), json!("ind")));
    // A stored scene is predicted by its dataset's model; a posted one by the named model.
    for (uri, body, model) in [
        ("/api/v1/datasets/sim/scenes/0/predict", "{}".to_string(), "tiny"),
        ("/api/v1/datasets/sim2/scenes/0/predict", "{}".to_string(), "other"),
        ("/api/v1/predict", posted(0.0, 0.0).to_string(), "tiny"),
        (
            "/api/v1/predict",
            {
                let mut p = posted(0.0, 0.0);
                p["model"] = json!("other");
                p.to_string()
            },
            "other",
        ),
    ] {
        let (s, v) = json_of(&state, "POST", uri, Some(&body)).await;
        assert_eq!((s, v["model"].as_str().unwrap()), (StatusCode::OK, model), "{uri}");
    }
    let mut p = posted(0.0, 0.0);
    p["model"] = json!("nope");
    expect_error(&state, "POST", "/api/v1/predict", Some(&p.to_string()), StatusCode::NOT_FOUND, "not_found", "nope").await;
    expect_error(&state, "GET", "/api/v1/models/other/report", None, StatusCode::NOT_FOUND, "not_found", "report").await;
}

/// Serves `state` on a loopback port until the returned sender fires; the server's task.
async fn serving(state: AppState) -> (std::net::SocketAddr, tokio::sync::oneshot::Sender<()>, tokio::task::JoinHandle<()>) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        parkdiffusion::api::serve_until(state, listener, async {
            stopped.await.ok();
        })
        .await
        .unwrap();
    });
    (addr, stop, task)
}

/// Reads until the server closes the connection (or 5 s pass); what it sent, and how long it took.
async fn until_closed(stream: &mut tokio::net::TcpStream) -> (String, Duration) {
    use tokio::io::AsyncReadExt;
    let started = std::time::Instant::now();
    let mut got = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(5), stream.read_to_end(&mut got)).await;
    (String::from_utf8_lossy(&got).to_string(), started.elapsed())
}

#[tokio::test]
async fn half_sent_requests_are_closed_and_shutdown_has_a_deadline() {
    use tokio::io::AsyncWriteExt;
    let config = ServerConfig {
        header_timeout: Duration::from_millis(300),
        body_timeout: Duration::from_millis(300),
        shutdown_grace: Duration::from_millis(500),
        ..Default::default()
    };
    let (addr, stop, task) = serving(ready_state(config)).await;
    // Headers that never end: the connection is closed after the header timeout.
    let mut slow = tokio::net::TcpStream::connect(addr).await.unwrap();
    slow.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n").await.unwrap();
    let (_, took) = until_closed(&mut slow).await;
    assert!(took < Duration::from_secs(3), "a half-sent header was held {took:?}");
    // A body shorter than its Content-Length: answered 408 after the body timeout.
    let mut short = tokio::net::TcpStream::connect(addr).await.unwrap();
    let head = "POST /api/v1/predict HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{";
    short.write_all(head.as_bytes()).await.unwrap();
    let (answer, took) = until_closed(&mut short).await;
    assert!(answer.starts_with("HTTP/1.1 408") || answer.is_empty(), "{answer}");
    assert!(took < Duration::from_secs(3), "a short body was held {took:?}");
    // Health answers beside a hundred idle connections.
    let mut idle = Vec::new();
    for _ in 0..100 {
        idle.push(tokio::net::TcpStream::connect(addr).await.unwrap());
    }
    let mut probe = tokio::net::TcpStream::connect(addr).await.unwrap();
    probe.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").await.unwrap();
    let (answer, _) = until_closed(&mut probe).await;
    assert!(answer.starts_with("HTTP/1.1 200"), "{answer}");
    // Stopping with a client that keeps its connection open: the server exits within the grace.
    let mut held = tokio::net::TcpStream::connect(addr).await.unwrap();
    held.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n\r\n").await.unwrap();
    tokio::time::sleep(Duration::from_millis(50)).await;
    let started = std::time::Instant::now();
    stop.send(()).unwrap();
    tokio::time::timeout(Duration::from_secs(3), task).await.expect("the server exits").unwrap();
    assert!(started.elapsed() < Duration::from_secs(2), "shutdown took {:?}", started.elapsed());
    drop((idle, held));
}

/// A stored scene posted back in world coordinates — its agents' states as the recording holds
/// them, the map's polylines near the ego with their outlines closed — gets the modes that
/// predicting it by id gives: the posted path and the stored one make the same model input.
#[tokio::test]
async fn a_stored_scene_posted_back_predicts_the_same() {
    use parkdiffusion::scene::geometry::point_polyline_distance;
    use parkdiffusion::scene::{Constraint, Track};
    let state = ready_state(ServerConfig::default());
    let (_, dataset) = loaded();
    let cfg = &dataset.set.config;
    // A scene with several agents, each seen without a gap since it appeared.
    let contiguous = |t: &Track, frames: &[usize]| {
        let seen: Vec<bool> = frames.iter().map(|&f| t.state_at(f).is_some()).collect();
        seen.iter().skip_while(|s| !**s).all(|s| *s)
    };
    let recordings = common::served::recordings();
    let (id, sample) = dataset
        .set
        .samples
        .iter()
        .enumerate()
        .filter(|(_, s)| s.agents.len() >= 4)
        .find(|(_, s)| {
            let rec = &recordings[s.recording as usize];
            let step = parkdiffusion::sample::frame_step(rec, cfg.dt).unwrap();
            let frames: Vec<usize> = (0..cfg.history).map(|k| s.frame as usize - (cfg.history - 1 - k) * step).collect();
            s.agents.iter().all(|a| contiguous(&rec.tracks[a.track as usize], &frames))
        })
        .expect("a scene of four agents or more");
    let rec = &recordings[sample.recording as usize];
    assert_eq!(rec.name, dataset.set.recordings[sample.recording as usize].name);
    let step = parkdiffusion::sample::frame_step(rec, cfg.dt).unwrap();
    let t0 = sample.frame as usize;

    let agents: Vec<Value> = sample
        .agents
        .iter()
        .map(|a| {
            let track = &rec.tracks[a.track as usize];
            let history: Vec<Value> = (0..cfg.history)
                .map(|k| t0 - (cfg.history - 1 - k) * step)
                .filter_map(|f| track.state_at(f).map(|s| (f, s)))
                .map(|(f, s)| {
                    // Where the state a step before is recorded, the stored input takes the change
                    // of velocity from it: posted as this state's acceleration, in its own axes.
                    let accel = match f.checked_sub(step).and_then(|g| track.state_at(g)) {
                        Some(p) => {
                            let v = |h: f64, speed: f64| [speed * h.cos(), speed * h.sin()];
                            let (now, before) = (v(s.heading, s.speed), v(p.heading, p.speed));
                            let world = [(now[0] - before[0]) / cfg.dt, (now[1] - before[1]) / cfg.dt];
                            let (sn, cs) = s.heading.sin_cos();
                            [-world[0] * sn + world[1] * cs, world[0] * cs + world[1] * sn]
                        }
                        None => s.accel,
                    };
                    json!({"x": s.x, "y": s.y, "heading": s.heading, "speed": s.speed, "acceleration": accel})
                })
                .collect();
            json!({"id": a.track.to_string(), "agent_type": track.agent_type.name(), "size": track.size, "history": history})
        })
        .collect();
    let ego = rec.tracks[sample.agents[0].track as usize].state_at(t0).unwrap();
    let polylines: Vec<Value> = rec
        .map
        .polylines
        .iter()
        .filter(|p| point_polyline_distance([ego.x, ego.y], &p.points, p.closed) <= cfg.radius + 1.0)
        .map(|p| {
            let kind = if p.constraint == Constraint::Hard { "hard" } else { "soft" };
            json!({"kind": kind, "closed": p.closed, "points": p.points})
        })
        .collect();
    assert!(polylines.iter().any(|p| p["closed"] == true), "the scene holds an outline");
    let k = 3;
    let posted = json!({"agents": agents, "ego": 0, "polylines": polylines, "options": {"modes": k}});
    let (s, by_post) = json_of(&state, "POST", "/api/v1/predict", Some(&posted.to_string())).await;
    assert_eq!(s, StatusCode::OK, "{by_post}");
    let url = format!("/api/v1/datasets/sim/scenes/{id}/predict");
    let (s, by_id) = json_of(&state, "POST", &url, Some(&json!({"modes": k}).to_string())).await;
    assert_eq!(s, StatusCode::OK, "{by_id}");

    let (stored, again) = (by_id["agents"].as_array().unwrap(), by_post["agents"].as_array().unwrap());
    assert_eq!(stored.len(), sample.agents.len());
    assert_eq!(again.len(), stored.len(), "{}", by_post["skipped"]);
    let mut largest = 0.0f64;
    for (a, b) in stored.iter().zip(again) {
        assert_eq!(a["id"], b["id"]);
        for (ma, mb) in a["modes"].as_array().unwrap().iter().zip(b["modes"].as_array().unwrap()) {
            let pa = ma["probability"].as_f64().unwrap();
            assert!((pa - mb["probability"].as_f64().unwrap()).abs() < 1e-4, "{a} {b}");
            for (p, q) in ma["points"].as_array().unwrap().iter().zip(mb["points"].as_array().unwrap()) {
                for c in 0..2 {
                    largest = largest.max((p[c].as_f64().unwrap() - q[c].as_f64().unwrap()).abs());
                }
            }
        }
    }
    assert!(largest < 1e-3, "the posted scene's modes are {largest} m from the stored scene's");
}
