//! `parkdiffusion loadtest`: a bounded loopback load test of the server. Starts it as a child
//! process and measures, on hyper's client with latency histograms: `POST /api/v1/predict` of a
//! stored scene with `--agents` agents (as a client sends it: world coordinates, every agent's
//! history, the scene's polylines) from 1, 4 and 16 keep-alive clients in a closed loop and at a
//! fixed rate in an open loop; `POST /api/v1/predict/batch` of [`BATCH`] stored scenes from 1 and
//! 2 clients (scenes a second); stream sessions pushing that many agents at 10 Hz (1 and 8 at
//! once); and a hostile mix (the largest legal bodies, clients that dribble their headers, and a
//! health probe) with the health probe's latency under it. Prints figures (and JSON with
//! `--json`); asserts nothing.

mod http;
mod stream;

use super::data::samples_of;
use axum::body::Bytes;
use hdrhistogram::Histogram;
use http::Measured;
use parkdiffusion::api::batch::BatchRequest;
use parkdiffusion::api::dto::{PolylineKind, PostedAgent, PostedPolyline, PostedScene, PostedState, PredictOptions};
use parkdiffusion::api::{MAX_AGENTS, MAX_POINTS, MAX_POLYLINES};
use parkdiffusion::sample::{Sample, SampleSet, SplitName};
use parkdiffusion::{Error, Result};
use serde::Serialize;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

pub struct LoadArgs {
    pub model: PathBuf,
    pub agents: usize,
    pub seconds: f64,
    pub rate: f64,
    pub json: Option<PathBuf>,
}

#[derive(Serialize)]
struct Level {
    name: String,
    requests: u64,
    errors: usize,
    per_s: f64,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    first_error: Option<String>,
}

impl Level {
    fn new(name: String, m: &Measured, seconds: f64) -> Level {
        let ms = |q: f64| m.latency.value_at_quantile(q) as f64 / 1e3;
        Level {
            name,
            requests: m.latency.len(),
            errors: m.errors,
            per_s: m.latency.len() as f64 / seconds,
            p50_ms: ms(0.5),
            p99_ms: ms(0.99),
            max_ms: m.latency.max() as f64 / 1e3,
            first_error: m.first_error.clone(),
        }
    }
}

/// Scenes in each request of the batch levels.
const BATCH: usize = 16;

#[derive(Serialize)]
struct StreamLevel {
    sessions: usize,
    frames_sent: u64,
    frames_answered: u64,
    frames_dropped: u64,
    errors: usize,
    p50_ms: f64,
    p99_ms: f64,
    max_ms: f64,
}

#[derive(Serialize)]
struct Figures {
    agents: usize,
    body_bytes: usize,
    largest_body_bytes: usize,
    largest_polylines: usize,
    seconds_per_level: f64,
    levels: Vec<Level>,
    /// `POST /predict/batch` of `batch_scenes` scenes a request.
    batch_scenes: usize,
    batch: Vec<Level>,
    streams: Vec<StreamLevel>,
    /// Under the hostile mix: the health probe, and the largest bodies.
    hostile_health: Level,
    hostile_largest: Level,
    server_rss_mb: Option<f64>,
}

fn state(x: f64, y: f64, heading: Option<f64>, speed: Option<f64>) -> PostedState {
    PostedState { x, y, heading, speed, acceleration: None }
}

/// The scene of `sample` as a client posts it: world coordinates, the known history states.
fn posted(set: &SampleSet, s: &Sample) -> PostedScene {
    let agents = s
        .agents
        .iter()
        .map(|a| {
            let history = a
                .history
                .iter()
                .zip(&a.history_valid)
                .filter(|(_, ok)| **ok)
                .map(|(f, _)| {
                    let [x, y] = s.ego.to_world([f[0] as f64, f[1] as f64]);
                    state(x, y, Some(s.ego.heading_to_world(f[2] as f64)), Some(f[3] as f64))
                })
                .collect();
            let size = Some([a.size[0] as f64, a.size[1] as f64]);
            PostedAgent { id: Some(a.track.to_string()), agent_type: a.agent_type.name().into(), size, history }
        })
        .collect();
    let lines = |c, kind| set.pieces(s, c).map(move |p| PostedPolyline { kind, closed: p.closed, points: p.points.clone() });
    let mut polylines: Vec<PostedPolyline> = lines(parkdiffusion::scene::Constraint::Soft, PolylineKind::Soft).collect();
    polylines.extend(lines(parkdiffusion::scene::Constraint::Hard, PolylineKind::Hard));
    PostedScene { agents, ego: None, model: None, polylines, options: PredictOptions::default() }
}

