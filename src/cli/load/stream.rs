//! The load test's stream side: sessions that each push a frame of `agents` moving agents every
//! 100 ms on schedule (whatever the answers), with the latency of every answered frame from when
//! it was sent, and the frames the server dropped.

use super::http::Measured;
use futures_util::{SinkExt, StreamExt};
use parkdiffusion::api::stream::messages::{ClientMessage, StreamAgent, StreamFrame};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

pub const FRAME_S: f64 = 0.1;

/// What the sessions of one level did.
pub struct Sessions {
    pub measured: Measured,
    pub sent: u64,
    pub answered: u64,
    pub dropped: u64,
}

/// Agent `i` of `n` at time `t`: cars driving up and down three aisles 7 m apart, pedestrians
/// walking diagonally across them, all within 40 m.
fn agent(i: usize, n: usize, t: f64) -> StreamAgent {
    let car = i < n * 2 / 5;
    let phase = i as f64 * 1.7;
    let (speed, span) = if car { (3.0, 40.0) } else { (1.2, 30.0) };
    // Back and forth along the span.
    let s = (speed * t + phase * 5.0).rem_euclid(2.0 * span);
    let along = if s < span { s } else { 2.0 * span - s };
    let (x, y) = if car { (along, 7.0 * (i % 3) as f64) } else { (along * 0.8 + (i % 4) as f64, along * 0.6 - 3.0) };
    StreamAgent {
        id: format!("{}{i}", if car { "car" } else { "walker" }),
        agent_type: if car { "Car" } else { "Pedestrian" }.into(),
        x,
        y,
        heading: None,
        speed: None,
        size: None,
    }
}

pub fn frame(id: u64, agents: usize) -> StreamFrame {
    let t = id as f64 * FRAME_S;
    StreamFrame { id, time: t, agents: (0..agents).map(|i| agent(i, agents, t)).collect() }
}

/// Frames before every agent has a whole history (3.6 s at the paper's settings): answered
/// without running the model, so left out of the latency.
const WARM_UP: u64 = 37;

/// One session: the warm-up, then `seconds` of frames.
async fn session(url: String, agents: usize, seconds: f64) -> std::io::Result<Sessions> {
    let (socket, _) = tokio_tungstenite::connect_async(&url).await.map_err(std::io::Error::other)?;
    let (mut sink, mut source) = socket.split();
    let frames = WARM_UP + (seconds / FRAME_S).round() as u64;
    let start = Instant::now();
    let sender = tokio::spawn(async move {
        let mut sent_at = Vec::with_capacity(frames as usize);
        for id in 0..frames {
            let due = start + Duration::from_secs_f64(id as f64 * FRAME_S);
            tokio::time::sleep_until(due.into()).await;
            let text = serde_json::to_string(&ClientMessage::Frame(frame(id, agents))).expect("frames serialise");
            sent_at.push(Instant::now());
            if sink.send(Message::Text(text.into())).await.is_err() {
                break;
            }
        }
        (sent_at, sink)
    });
    let mut answers: Vec<(u64, Instant, u64, bool)> = Vec::new();
    let deadline = start + Duration::from_secs_f64(frames as f64 * FRAME_S + 5.0);
    while let Ok(Some(Ok(message))) = tokio::time::timeout_at(deadline.into(), source.next()).await {
        let Message::Text(text) = message else { continue };
        let v: serde_json::Value = serde_json::from_str(&text).map_err(std::io::Error::other)?;
        let (id, dropped) = (v["frame"].as_u64().unwrap_or(0), v["dropped_frames"].as_u64().unwrap_or(0));
        answers.push((id, Instant::now(), dropped, v["type"] == "prediction"));
        if id + 1 >= frames {
            break;
        }
    }
    let (sent_at, mut sink) = sender.await.map_err(std::io::Error::other)?;
    let _ = sink.close().await;
    let mut m = Measured::new();
    for (id, at, _, ok) in answers.iter().filter(|a| a.0 >= WARM_UP) {
        match (ok, sent_at.get(*id as usize)) {
            (true, Some(sent)) => {
                let _ = m.latency.record(at.duration_since(*sent).as_micros().max(1) as u64);
            }
            _ => m.errors += 1,
        }
    }
    let dropped = answers.iter().map(|a| a.2).max().unwrap_or(0);
    let answered = answers.iter().filter(|a| a.3 && a.0 >= WARM_UP).count() as u64;
    Ok(Sessions { answered, measured: m, sent: sent_at.len() as u64 - WARM_UP.min(sent_at.len() as u64), dropped })
}

/// `sessions` sessions at once.
pub async fn sessions(url: &str, sessions: usize, agents: usize, seconds: f64) -> std::io::Result<Sessions> {
    let tasks: Vec<_> = (0..sessions).map(|_| tokio::spawn(session(url.to_string(), agents, seconds))).collect();
    let mut total = Sessions { measured: Measured::new(), sent: 0, answered: 0, dropped: 0 };
    for t in tasks {
        let s = t.await.map_err(std::io::Error::other)??;
        let _ = total.measured.latency.add(&s.measured.latency);
        total.measured.errors += s.measured.errors;
        (total.sent, total.answered, total.dropped) =
            (total.sent + s.sent, total.answered + s.answered, total.dropped + s.dropped);
    }
    Ok(total)
}
