//! The live stream over a real socket with a WebSocket client: predictions in order with the
//! frames' ids, agents waiting for history, stale frames dropped and counted, refused messages
//! that leave the session open, the session cap, the idle timeout and replays.

use crate::common::served::loaded;
use futures_util::{SinkExt, StreamExt};
use parkdiffusion::api::{AppState, Loaded, ServerConfig, serve_until};
use serde_json::{Value, json};
use std::time::Duration;
use tokio_tungstenite::tungstenite::Message;

type Socket = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// A server on a free port; it stops when the returned sender is dropped.
async fn server(config: ServerConfig) -> (String, tokio::sync::oneshot::Sender<()>) {
    let state = AppState::new(config);
    let (m, d) = loaded();
    state.set_loaded(Loaded { models: vec![m.clone()], datasets: vec![d.clone()] });
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("ws://{}/api/v1/stream", listener.local_addr().unwrap());
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(serve_until(state, listener, async move {
        let _ = stopped.await;
    }));
    (url, stop)
}

async fn connect(url: &str) -> Socket {
    tokio_tungstenite::connect_async(url).await.unwrap().0
}

async fn send(ws: &mut Socket, v: Value) {
    ws.send(Message::Text(v.to_string().into())).await.unwrap();
}

/// The next server message, as JSON.
async fn next(ws: &mut Socket) -> Value {
    loop {
        let m = tokio::time::timeout(Duration::from_secs(20), ws.next()).await.expect("an answer in time").unwrap().unwrap();
        if let Message::Text(t) = m {
            return serde_json::from_str(&t).unwrap();
        }
    }
}

/// At time `t`: a car driving along +x at 2 m/s, a pedestrian 6 m beside it who appears at 3 s,
/// an Undefined agent, and a lone pedestrian 200 m away.
fn frame(id: u64, t: f64) -> Value {
    let mut agents = vec![
        json!({"id": "car", "agent_type": "Car", "x": 2.0 * t, "y": 0.0}),
        json!({"id": "thing", "agent_type": "Undefined", "x": 2.0 * t, "y": 3.0}),
        json!({"id": "far", "agent_type": "Pedestrian", "x": 200.0, "y": 0.5 * t}),
    ];
    if t >= 3.0 {
        agents.push(json!({"id": "walker", "agent_type": "Pedestrian", "x": 2.0 * t + 1.0, "y": 6.0 - 0.8 * (t - 3.0)}));
    }
    json!({"type": "frame", "id": id, "time": t, "agents": agents})
}

fn ids(list: &Value) -> Vec<String> {
    let mut v: Vec<String> = list.as_array().unwrap().iter().map(|a| a["id"].as_str().unwrap().to_string()).collect();
    v.sort();
    v
}

#[tokio::test]
async fn frames_get_predictions_with_their_ids_and_agents_wait_for_history() {
    let (url, _stop) = server(ServerConfig::default()).await;
    let mut ws = connect(&url).await;
    send(&mut ws, json!({"type": "map", "polylines": [{"kind": "hard", "closed": true, "points": [[5.0, 3.0], [9.0, 3.0], [9.0, 5.0], [5.0, 5.0]]}]})).await;
    let (m, _) = loaded();
    for id in 0..50u64 {
        send(&mut ws, frame(id, id as f64 * 0.1)).await;
        let p = next(&mut ws).await;
        assert_eq!((p["type"].as_str(), p["frame"].as_u64()), (Some("prediction"), Some(id)), "{p}");
        assert_eq!(p["checkpoint"], json!(m.checkpoint_hash));
        let (predicted, waiting) = (ids(&p["agents"]), ids(&p["waiting"]));
        // A whole history (10 steps of 0.4 s) takes 3.6 s.
        if id < 36 {
            assert!(predicted.is_empty(), "frame {id}: {p}");
            continue;
        }
        // The walker, seen for less than the history, is predicted in the car's scene; the lone
        // pedestrian is a centre of its own; the Undefined agent is never predicted.
        assert_eq!(predicted, ["car", "far", "walker"], "frame {id}");
        assert_eq!(waiting, ["thing"], "frame {id}");
        assert!(p["waiting"][0]["reason"].as_str().unwrap().contains("Undefined"));
        for a in p["agents"].as_array().unwrap() {
            let modes = a["modes"].as_array().unwrap();
            assert_eq!(modes.len(), 3);
            let total: f64 = modes.iter().map(|m| m["probability"].as_f64().unwrap()).sum();
            assert!((total - 1.0).abs() < 1e-3);
            assert!(modes.iter().all(|m| m["points"].as_array().unwrap().len() == 10));
        }
        // Positions come back in the session's coordinates: the car's modes start near it.
        let car = p["agents"].as_array().unwrap().iter().find(|a| a["id"] == "car").unwrap();
        let first = &car["modes"][0]["points"][0];
        let x = 2.0 * (id as f64 * 0.1);
        assert!((first[0].as_f64().unwrap() - x).abs() < 5.0 && first[1].as_f64().unwrap().abs() < 5.0, "{first} vs {x}");
    }
}