/// The largest scene the limits allow: every agent with a whole history, and closed outlines of
/// the most points each (one map piece apiece) until the body reaches the default body limit.
fn largest(history: usize) -> PostedScene {
    let agents = (0..MAX_AGENTS)
        .map(|i| {
            let (x0, y0) = ((i % 8) as f64 * 4.0, (i / 8) as f64 * 4.0);
            let history = (0..history).map(|k| state(x0 + 0.25 * k as f64, y0, None, None)).collect();
            PostedAgent { id: Some(format!("a{i}")), agent_type: "Car".into(), size: None, history }
        })
        .collect();
    let mut scene = PostedScene { agents, ego: None, model: None, polylines: Vec::new(), options: PredictOptions::default() };
    let outline = |j: usize| {
        let (cx, cy) = ((j % 16) as f64 * 6.0 - 40.0, (j / 16) as f64 * 6.0 - 40.0);
        let points = (0..MAX_POINTS)
            .map(|k| {
                let a = k as f64 / MAX_POINTS as f64 * std::f64::consts::TAU;
                [((cx + 2.0 * a.cos()) * 10.0).round() / 10.0, ((cy + a.sin()) * 10.0).round() / 10.0]
            })
            .collect();
        PostedPolyline { kind: PolylineKind::Hard, closed: true, points }
    };
    let size = |s: &PostedScene| serde_json::to_vec(s).map_or(usize::MAX, |b| b.len());
    while scene.polylines.len() < MAX_POLYLINES {
        scene.polylines.push(outline(scene.polylines.len()));
        if size(&scene) > parkdiffusion::api::BODY_LIMIT {
            scene.polylines.pop();
            break;
        }
    }
    scene
}

/// `n things`, or `1 thing`.
fn count(n: usize, thing: &str) -> String {
    format!("{n} {thing}{}", if n == 1 { "" } else { "s" })
}

