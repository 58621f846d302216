//! `parkdiffusion loadtest`: a bounded loopback load test of `POST /api/v1/predict`. Starts the
//! server as a child process, posts a scene of the data with `--agents` agents (as a client would
//! send it: world coordinates, every agent's history, the scene's polylines) from 1, 4 and 16
//! concurrent keep-alive clients, and prints p50 / p95 / p99 latency, requests per second, errors and the server's RSS. Prints
//! figures (and JSON with `--json`); asserts nothing.

use super::data::samples_of;
use parkdiffusion::sample::{Sample, SampleSet, SplitName};
use parkdiffusion::{Error, Result};
use serde::Serialize;
use serde_json::json;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use tokio::io::{AsyncBufReadExt, AsyncReadExt, AsyncWriteExt, BufReader as AsyncBufReader};
use tokio::net::TcpStream;

#[derive(Serialize)]
struct Level {
    clients: usize,
    requests: usize,
    errors: usize,
    requests_per_s: f64,
    p50_ms: f64,
    p95_ms: f64,
    p99_ms: f64,
}

#[derive(Serialize)]
struct Figures {
    agents: usize,
    body_bytes: usize,
    seconds_per_level: f64,
    levels: Vec<Level>,
    server_rss_mb: Option<f64>,
}

/// The scene of `sample` as a client posts it: world coordinates, the known history states.
fn posted(set: &SampleSet, s: &Sample) -> serde_json::Value {
    let agents: Vec<serde_json::Value> = s
        .agents
        .iter()
        .map(|a| {
            let history: Vec<serde_json::Value> = a
                .history
                .iter()
                .zip(&a.history_valid)
                .filter(|(_, ok)| **ok)
                .map(|(f, _)| {
                    let [x, y] = s.ego.to_world([f[0] as f64, f[1] as f64]);
                    json!({"x": x, "y": y, "heading": s.ego.heading_to_world(f[2] as f64), "speed": f[3]})
                })
                .collect();
            json!({"id": a.track.to_string(), "agent_type": a.agent_type.name(), "size": a.size, "history": history})
        })
        .collect();
    let lines = |c, kind: &str| -> Vec<serde_json::Value> {
        set.polylines(s, c)
            .iter()
            .map(|l| json!({"kind": kind, "points": l.iter().map(|p| s.ego.to_world([p[0] as f64, p[1] as f64])).collect::<Vec<_>>()}))
            .collect()
    };
    let mut polylines = lines(parkdiffusion::scene::Constraint::Soft, "soft");
    polylines.extend(lines(parkdiffusion::scene::Constraint::Hard, "hard"));
    json!({"agents": agents, "polylines": polylines})
}

/// One keep-alive connection posting `body` until `until`; latencies in ms and the error count.
async fn client(addr: String, body: std::sync::Arc<String>, until: Instant) -> std::io::Result<(Vec<f64>, usize)> {
    let stream = TcpStream::connect(&addr).await?;
    let (read, mut write) = stream.into_split();
    let mut read = AsyncBufReader::new(read);
    let request = format!(
        "POST /api/v1/predict HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}",
        body.len()
    );
    let (mut times, mut errors) = (Vec::new(), 0);
    while Instant::now() < until {
        let t = Instant::now();
        write.write_all(request.as_bytes()).await?;
        let mut status_line = String::new();
        read.read_line(&mut status_line).await?;
        let mut length = 0usize;
        loop {
            let mut line = String::new();
            read.read_line(&mut line).await?;
            if line == "\r\n" || line.is_empty() {
                break;
            }
            if let Some((k, v)) = line.split_once(':')
                && k.eq_ignore_ascii_case("content-length")
            {
                length = v.trim().parse().unwrap_or(0);
            }
        }
        let mut response = vec![0; length];
        read.read_exact(&mut response).await?;
        times.push(t.elapsed().as_secs_f64() * 1e3);
        errors += !status_line.contains(" 200 ") as usize;
    }
    Ok((times, errors))
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() { f64::NAN } else { sorted[((sorted.len() - 1) as f64 * p).round() as usize] }
}

fn rss_mb(pid: u32) -> Option<f64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: f64 = status.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

