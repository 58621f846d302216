//! `parkdiffusion inspect`: what a reader found — recordings, frames, duration, agents per type,
//! obstacles, soft / hard polylines — and every record it left out or reinterpreted, with why.

use parkdiffusion::data::Source;
use parkdiffusion::scene::{AgentType, Constraint};
use parkdiffusion::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::PathBuf;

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
    /// What the reader met besides the recording (left out, reinterpreted, the map it used).
    reader: serde_json::Value,
    #[serde(skip)]
    notes: String,
}

pub fn run(dir: Option<PathBuf>, source: &Source, output: super::Output) -> Result<()> {
    let dir = dir.or_else(|| source.data.clone()).ok_or_else(|| Error::Invalid("inspect: give the data directory".into()))?;
    let out: Vec<RecordingSummary> = source
        .read(&dir)?
        .into_iter()
        .map(|r| {
            let rec = r.recording;
            let mut agents = BTreeMap::new();
            for t in &rec.tracks {
                *agents.entry(t.agent_type.name()).or_default() += 1;
            }
            RecordingSummary {
                start_time: rec.start_time.clone(),
                frames: rec.frame_count(),
                duration_s: rec.duration(),
                frame_rate: rec.frame_rate(),
                agents,
                instances: rec.tracks.iter().map(|t| t.states.len()).sum(),
                obstacles: rec.obstacles.len(),
                soft_polylines: rec.map.count(Constraint::Soft),
                hard_polylines: rec.map.count(Constraint::Hard),
                reader: r.report,
                notes: r.notes,
                name: rec.name,
            }
        })
        .collect();
    output.json(&out)?;
    if !output.table() {
        return Ok(());
    }
    let types: Vec<&str> = AgentType::ALL.iter().map(|t| t.name()).collect();
    println!("| recording | frames | minutes | {} | obstacles | soft | hard | reader notes |", types.join(" | "));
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
            r.notes
        );
    }
    let frames: usize = out.iter().map(|r| r.frames).sum();
    let agents: usize = out.iter().map(|r| r.agents.values().sum::<usize>()).sum();
    let instances: usize = out.iter().map(|r| r.instances).sum();
    println!("\n{} recordings, {frames} frames, {agents} agents, {instances} instances.", out.len());
    Ok(())
}
