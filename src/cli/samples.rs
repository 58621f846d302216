//! `parkdiffusion samples`: builds and caches the samples and prints the figures that calibrate
//! the data against the real DLP set and the paper, beside their targets: sizes, the Table V
//! agent-count mix in each split, the share of scored agents standing still, and the EKF on the
//! validation split against the paper's EKF on real DLP (Table I, ± 25 %). Each recording's own
//! mix is printed too: a split's mix is the mixture of its recordings', weighted by their samples.

use parkdiffusion::baselines::Ekf;
use parkdiffusion::data::Source;
use parkdiffusion::eval::{Group, evaluate};
use parkdiffusion::sample::{BUCKETS, SampleSet, Split, SplitName, bucket_counts, bucket_label, build_set, write_cache};
use parkdiffusion::scene::Class;
use parkdiffusion::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// The paper's Table V share of samples per agent-count bucket, percent.
const PAPER_MIX: [f64; 6] = [41.6, 33.4, 13.8, 6.8, 2.7, 1.8];
/// The real DLP set and the paper's split.
const REAL_FRAMES: usize = 317_873;
const REAL_AGENTS: usize = 5_188;
const PAPER_TRAIN: usize = 51_750;
const PAPER_VAL: usize = 5_750;
/// The paper's EKF on real DLP (Table I): minFDE (m) and MR (%) per class; the simulated set
/// must come within ± 25 % of each.
const PAPER_EKF: [(Group, f64, f64); 2] = [(Group::Vehicle, 2.90, 53.0), (Group::Pedestrian, 1.10, 15.0)];
const EKF_TOLERANCE: f64 = 0.25;

/// One figure beside its target.
#[derive(Serialize)]
struct Check {
    figure: String,
    value: f64,
    low: f64,
    high: f64,
    ok: bool,
}

impl Check {
    fn new(figure: String, value: f64, low: f64, high: f64) -> Check {
        Check { figure, value, low, high, ok: (low..=high).contains(&value) }
    }
}

/// One recording's samples and their agent-count mix [%], in the order of [`BUCKETS`].
#[derive(Serialize)]
struct RecordingMix {
    name: String,
    split: &'static str,
    samples: usize,
    mix: [f64; BUCKETS.len()],
}

#[derive(Serialize)]
struct Figures {
    recordings: usize,
    frames: usize,
    agents: usize,
    agents_per_recording_minute: f64,
    samples: BTreeMap<&'static str, usize>,
    agents_per_class: BTreeMap<&'static str, BTreeMap<&'static str, usize>>,
    /// Per split and class: the share of scored agents standing still over their whole window.
    still_share: BTreeMap<&'static str, BTreeMap<&'static str, f64>>,
    /// The calibration checks: agent-count mix per split, EKF per class on the validation split.
    checks: Vec<Check>,
    per_recording: Vec<RecordingMix>,
    left_out: parkdiffusion::sample::BuildStats,
    split: Split,
    content_hash: String,
}

pub fn run(source: &Source, out: &Path, output: super::Output) -> Result<()> {
    let data = source.data.as_ref().ok_or_else(|| Error::Invalid("samples: give the data with --data".into()))?;
    let cfg = source.sample_config()?;
    let recordings: Vec<_> = source.read(data)?.into_iter().map(|r| r.recording).collect();
    let names: Vec<String> = recordings.iter().map(|r| r.name.clone()).collect();
    let split = source.split(&names)?;
    let (set, left_out) = build_set(&recordings, &cfg, split)?;
    let hash = write_cache(out, &set)?;
    let frames: usize = recordings.iter().map(|r| r.frame_count()).sum();
    let agents: usize = recordings.iter().map(|r| r.tracks.len()).sum();
    let minutes: f64 = recordings.iter().map(|r| r.duration() / 60.0).sum();
    let mut checks = mix_checks(&set);
    checks.extend(ekf_checks(&set)?);
    let figures = Figures {
        recordings: recordings.len(),
        frames,
        agents,
        agents_per_recording_minute: agents as f64 / minutes.max(1e-9),
        samples: SplitName::PARTS.into_iter().map(|s| (s.name(), set.of_split(s).count())).collect(),
        agents_per_class: per_split(&set, |agents| {
            let mut counts = BTreeMap::new();
            for a in agents {
                *counts.entry(a.agent_type.class().name()).or_default() += 1;
            }
            counts
        }),
        still_share: per_split(&set, still_share),
        checks,
        per_recording: per_recording(&set),
        left_out,
        split: set.split.clone(),
        content_hash: hash,
    };
    if output.table() {
        print(&figures, out);
    }
    output.json(&figures)
}

/// `f` of the agents of each split's samples.
fn per_split<T>(
    set: &SampleSet,
    f: impl Fn(&mut dyn Iterator<Item = &parkdiffusion::sample::AgentSample>) -> T,
) -> BTreeMap<&'static str, T> {
    SplitName::PARTS.into_iter().map(|split| (split.name(), f(&mut set.of_split(split).flat_map(|s| &s.agents)))).collect()
}

