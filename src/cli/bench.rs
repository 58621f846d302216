//! `parkdiffusion bench`: in-process latency of predicting one scene (every agent, K modes, all
//! denoising steps) at 1, 10, 25 and 50 agents, back to back or `--pause-ms` apart, batched
//! throughput, and seconds per training epoch of each stage. Prints figures (and JSON with
//! `--json`); asserts nothing, machines are noisy.

use super::data::samples_of;
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use parkdiffusion::Result;
use parkdiffusion::data::Source;
use parkdiffusion::model::batch::Batch;
use parkdiffusion::model::{Config, ParkDiffusion};
use parkdiffusion::sample::{Sample, SplitName};
use parkdiffusion::train::checkpoint::load_model;
use parkdiffusion::train::{TrainConfig, epoch_seconds};
use serde::Serialize;
use std::path::PathBuf;
use std::time::{Duration, Instant};

#[derive(Serialize)]
struct Latency {
    agents: usize,
    p50_ms: f64,
    p95_ms: f64,
}

#[derive(Serialize)]
struct Figures {
    model: String,
    parameters: Option<usize>,
    threads: usize,
    /// Milliseconds between the timed single-scene predictions (0: back to back).
    pause_ms: u64,
    scene_latency: Vec<Latency>,
    batched_scenes_per_s: f64,
    /// Stage 1 and stage 2, extrapolated from the first [`TIMED_BATCHES`] batches of an epoch.
    epoch_seconds: [f64; 2],
    samples_per_epoch: usize,
}

const TIMED_BATCHES: usize = 20;

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

pub fn run(
    model: Option<PathBuf>,
    source: &Source,
    samples: Option<PathBuf>,
    pause_ms: u64,
    output: super::Output,
) -> Result<()> {
    let (set, _) = samples_of(source, samples, parkdiffusion::sample::SplitName::All)?;
    let varmap = VarMap::new();
    let (m, name, parameters, training) = match &model {
        Some(dir) => {
            let (m, checkpoint) = load_model(dir)?;
            (m, dir.display().to_string(), None, checkpoint.training)
        }
        None => {
            let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
            let m = ParkDiffusion::new(Config::new(set.config.clone()), vb)?;
            let n = varmap.all_vars().iter().map(|v| v.elem_count()).sum();
            (m, "untrained default configuration".into(), Some(n), TrainConfig::default())
        }
    };
    let (soft, hard) = (m.config.sample.max_soft, m.config.sample.max_hard);
    let mut scene_latency = Vec::new();
    for agents in [1usize, 10, 25, 50] {
        let Some(found) = set.samples.iter().find(|s| s.agents.len() >= agents) else { continue };
        let mut sample = found.clone();
        sample.agents.truncate(agents);
        let batch = Batch::new(&set, &[&sample], soft, hard, &Device::Cpu)?;
        let mut times: Vec<f64> = (0..60)
            .map(|_| {
                if pause_ms > 0 {
                    std::thread::sleep(Duration::from_millis(pause_ms));
                }
                let t = Instant::now();
                m.predict(&batch, None).map(|_| t.elapsed().as_secs_f64() * 1e3)
            })
            .collect::<candle_core::Result<_>>()?;
        times.drain(..10);
        times.sort_by(f64::total_cmp);
        scene_latency.push(Latency { agents, p50_ms: percentile(&times, 0.5), p95_ms: percentile(&times, 0.95) });
    }
    // 64 scenes spread over the whole set, as a training epoch would draw them.
    let group: Vec<&Sample> = set.samples.iter().step_by((set.samples.len() / 64).max(1)).take(64).collect();
    let batch = Batch::new(&set, &group, soft, hard, &Device::Cpu)?;
    let t = Instant::now();
    for _ in 0..3 {
        m.predict(&batch, None)?;
    }
    let batched_scenes_per_s = 3.0 * group.len() as f64 / t.elapsed().as_secs_f64();
    let epoch_seconds = epoch_seconds(&set, &training, TIMED_BATCHES)?;
    let train = set.of_split(SplitName::Train).count();
    let samples_per_epoch = training.samples_per_epoch.map_or(train, |n| n.min(train));
    let figures = Figures {
        model: name,
        parameters,
        threads: rayon::current_num_threads(),
        pause_ms,
        scene_latency,
        batched_scenes_per_s,
        epoch_seconds,
        samples_per_epoch,
    };
    if output.table() {
        println!("model: {} ({} threads)", figures.model, figures.threads);
        if let Some(n) = figures.parameters {
            println!("parameters: {n}");
        }
        match figures.pause_ms {
            0 => println!("one scene at a time, back to back:"),
            ms => println!("one scene at a time, {ms} ms apart:"),
        }
        println!("| agents | p50 [ms] | p95 [ms] |\n|---:|---:|---:|");
        for l in &figures.scene_latency {
            println!("| {} | {:.2} | {:.2} |", l.agents, l.p50_ms, l.p95_ms);
        }
        println!("batched: {:.0} scenes/s (64 scenes a batch)", figures.batched_scenes_per_s);
        let [one, two] = figures.epoch_seconds;
        println!(
            "training epoch of {} samples (batch {}): stage 1 {one:.0} s, stage 2 {two:.0} s (from {TIMED_BATCHES} batches)",
            figures.samples_per_epoch, training.batch_size
        );
    }
    output.json(&figures)
}