fn rss_mb(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: f64 = status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

fn io(what: &'static str) -> impl Fn(std::io::Error) -> Error {
    move |e| Error::Invalid(format!("{what}: {e}"))
}

pub fn run(args: LoadArgs) -> Result<()> {
    let LoadArgs { model, agents, seconds, rate, json } = args;
    let (set, _) = samples_of(&Default::default(), None, SplitName::Val)?;
    let sample = set
        .samples
        .iter()
        .filter(|s| s.agents.len() >= agents)
        .min_by_key(|s| s.agents.len())
        .ok_or_else(|| Error::Invalid(format!("--agents: no scene has {agents} agents")))?;
    let mut sample = sample.clone();
    sample.agents.truncate(agents);
    let body = Arc::new(Bytes::from(serde_json::to_vec(&posted(&set, &sample)).expect("scenes serialise")));
    let scenes = set.samples.iter().step_by((set.samples.len() / BATCH).max(1)).take(BATCH).map(|s| posted(&set, s)).collect();
    let batch_body = Arc::new(Bytes::from(serde_json::to_vec(&BatchRequest { scenes }).expect("scenes serialise")));
    let big_scene = largest(set.config.history);
    let big = Arc::new(Bytes::from(serde_json::to_vec(&big_scene).expect("scenes serialise")));
    drop(set);

    let exe = std::env::current_exe().map_err(io("finding the binary"))?;
    let model_arg = model.display().to_string();
    let server_args = ["serve", "--addr", "127.0.0.1:0", "--model", &model_arg, "--inference-agents", "1024"];
    let mut server = Command::new(exe)
        .args(server_args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(io("starting the server"))?;
    let mut line = String::new();
    BufReader::new(server.stdout.take().expect("piped")).read_line(&mut line).map_err(io("reading the server"))?;
    let addr = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .map(|u| u.trim_start_matches("http://").trim_end_matches('/').to_string());
    let runtime = tokio::runtime::Runtime::new().map_err(io("runtime"))?;
    let path = "/api/v1/predict";
    let result = runtime.block_on(async {
        let addr = addr.ok_or_else(|| Error::Invalid(format!("the server did not start: {line}")))?;
        // Wait for readiness (503 until the data is loaded), then warm up.
        let ready = Instant::now();
        let mut send = http::connect(&addr).await.map_err(io("connecting"))?;
        while !http::exchange(&mut send, &addr, path, Some(&body)).await.map_err(io("posting"))? {
            if ready.elapsed() > Duration::from_secs(300) {
                return Err(Error::Invalid("the server did not become ready in 300 s".into()));
            }
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
        let until = || Instant::now() + Duration::from_secs_f64(seconds);
        let mut levels = Vec::new();
        for clients in [1usize, 4, 16] {
            let m = http::closed_loop(&addr, path, body.clone(), clients, until()).await.map_err(io("posting"))?;
            levels.push(Level::new(format!("closed loop, {}", count(clients, "client")), &m, seconds));
        }
        let m = http::open_loop(&addr, path, body.clone(), rate, seconds, 32).await.map_err(io("posting"))?;
        levels.push(Level::new(format!("open loop, {rate} req/s"), &m, seconds));
        let mut batch = Vec::new();
        for clients in [1usize, 2] {
            let m = http::closed_loop(&addr, "/api/v1/predict/batch", batch_body.clone(), clients, until())
                .await
                .map_err(io("posting"))?;
            batch.push(Level::new(format!("batch of {BATCH} scenes, {}", count(clients, "client")), &m, seconds));
        }
        let mut streams = Vec::new();
        let url = format!("ws://{addr}/api/v1/stream");
        for n in [1usize, 8] {
            let s = stream::sessions(&url, n, agents, seconds).await.map_err(io("streaming"))?;
            let ms = |h: &Histogram<u64>, q: f64| h.value_at_quantile(q) as f64 / 1e3;
            streams.push(StreamLevel {
                sessions: n,
                frames_sent: s.sent,
                frames_answered: s.answered,
                frames_dropped: s.dropped,
                errors: s.measured.errors,
                p50_ms: ms(&s.measured.latency, 0.5),
                p99_ms: ms(&s.measured.latency, 0.99),
                max_ms: s.measured.latency.max() as f64 / 1e3,
            });
        }
        // The hostile mix: the largest bodies from 8 clients, 32 clients dribbling headers, a probe.
        let end = until();
        let slow: Vec<_> =
            (0..32).map(|_| tokio::spawn(http::slow_client(addr.clone(), Duration::from_millis(50), end))).collect();
        let probe = tokio::spawn(http::health_probe(addr.clone(), Duration::from_millis(20), end));
        let large = http::closed_loop(&addr, path, big.clone(), 8, end).await.map_err(io("posting"))?;
        let health = probe.await.map_err(|e| Error::Invalid(format!("probe: {e}")))?.map_err(io("probing"))?;
        for s in slow {
            let _ = s.await;
        }
        Ok((
            levels,
            batch,
            streams,
            Level::new("health under the hostile mix".into(), &health, seconds),
            Level::new("largest bodies, 8 clients".into(), &large, seconds),
        ))
    });
    let rss = rss_mb(server.id());
    let _ = server.kill();
    let _ = server.wait();
    let (levels, batch, streams, hostile_health, hostile_largest) = result?;
    let figures = Figures {
        agents: sample.agents.len(),
        body_bytes: body.len(),
        largest_body_bytes: big.len(),
        largest_polylines: big_scene.polylines.len(),
        seconds_per_level: seconds,
        levels,
        batch_scenes: BATCH,
        batch,
        streams,
        hostile_health,
        hostile_largest,
        server_rss_mb: rss,
    };
    let output = super::Output(json.as_deref());
    if output.table() {
        print(&figures);
    }
    output.json(&figures)
}

fn print(f: &Figures) {
    println!(
        "POST /api/v1/predict, {} agents ({} bytes), {} s per level, K and steps as trained",
        f.agents, f.body_bytes, f.seconds_per_level
    );
    println!("| level | requests | errors | per s | p50 [ms] | p99 [ms] | max [ms] |\n|---|---:|---:|---:|---:|---:|---:|");
    let row = |l: &Level| {
        println!(
            "| {} | {} | {} | {:.0} | {:.2} | {:.2} | {:.2} |",
            l.name, l.requests, l.errors, l.per_s, l.p50_ms, l.p99_ms, l.max_ms
        );
        if let Some(e) = &l.first_error {
            println!("  first error of `{}`: {e}", l.name);
        }
    };
    f.levels.iter().for_each(row);
    println!("\nPOST /api/v1/predict/batch, {} scenes a request", f.batch_scenes);
    println!(
        "| level | requests | errors | scenes per s | p50 [ms] | p99 [ms] | max [ms] |\n|---|---:|---:|---:|---:|---:|---:|"
    );
    for l in &f.batch {
        let scenes = l.per_s * f.batch_scenes as f64;
        println!(
            "| {} | {} | {} | {scenes:.0} | {:.2} | {:.2} | {:.2} |",
            l.name, l.requests, l.errors, l.p50_ms, l.p99_ms, l.max_ms
        );
    }
    println!("\nGET /api/v1/stream, {} agents at 10 Hz per session (latency: frame sent to its prediction)", f.agents);
    println!(
        "| sessions | frames sent | answered | dropped | errors | p50 [ms] | p99 [ms] | max [ms] |\n|---:|---:|---:|---:|---:|---:|---:|---:|"
    );
    for s in &f.streams {
        println!(
            "| {} | {} | {} | {} | {} | {:.2} | {:.2} | {:.2} |",
            s.sessions, s.frames_sent, s.frames_answered, s.frames_dropped, s.errors, s.p50_ms, s.p99_ms, s.max_ms
        );
    }
    println!(
        "\nHostile mix: 8 clients posting the largest legal scene ({} bytes, {} polylines of {MAX_POINTS} points), 32 clients dribbling headers",
        f.largest_body_bytes, f.largest_polylines
    );
    println!("| level | requests | errors | per s | p50 [ms] | p99 [ms] | max [ms] |\n|---|---:|---:|---:|---:|---:|---:|");
    row(&f.hostile_health);
    row(&f.hostile_largest);
    println!("server RSS after the load: {}", f.server_rss_mb.map_or("unknown".into(), |m| format!("{m:.0} MB")));
}