pub fn run(model: PathBuf, agents: usize, seconds: f64, json_out: Option<PathBuf>) -> Result<()> {
    let (set, _) = samples_of(&Default::default(), None, SplitName::Val)?;
    let sample = set
        .samples
        .iter()
        .filter(|s| s.agents.len() >= agents)
        .min_by_key(|s| s.agents.len())
        .ok_or_else(|| Error::Invalid(format!("--agents: no scene has {agents} agents")))?;
    let mut sample = sample.clone();
    sample.agents.truncate(agents);
    let body = std::sync::Arc::new(posted(&set, &sample).to_string());
    drop(set);

    let exe = std::env::current_exe().map_err(|e| Error::Invalid(format!("finding the binary: {e}")))?;
    let mut args =
        vec!["serve".to_string(), "--addr".into(), "127.0.0.1:0".into(), "--model".into(), model.display().to_string()];
    args.extend(["--inference-agents".into(), "1024".into()]);
    let mut server = Command::new(exe)
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| Error::Invalid(format!("starting the server: {e}")))?;
    let mut line = String::new();
    BufReader::new(server.stdout.take().expect("piped"))
        .read_line(&mut line)
        .map_err(|e| Error::Invalid(format!("reading the server: {e}")))?;
    let addr = line
        .split_whitespace()
        .find(|w| w.starts_with("http://"))
        .map(|u| u.trim_start_matches("http://").trim_end_matches('/').to_string());
    let runtime = tokio::runtime::Runtime::new().map_err(|e| Error::Invalid(format!("runtime: {e}")))?;
    let result = runtime.block_on(async {
        let addr = addr.ok_or_else(|| Error::Invalid(format!("the server did not start: {line}")))?;
        let body0 = body.clone();
        // Warm up (and wait for readiness: 503 answers until the data is loaded).
        let ready = Instant::now();
        loop {
            let (_, errors) = client(addr.clone(), body0.clone(), Instant::now() + Duration::from_millis(200))
                .await
                .map_err(|e| Error::Invalid(format!("posting: {e}")))?;
            if errors == 0 {
                break;
            }
            if ready.elapsed() > Duration::from_secs(300) {
                return Err(Error::Invalid("the server did not become ready in 300 s".into()));
            }
            tokio::time::sleep(Duration::from_millis(500)).await;
        }
        let mut levels = Vec::new();
        for clients in [1usize, 4, 16] {
            let until = Instant::now() + Duration::from_secs_f64(seconds);
            let started = Instant::now();
            let tasks: Vec<_> = (0..clients).map(|_| tokio::spawn(client(addr.clone(), body.clone(), until))).collect();
            let (mut times, mut errors) = (Vec::new(), 0);
            for t in tasks {
                let (ts, es) = t
                    .await
                    .map_err(|e| Error::Invalid(format!("client task: {e}")))?
                    .map_err(|e| Error::Invalid(format!("posting: {e}")))?;
                times.extend(ts);
                errors += es;
            }
            let elapsed = started.elapsed().as_secs_f64();
            times.sort_by(f64::total_cmp);
            levels.push(Level {
                clients,
                requests: times.len(),
                errors,
                requests_per_s: times.len() as f64 / elapsed,
                p50_ms: percentile(&times, 0.5),
                p95_ms: percentile(&times, 0.95),
                p99_ms: percentile(&times, 0.99),
            });
        }
        Ok(levels)
    });
    let rss = rss_mb(server.id());
    let _ = server.kill();
    let _ = server.wait();
    let figures = Figures {
        agents: sample.agents.len(),
        body_bytes: body.len(),
        seconds_per_level: seconds,
        levels: result?,
        server_rss_mb: rss,
    };
    println!(
        "POST /api/v1/predict, {} agents ({} bytes), {seconds} s per level, K and steps as trained",
        figures.agents, figures.body_bytes
    );
    println!("| clients | requests | errors | req/s | p50 [ms] | p95 [ms] | p99 [ms] |\n|---:|---:|---:|---:|---:|---:|---:|");
    for l in &figures.levels {
        println!(
            "| {} | {} | {} | {:.0} | {:.2} | {:.2} | {:.2} |",
            l.clients, l.requests, l.errors, l.requests_per_s, l.p50_ms, l.p95_ms, l.p99_ms
        );
    }
    println!("server RSS after the load: {}", figures.server_rss_mb.map_or("unknown".into(), |m| format!("{m:.0} MB")));
    if let Some(path) = json_out {
        std::fs::write(&path, serde_json::to_string_pretty(&figures).expect("figures serialise"))
            .map_err(|e| Error::io(&path, e))?;
    }
    Ok(())
}
