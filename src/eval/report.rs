//! The paper's tables from evaluations: Table I (vehicle / pedestrian / all × minADE / minFDE /
//! MR, one row per predictor) and Table V (the same per agent-count bucket), as JSON for tools
//! and as Markdown for people.

use super::feasibility::FeasibilitySummary;
use super::horizon::HorizonSummary;
use super::joint::JointSummary;
use super::metrics::Summary;
use super::probability::CalibrationSummary;
use super::{Evaluation, Group};
use crate::sample::{BUCKETS, SampleSet, SplitName, bucket_label};
use serde::Serialize;
use std::collections::BTreeMap;

/// Where the scored numbers came from.
#[derive(Clone, Debug, Serialize)]
pub struct DataInfo {
    pub split: SplitName,
    pub samples: usize,
    /// Content hash of the sample set (see `parkdiffusion samples`).
    pub content_hash: String,
    pub recordings: Vec<String>,
}

#[derive(Clone, Debug, Serialize)]
pub struct BucketRow {
    pub agents: String,
    pub samples: usize,
    /// Share of the split's samples in this bucket, percent (the paper's "agent ratio").
    pub share: f64,
    pub groups: BTreeMap<Group, Summary>,
}

#[derive(Clone, Debug, Serialize)]
pub struct PredictorReport {
    pub predictor: String,
    pub groups: BTreeMap<Group, Summary>,
    /// The same for moving agents only (those not standing still over their whole window).
    #[serde(default)]
    pub moving: BTreeMap<Group, Summary>,
    pub buckets: Vec<BucketRow>,
    /// Per number of observed history steps (1 … T_p).
    pub by_history: BTreeMap<usize, BTreeMap<Group, Summary>>,
    /// Per group, the best-FDE mode's mean error at each future step.
    pub horizon: BTreeMap<Group, HorizonSummary>,
    /// brier-minFDE and the reliability of the top-1 probability, per group.
    pub probability: BTreeMap<Group, CalibrationSummary>,
    /// Vehicle modes off the map or beyond the kinematic limits (and the ground truth's floor).
    pub feasibility: Option<FeasibilitySummary>,
    /// minJADE / minJFDE over jointly ranked modes and the overlap rate.
    pub joint: Option<JointSummary>,
    /// Agents whose future leaves the recording: counted, not scored.
    pub unscored_agents: usize,
    /// Under `--protocol once`, agents scored in another sample of the same window start.
    pub repeated_agents: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct Report {
    pub data: DataInfo,
    pub conventions: &'static str,
    pub predictors: Vec<PredictorReport>,
}

impl Report {
    /// The report of `predictors`, scored on `samples` samples of `split` of `set` (content hash `hash`).
    pub fn new(set: &SampleSet, hash: &str, split: SplitName, samples: usize, predictors: Vec<PredictorReport>) -> Report {
        let recordings = match split {
            SplitName::All => set.recordings.iter().map(|r| r.name.clone()).collect(),
            part => set.split.names(part),
        };
        Report {
            data: DataInfo { split, samples, content_hash: hash.to_string(), recordings },
            conventions: CONVENTIONS,
            predictors,
        }
    }
}

pub const CONVENTIONS: &str = "metres; agents with a wholly known future; minADE = ADE of the mode with the lowest FDE \
(Argoverse), min_ade_independent = smallest ADE over modes (LED); MR = share of agents with minFDE > 2 m, percent";

pub fn predictor_report(name: &str, e: &Evaluation) -> PredictorReport {
    let summaries = |groups: &BTreeMap<Group, super::metrics::Accumulator>| {
        groups.iter().filter_map(|(g, a)| Some((*g, a.summary()?))).collect()
    };
    let buckets = (0..BUCKETS.len())
        .map(|b| {
            let samples = e.bucket_samples.get(&b).copied().unwrap_or(0);
            BucketRow {
                agents: bucket_label(b),
                samples,
                share: 100.0 * samples as f64 / e.samples.max(1) as f64,
                groups: e.buckets.get(&b).map(summaries).unwrap_or_default(),
            }
        })
        .collect();
    PredictorReport {
        predictor: name.to_string(),
        groups: summaries(&e.groups),
        moving: summaries(&e.moving),
        buckets,
        by_history: e.by_history.iter().map(|(n, groups)| (*n, summaries(groups))).collect(),
        horizon: e.horizon.iter().filter_map(|(g, h)| Some((*g, h.summary()?))).collect(),
        probability: e.probability.iter().filter_map(|(g, c)| Some((*g, c.summary()?))).collect(),
        feasibility: e.feasibility.summary(),
        joint: e.joint.summary(),
        unscored_agents: e.unscored,
        repeated_agents: e.repeated,
    }
}

fn groups_shown(report: &Report) -> Vec<Group> {
    let cyclists = report.predictors.iter().any(|p| p.groups.contains_key(&Group::Cyclist));
    [Group::Vehicle, Group::Pedestrian, Group::Cyclist, Group::All]
        .into_iter()
        .filter(|g| *g != Group::Cyclist || cyclists)
        .collect()
}

fn cells(groups: &BTreeMap<Group, Summary>, shown: &[Group], independent: bool) -> String {
    shown
        .iter()
        .map(|g| match groups.get(g) {
            Some(s) => format!(
                " {:.2} | {:.2} | {:.1} |",
                if independent { s.min_ade_independent } else { s.min_ade },
                s.min_fde,
                s.miss_rate
            ),
            None => " – | – | – |".to_string(),
        })
        .collect()
}

fn header(first: &str, shown: &[Group]) -> String {
    let names: String = shown.iter().map(|g| format!(" {0} minADE | {0} minFDE | {0} MR [%] |", g.name())).collect();
    let rule: String = shown.iter().map(|_| "---:|---:|---:|").collect();
    format!("| {first} |{names}\n|---|{rule}\n")
}

/// All-agent minFDE per number of observed history steps, one column per predictor.
fn history_table(report: &Report) -> String {
    let steps: std::collections::BTreeSet<usize> = report.predictors.iter().flat_map(|p| p.by_history.keys().copied()).collect();
    if steps.is_empty() {
        return String::new();
    }
    let names: String = report.predictors.iter().map(|p| format!(" {} minFDE |", p.predictor)).collect();
    let mut out = format!(
        "\nBy observed history steps (all agents; agents that just appeared have few):\n\n| steps | agents |{names}\n|---:|---:|{}\n",
        "---:|".repeat(report.predictors.len())
    );
    for n in steps {
        let agents = report.predictors.first().and_then(|p| p.by_history.get(&n)?.get(&Group::All)).map_or(0, |s| s.agents);
        let cells: String = report
            .predictors
            .iter()
            .map(|p| {
                p.by_history.get(&n).and_then(|g| g.get(&Group::All)).map_or(" – |".into(), |s| format!(" {:.2} |", s.min_fde))
            })
            .collect();
        out += &format!("| {n} | {agents} |{cells}\n");
    }
    out
}

/// The best-FDE mode's error at each future step, a row per predictor and group.
fn horizon_table(report: &Report, shown: &[Group]) -> String {
    let steps = report.predictors.iter().flat_map(|p| p.horizon.values()).map(|h| h.error.len()).max().unwrap_or(0);
    if steps == 0 {
        return String::new();
    }
    let names: String = (1..=steps).map(|t| format!(" {t} |")).collect();
    let mut out = format!(
        "\nError along the horizon (metres, the best-FDE mode at each future step; minADE is the row's mean, \
         minFDE its last value):\n\n| method | agents |{names}\n|---|---|{}\n",
        "---:|".repeat(steps)
    );
    for p in &report.predictors {
        for g in shown {
            if let Some(h) = p.horizon.get(g) {
                let cells: String = h.error.iter().map(|e| format!(" {e:.2} |")).collect();
                out += &format!("| {} | {} |{cells}\n", p.predictor, g.name());
            }
        }
    }
    out
}

/// The probability, feasibility and scene tables, one row per predictor.
fn extra_tables(report: &Report, shown: &[Group]) -> String {
    let names: String = shown.iter().map(|g| format!(" {0} brier-minFDE | {0} ECE |", g.name())).collect();
    let rule: String = shown.iter().map(|_| "---:|---:|").collect();
    let mut out = format!(
        "\nMode probabilities (brier-minFDE = minFDE + (1 − p_best)²; ECE of the top-1 probability):\n\n| method |{names}\n|---|{rule}\n"
    );
    for p in &report.predictors {
        let cells: String = shown
            .iter()
            .map(|g| p.probability.get(g).map_or(" – | – |".into(), |c| format!(" {:.2} | {:.3} |", c.brier_min_fde, c.ece)))
            .collect();
        out += &format!("| {} |{cells}\n", p.predictor);
    }
    out += "\nFeasibility of vehicle modes [% of modes; the ground truth's share in brackets]:\n\n\
            | method | modes | off the map (hard polylines) | beyond μg or the curvature limit |\n|---|---:|---:|---:|\n";
    for p in &report.predictors {
        if let Some(f) = &p.feasibility {
            out += &format!(
                "| {} | {} | {:.1} ({:.1}) | {:.1} ({:.1}) |\n",
                p.predictor, f.modes, f.off_map, f.truth_off_map, f.beyond_limits, f.truth_beyond_limits
            );
        }
    }
    out += "\nScenes (modes ranked jointly; overlap of the most probable modes, the ground truth's in brackets):\n\n\
            | method | scenes | minJADE | minJFDE | overlap rate [%] |\n|---|---:|---:|---:|---:|\n";
    for p in &report.predictors {
        if let Some(j) = &p.joint {
            out += &format!(
                "| {} | {} | {:.2} | {:.2} | {:.1} ({:.1}) |\n",
                p.predictor, j.scenes, j.min_jade, j.min_jfde, j.overlap_rate, j.truth_overlap_rate
            );
        }
    }
    out
}

/// Table I (and the LED-convention minADE beside it) and Table V, as Markdown.
pub fn markdown(report: &Report) -> String {
    let shown = groups_shown(report);
    let d = &report.data;
    let mut out = format!(
        "Split `{:?}`: {} samples from {} recordings, content hash {}.\n\n",
        d.split,
        d.samples,
        d.recordings.len(),
        d.content_hash
    );
    out += "Table I layout (minADE of the best-FDE mode, Argoverse convention):\n\n";
    out += &header("method", &shown);
    for p in &report.predictors {
        out += &format!("| {} |{}\n", p.predictor, cells(&p.groups, &shown, false));
    }
    out += "\nThe same with minADE taken independently over modes (LED convention):\n\n";
    out += &header("method", &shown);
    for p in &report.predictors {
        out += &format!("| {} |{}\n", p.predictor, cells(&p.groups, &shown, true));
    }
    out += &format!(
        "\nMoving agents only (not within {} m of where they are now over the whole window):\n\n",
        crate::sample::STILL_RADIUS
    );
    out += &header("method", &shown);
    for p in &report.predictors {
        out += &format!("| {} |{}\n", p.predictor, cells(&p.moving, &shown, false));
    }
    if let Some(p) = report.predictors.first() {
        let count = |groups: &BTreeMap<Group, Summary>, g: &Group| groups.get(g).map_or(0, |s| s.agents) as f64;
        let still: Vec<String> = shown
            .iter()
            .map(|g| format!("{} {:.1} %", g.name(), 100.0 * (1.0 - count(&p.moving, g) / count(&p.groups, g).max(1.0))))
            .collect();
        out += &format!("\nScored agents standing still over their whole window: {}.\n", still.join(", "));
    }
    out += &extra_tables(report, &shown);
    out += &horizon_table(report, &shown);
    out += &history_table(report);
    for p in &report.predictors {
        out += &format!("\nTable V layout for `{}` (agents per sample, the ego included):\n\n", p.predictor);
        out += &header("agents | share [%]", &shown).replacen("|---|", "|---|---:|", 1);
        for b in &p.buckets {
            out += &format!("| {} | {:.1} |{}\n", b.agents, b.share, cells(&b.groups, &shown, false));
        }
        out += &format!("\n{} agents whose future leaves the recording were not scored.\n", p.unscored_agents);
        if p.repeated_agents > 0 {
            out += &format!("{} agents already scored at the same window start were not scored again.\n", p.repeated_agents);
        }
    }
    out += &format!("\nConventions: {CONVENTIONS}.\n");
    out
}