/// Per class, the percentage of scored agents that stand still over their whole window.
fn still_share(agents: &mut dyn Iterator<Item = &parkdiffusion::sample::AgentSample>) -> BTreeMap<&'static str, f64> {
    let mut counts: BTreeMap<&'static str, (usize, usize)> = BTreeMap::new();
    for a in agents.filter(|a| a.scored() && a.agent_type.class() != Class::Other) {
        let c = counts.entry(a.agent_type.class().name()).or_default();
        c.0 += a.still() as usize;
        c.1 += 1;
    }
    counts.into_iter().map(|(k, (still, all))| (k, 100.0 * still as f64 / all.max(1) as f64)).collect()
}

/// Bucket counts as percentages of their sum, and the sum.
fn shares(counts: [usize; BUCKETS.len()]) -> ([f64; BUCKETS.len()], usize) {
    let n = counts.iter().sum::<usize>();
    (counts.map(|c| 100.0 * c as f64 / n.max(1) as f64), n)
}

/// The share of each split's samples per agent-count bucket, against the paper's ± 5 points.
fn mix_checks(set: &SampleSet) -> Vec<Check> {
    let mut checks = Vec::new();
    for split in SplitName::PARTS {
        let (mix, n) = shares(bucket_counts(set.of_split(split)));
        if n == 0 {
            continue;
        }
        for (b, paper) in PAPER_MIX.iter().enumerate() {
            let figure = format!("{} samples with {} agents [%]", split.name(), bucket_label(b));
            checks.push(Check::new(figure, mix[b], paper - 5.0, paper + 5.0));
        }
    }
    checks
}

/// Every recording's samples and mix, with its split.
fn per_recording(set: &SampleSet) -> Vec<RecordingMix> {
    set.recordings
        .iter()
        .enumerate()
        .map(|(r, rec)| {
            let (mix, samples) = shares(bucket_counts(set.samples.iter().filter(|s| s.recording as usize == r)));
            let split = SplitName::PARTS.into_iter().find(|p| set.split.contains(*p, &rec.name)).map_or("none", |p| p.name());
            RecordingMix { name: rec.name.clone(), split, samples, mix }
        })
        .collect()
}

/// The EKF on the validation split against the paper's EKF on real DLP, per class.
fn ekf_checks(set: &SampleSet) -> Result<Vec<Check>> {
    if set.of_split(SplitName::Val).next().is_none() {
        return Ok(Vec::new());
    }
    let e = evaluate(set, &Ekf, SplitName::Val, None)?;
    let mut checks = Vec::new();
    for (group, fde, mr) in PAPER_EKF {
        let Some(s) = e.groups.get(&group).and_then(|a| a.summary()) else {
            continue;
        };
        let (lo, hi) = (1.0 - EKF_TOLERANCE, 1.0 + EKF_TOLERANCE);
        checks.push(Check::new(format!("EKF {} minFDE on val [m]", group.name()), s.min_fde, fde * lo, fde * hi));
        checks.push(Check::new(format!("EKF {} MR on val [%]", group.name()), s.miss_rate, mr * lo, mr * hi));
    }
    Ok(checks)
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
    println!("| test samples | {} | | |", f.samples["test"]);
    for c in &f.checks {
        println!("| {} | {:.2} | {:.2} – {:.2} | {} |", c.figure, c.value, c.low, c.high, check(c.ok));
    }
    let labels: Vec<String> = (0..BUCKETS.len()).map(bucket_label).collect();
    println!("\nEach recording's samples by agent count [%] (a split's mix is the mixture of its recordings'):");
    println!("| recording | split | samples | {} |\n|---|---|---:|{}", labels.join(" | "), "---:|".repeat(BUCKETS.len()));
    for r in &f.per_recording {
        let mix: Vec<String> = r.mix.iter().map(|m| format!("{m:.1}")).collect();
        println!("| {} | {} | {} | {} |", r.name, r.split, r.samples, mix.join(" | "));
    }
    println!();
    for (split, counts) in &f.agents_per_class {
        let parts: Vec<String> =
            Class::ALL.iter().map(|c| format!("{} {}", c.name(), counts.get(c.name()).copied().unwrap_or(0))).collect();
        println!("agents in {split} samples: {}", parts.join(", "));
    }
    for (split, shares) in &f.still_share {
        let parts: Vec<String> = shares.iter().map(|(c, s)| format!("{c} {s:.1} %")).collect();
        println!("scored agents standing still over their whole window in {split}: {}", parts.join(", "));
    }
    let l = &f.left_out;
    println!(
        "left out: {} windows with a parked ego, {} agents over the agent limit, {} agents of class other, {} soft and {} hard polylines over the limits",
        l.parked_egos, l.agents_over_limit, l.other_class_agents, l.soft_over_limit, l.hard_over_limit
    );
    println!("split: train {:?}\n       val {:?}\n       test {:?}", f.split.train, f.split.val, f.split.test);
    println!("wrote {} (content hash {})", out.display(), f.content_hash);
}
