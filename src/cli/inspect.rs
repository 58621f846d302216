//! `parkdiffusion inspect`: what a reader found — recordings, frames, duration, agents per type,
//! obstacles, soft / hard polylines — and every record it left out or reinterpreted, with why.

use parkdiffusion::Result;
use parkdiffusion::formats::dlp::{ReadReport, read_recording, recording_names};
use parkdiffusion::scene::{AgentType, Constraint};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Serialize)]
struct RecordingSummary {
    name: String,
    start_time: String,
    frames: usize,
    duration_s: f64,
    frame_rate: f64,
    agents: BTreeMap<&'static str, usize>,
    instances: usize,
    obstacles: usize,
    soft_polylines: usize,
    hard_polylines: usize,
    skipped: ReadReport,
}

pub fn run(dir: &Path, json: bool) -> Result<()> {
    let names = recording_names(dir)?;
    if names.is_empty() {
        return Err(parkdiffusion::Error::format(dir, "directory", "no DLP recording found (no file named *_scene.json)"));
    }
    let bar = parkdiffusion::eval::progress(names.len() as u64, "reading");
    let mut out = Vec::new();
    for name in &names {
        let (rec, report) = read_recording(dir, name)?;
        let mut agents = BTreeMap::new();
        for t in &rec.tracks {
            *agents.entry(t.agent_type.name()).or_default() += 1;
        }
        out.push(RecordingSummary {
            name: rec.name.clone(),
            start_time: rec.start_time.clone(),
            frames: rec.frame_count(),
            duration_s: rec.duration(),
            frame_rate: rec.frame_rate(),
            agents,
            instances: rec.tracks.iter().map(|t| t.states.len()).sum(),
            obstacles: rec.obstacles.len(),
            soft_polylines: rec.map.count(Constraint::Soft),
            hard_polylines: rec.map.count(Constraint::Hard),
            skipped: report,
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    if json {
        println!("{}", serde_json::to_string_pretty(&out).expect("summaries serialise"));
        return Ok(());
    }
    let types: Vec<&str> = AgentType::ALL.iter().map(|t| t.name()).collect();
    println!("| recording | frames | minutes | {} | obstacles | soft | hard | skipped |", types.join(" | "));
    println!("|---|---:|---:|{}---:|---:|---:|---|", "---:|".repeat(types.len()));
    for r in &out {
        let counts: Vec<String> = types.iter().map(|t| r.agents.get(t).copied().unwrap_or(0).to_string()).collect();
        println!(
            "| {} | {} | {:.2} | {} | {} | {} | {} | {} |",
            r.name,
            r.frames,
            r.duration_s / 60.0,
            counts.join(" | "),
            r.obstacles,
            r.soft_polylines,
            r.hard_polylines,
            skipped(&r.skipped)
        );
    }
    let frames: usize = out.iter().map(|r| r.frames).sum();
    let agents: usize = out.iter().map(|r| r.agents.values().sum::<usize>()).sum();
    let instances: usize = out.iter().map(|r| r.instances).sum();
    println!("\n{} recordings, {frames} frames, {agents} agents, {instances} instances.", out.len());
    Ok(())
}

fn skipped(r: &ReadReport) -> String {
    let mut parts = Vec::new();
    for (name, n) in &r.unknown_types {
        parts.push(format!("{n} of unknown type \"{name}\" read as Undefined"));
    }
    if r.unlinked_frames > 0 {
        parts.push(format!("{} frames outside the frame chain", r.unlinked_frames));
    }
    if r.unlinked_instances > 0 {
        parts.push(format!("{} instances no agent links to", r.unlinked_instances));
    }
    if r.missing_acceleration > 0 {
        parts.push(format!("{} instances without acceleration (read as 0)", r.missing_acceleration));
    }
    if parts.is_empty() { "none".into() } else { parts.join("; ") }
}
