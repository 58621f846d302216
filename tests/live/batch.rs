//! Batch prediction: one result or error per scene in order, one model batch per model and
//! settings, and the same modes as predicting each scene alone.

use crate::common::served::{json_of, ready_state};
use axum::http::StatusCode;
use parkdiffusion::api::ServerConfig;
use parkdiffusion::api::batch::MAX_BATCH;
use serde_json::{Value, json};

/// A car driving along +x from `x0` with a pedestrian beside it.
fn scene(x0: f64, modes: usize) -> Value {
    let car: Vec<Value> = (0..10).map(|k| json!({"x": x0 + k as f64, "y": 0.0})).collect();
    let walker: Vec<Value> = (0..4).map(|k| json!({"x": x0 + 8.0, "y": 4.0 - 0.5 * k as f64})).collect();
    json!({
        "agents": [{"id": "car", "agent_type": "Car", "history": car}, {"id": "walker", "agent_type": "Pedestrian", "history": walker}],
        "polylines": [{"kind": "hard", "closed": true, "points": [[x0 + 15.0, 3.0], [x0 + 19.8, 3.0], [x0 + 19.8, 5.0], [x0 + 15.0, 5.0]]}],
        "options": {"modes": modes}
    })
}

fn close(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(p), Value::Number(q)) => (p.as_f64().unwrap() - q.as_f64().unwrap()).abs() < 1e-3,
        (Value::Array(p), Value::Array(q)) => p.len() == q.len() && p.iter().zip(q).all(|(x, y)| close(x, y)),
        (Value::Object(p), Value::Object(q)) => p.len() == q.len() && p.iter().all(|(k, v)| close(v, &q[k])),
        _ => a == b,
    }
}

#[tokio::test]
async fn each_scene_gets_its_result_or_its_error_in_order() {
    let state = ready_state(ServerConfig::default());
    let mut bad = scene(0.0, 3);
    bad["agents"][1]["agent_type"] = json!("Tank");
    let body = json!({"scenes": [scene(0.0, 3), bad, scene(40.0, 3), scene(80.0, 2)]});
    let (s, v) = json_of(&state, "POST", "/api/v1/predict/batch", Some(&body.to_string())).await;
    assert_eq!(s, StatusCode::OK, "{v}");
    let results = v["results"].as_array().unwrap();
    let statuses: Vec<u64> = results.iter().map(|r| r["status"].as_u64().unwrap()).collect();
    assert_eq!(statuses, [200, 422, 200, 200]);
    assert_eq!(results[1]["error"]["kind"], "invalid_field");
    assert!(results[1]["error"]["message"].as_str().unwrap().starts_with("scenes[1]: agents[1].agent_type"), "{}", results[1]);
    // Scenes 0 and 2 share their settings, scene 3 asks for other K: two model batches.
    assert_eq!(v["batches"], 2);
    // Each prediction is the one the scene gets alone.
    for (i, x0, modes) in [(0, 0.0, 3), (2, 40.0, 3), (3, 80.0, 2)] {
        let (_, alone) = json_of(&state, "POST", "/api/v1/predict", Some(&scene(x0, modes).to_string())).await;
        let batched = &results[i]["prediction"];
        assert_eq!(batched["agents"][0]["modes"].as_array().unwrap().len(), modes);
        assert!(close(&batched["agents"], &alone["agents"]), "scene {i}: {batched} vs {alone}");
        assert_eq!(batched["checkpoint"], alone["checkpoint"]);
    }
}

#[tokio::test]
async fn a_batch_must_be_a_list_of_one_to_the_limit_of_scenes() {
    let state = ready_state(ServerConfig::default());
    let (s, v) = json_of(&state, "POST", "/api/v1/predict/batch", Some(r#"{"scenes": []}"#)).await;
    assert_eq!((s, v["kind"].as_str()), (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field")), "{v}");
    let many = json!({"scenes": vec![scene(0.0, 1); MAX_BATCH + 1]});
    let config = ServerConfig { body_limit: 1 << 24, ..ServerConfig::default() };
    let (s, v) = json_of(&ready_state(config), "POST", "/api/v1/predict/batch", Some(&many.to_string())).await;
    assert_eq!((s, v["kind"].as_str()), (StatusCode::UNPROCESSABLE_ENTITY, Some("too_large")), "{v}");
    let (s, v) = json_of(&state, "POST", "/api/v1/predict/batch", Some(r#"[1, 2]"#)).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{v}");
}
