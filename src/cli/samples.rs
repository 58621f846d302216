//! `parkdiffusion samples`: builds and caches the samples and prints the figures that calibrate
//! the data against the real DLP set and the paper, beside their targets.

use super::source::Source;
use parkdiffusion::sample::{BUCKETS, SampleSet, Split, SplitName, bucket_label, bucket_of, build_set, write_cache};
use parkdiffusion::scene::Class;
use parkdiffusion::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The paper's Table V share of samples per agent-count bucket, percent.
const PAPER_MIX: [f64; 6] = [41.6, 33.4, 13.8, 6.8, 2.7, 1.8];
/// The real DLP set (FORMATS.md) and the paper's split.
const REAL_FRAMES: usize = 317_873;
const REAL_AGENTS: usize = 5_188;
const PAPER_TRAIN: usize = 51_750;
const PAPER_VAL: usize = 5_750;

#[derive(Serialize)]
struct Figures {
    recordings: usize,
    frames: usize,
    agents: usize,
    agents_per_recording_minute: f64,
    samples: BTreeMap<&'static str, usize>,
    agents_per_class: BTreeMap<&'static str, BTreeMap<&'static str, usize>>,
    bucket_share: Vec<(String, f64, f64)>,
    left_out: parkdiffusion::sample::BuildStats,
    split: Split,
    content_hash: String,
}

pub fn run(source: &Source, out: &Path, json: Option<&Path>) -> Result<()> {
    let data = source.data.as_ref().ok_or_else(|| Error::Invalid("samples: give the data with --data".into()))?;
    let cfg = source.sample_config()?;
    let recordings: Vec<_> = source.read(data)?.into_iter().map(|r| r.recording).collect();
    let names: Vec<String> = recordings.iter().map(|r| r.name.clone()).collect();
    let split = Split::choose(&names, &source.val)?;
    let (set, left_out) = build_set(&recordings, &cfg, split)?;
    let hash = write_cache(out, &set)?;
    let frames: usize = recordings.iter().map(|r| r.frame_count()).sum();
    let agents: usize = recordings.iter().map(|r| r.tracks.len()).sum();
    let minutes: f64 = recordings.iter().map(|r| r.duration() / 60.0).sum();
    let figures = Figures {
        recordings: recordings.len(),
        frames,
        agents,
        agents_per_recording_minute: agents as f64 / minutes.max(1e-9),
        samples: [("train", SplitName::Train), ("val", SplitName::Val)]
            .into_iter()
            .map(|(n, s)| (n, set.of_split(s).count()))
            .collect(),
        agents_per_class: class_table(&set),
        bucket_share: bucket_share(&set),
        left_out,
        split: set.split.clone(),
        content_hash: hash,
    };
    print(&figures, out);
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&figures).expect("figures serialise");
        std::fs::write(path, text).map_err(|e| Error::io(path, e))?;
    }
    Ok(())
}

fn class_table(set: &SampleSet) -> BTreeMap<&'static str, BTreeMap<&'static str, usize>> {
    [("train", SplitName::Train), ("val", SplitName::Val)]
        .into_iter()
        .map(|(name, split)| {
            let mut counts = BTreeMap::new();
            for s in set.of_split(split) {
                for a in &s.agents {
                    *counts.entry(a.agent_type.class().name()).or_default() += 1;
                }
            }
            (name, counts)
        })
        .collect()
}

/// Per bucket: label, share of all samples (percent), the paper's share.
fn bucket_share(set: &SampleSet) -> Vec<(String, f64, f64)> {
    let mut counts = [0usize; BUCKETS.len()];
    set.samples.iter().for_each(|s| counts[bucket_of(s.agents.len())] += 1);
    let n = set.samples.len().max(1) as f64;
    (0..BUCKETS.len()).map(|b| (bucket_label(b), 100.0 * counts[b] as f64 / n, PAPER_MIX[b])).collect()
}

fn print(f: &Figures, out: &Path) {
    let check = |ok: bool| if ok { "ok" } else { "MISSED" };
    println!("| figure | this data | target | |\n|---|---:|---:|---|");
    println!("| recordings | {} | 30 | |", f.recordings);
    println!("| frames | {} | {REAL_FRAMES} (real DLP) | |", f.frames);
    println!("| agents | {} | {REAL_AGENTS} (real DLP) | |", f.agents);
    println!("| new agents per recording-minute | {:.1} | ≈ 25 | |", f.agents_per_recording_minute);
    println!("| training samples | {} | ≥ {PAPER_TRAIN} | {} |", f.samples["train"], check(f.samples["train"] >= PAPER_TRAIN));
    println!("| validation samples | {} | ≥ {PAPER_VAL} | {} |", f.samples["val"], check(f.samples["val"] >= PAPER_VAL));
    for (label, share, paper) in &f.bucket_share {
        println!("| samples with {label} agents | {share:.1} % | {paper:.1} % ± 5 | {} |", check((share - paper).abs() <= 5.0));
    }
    println!();
    for (split, counts) in &f.agents_per_class {
        let parts: Vec<String> =
            Class::ALL.iter().map(|c| format!("{} {}", c.name(), counts.get(c.name()).copied().unwrap_or(0))).collect();
        println!("agents in {split} samples: {}", parts.join(", "));
    }
    let l = &f.left_out;
    println!(
        "left out: {} windows with a parked ego, {} agents over the agent limit, {} agents of class other, {} soft and {} hard polylines over the limits",
        l.parked_egos, l.agents_over_limit, l.other_class_agents, l.soft_over_limit, l.hard_over_limit
    );
    println!("split: train {:?}\n       val {:?}", f.split.train, f.split.val);
    println!("wrote {} (content hash {})", out.display(), f.content_hash);
}