#[tokio::test]
async fn a_burst_drops_stale_frames_counts_them_and_predicts_the_newest() {
    let (url, _stop) = server(ServerConfig::default()).await;
    // Many denoising steps make each prediction slow next to the burst.
    let mut ws = connect(&format!("{url}?steps=100")).await;
    let n = 80u64;
    for id in 0..n {
        send(&mut ws, frame(id, id as f64 * 0.1)).await;
    }
    let mut last = None;
    let mut predicted = 0;
    while last != Some(n - 1) {
        let p = next(&mut ws).await;
        assert_eq!(p["type"], "prediction", "{p}");
        let id = p["frame"].as_u64().unwrap();
        assert!(last.is_none_or(|l| id > l), "answers keep the frames' order");
        last = Some(id);
        predicted += 1;
        if id == n - 1 {
            let dropped = p["dropped_frames"].as_u64().unwrap();
            assert_eq!(predicted + dropped, n, "every frame is predicted or counted as dropped");
            assert!(dropped > 0, "a burst this long drops frames");
        }
    }
}

#[tokio::test]
async fn a_refused_message_leaves_the_session_open() {
    let (url, _stop) = server(ServerConfig::default()).await;
    let mut ws = connect(&url).await;
    ws.send(Message::Text("{not json".into())).await.unwrap();
    assert_eq!(next(&mut ws).await["error"]["kind"], "malformed_json");
    send(
        &mut ws,
        json!({"type": "frame", "id": 1, "time": 0.0, "agents": [{"id": "a", "agent_type": "Tank", "x": 0.0, "y": 0.0}]}),
    )
    .await;
    let e = next(&mut ws).await;
    assert_eq!((e["frame"].as_u64(), e["error"]["kind"].as_str()), (Some(1), Some("invalid_field")), "{e}");
    assert!(e["error"]["message"].as_str().unwrap().contains("agents[0].agent_type"));
    send(&mut ws, frame(2, 1.0)).await;
    assert_eq!(next(&mut ws).await["frame"], 2);
    // Time must move on.
    send(&mut ws, frame(3, 1.0)).await;
    let e = next(&mut ws).await;
    assert_eq!((e["frame"].as_u64(), e["error"]["kind"].as_str()), (Some(3), Some("invalid_field")), "{e}");
    send(
        &mut ws,
        json!({"type": "frame", "id": 4, "time": 1.1, "agents": [{"id": "distant", "agent_type": "Car", "x": 5000.0, "y": 0.0}]}),
    )
    .await;
    assert_eq!(next(&mut ws).await["error"]["kind"], "too_large");
    send(&mut ws, frame(5, 1.2)).await;
    assert_eq!(next(&mut ws).await["type"], "prediction");
}

#[tokio::test]
async fn sessions_are_capped_and_an_idle_one_is_closed() {
    let config = ServerConfig { max_streams: 1, stream_idle: Duration::from_millis(400), ..ServerConfig::default() };
    let (url, _stop) = server(config).await;
    let mut first = connect(&url).await;
    match tokio_tungstenite::connect_async(&url).await {
        Err(tokio_tungstenite::tungstenite::Error::Http(r)) => assert_eq!(r.status(), 429),
        other => panic!("a second session past the cap: {:?}", other.map(|_| ())),
    }
    // Silent past the idle timeout: closed by the server.
    let closed = tokio::time::timeout(Duration::from_secs(5), async {
        loop {
            match first.next().await {
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => break,
                Some(Ok(_)) => {}
            }
        }
    })
    .await;
    assert!(closed.is_ok(), "the idle session was closed");
    // Its seat is free again.
    let mut again = None;
    for _ in 0..50 {
        if let Ok((ws, _)) = tokio_tungstenite::connect_async(&url).await {
            again = Some(ws);
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    assert!(again.is_some());
}

#[tokio::test]
async fn a_replay_streams_a_recording_with_predictions_and_ends() {
    let (url, _stop) = server(ServerConfig::default()).await;
    let mut ws = connect(&url).await;
    send(&mut ws, json!({"type": "replay", "dataset": "sim", "recording": "DJI_0404"})).await;
    assert_eq!(next(&mut ws).await["error"]["kind"], "not_found");
    send(
        &mut ws,
        json!({"type": "replay", "dataset": "sim", "recording": "DJI_0001", "start": 2.0, "seconds": 6.0, "speed": 10.0}),
    )
    .await;
    let (mut predictions, mut with_modes) = (0u64, 0);
    let end = loop {
        let m = next(&mut ws).await;
        match m["type"].as_str().unwrap() {
            "prediction" => {
                predictions += 1;
                assert!(!m["observed"].as_array().unwrap().is_empty(), "a replay shows what it sent");
                with_modes += !m["agents"].as_array().unwrap().is_empty() as usize;
            }
            "end" => break m,
            _ => panic!("{m}"),
        }
    };
    let frames = end["frames"].as_u64().unwrap();
    assert!((60..=61).contains(&frames), "6 s at 10 frames a second: {frames}");
    assert_eq!(predictions + end["dropped_frames"].as_u64().unwrap(), frames);
    assert!(with_modes > 0, "agents with a whole history are predicted");
}
