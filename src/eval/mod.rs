//! Scoring predictors: the metric accumulators ([`metrics`]), the evaluation of a predictor over
//! a split ([`evaluate`]) and the paper's tables ([`report`]). It knows nothing of training;
//! the report shipped beside a trained model, which needs both, is [`crate::model_report`].

pub mod feasibility;
pub mod held;
pub mod horizon;
pub mod joint;
pub mod metrics;
pub mod probability;
pub mod report;

use crate::predict::Predictor;
use crate::sample::{SampleSet, SplitName, bucket_of};
use crate::scene::Class;
use crate::{Error, Result};
use feasibility::Feasibility;
use horizon::Horizon;
use joint::{Joint, SceneAgent};
use metrics::{Accumulator, score};
use probability::Calibration;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::Write;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The groups the tables report: the paper's classes and all agents together.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Group {
    Vehicle,
    Pedestrian,
    Cyclist,
    All,
}

impl Group {
    pub fn of(class: Class) -> Option<Group> {
        match class {
            Class::Vehicle => Some(Group::Vehicle),
            Class::Pedestrian => Some(Group::Pedestrian),
            Class::Cyclist => Some(Group::Cyclist),
            Class::Other => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Group::Vehicle => "vehicle",
            Group::Pedestrian => "pedestrian",
            Group::Cyclist => "cyclist",
            Group::All => "all",
        }
    }
}

/// Accumulated scores of one predictor on one split: overall, and per agent-count bucket.
#[derive(Clone, Debug, Default)]
pub struct Evaluation {
    pub groups: BTreeMap<Group, Accumulator>,
    /// The same for the agents that move (not standing still over their whole window).
    pub moving: BTreeMap<Group, Accumulator>,
    pub buckets: BTreeMap<usize, BTreeMap<Group, Accumulator>>,
    pub bucket_samples: BTreeMap<usize, usize>,
    /// The same per number of observed history steps (agents that just appeared have few).
    pub by_history: BTreeMap<usize, BTreeMap<Group, Accumulator>>,
    /// The best-FDE mode's error at each future step, per group ([`horizon`]).
    pub horizon: BTreeMap<Group, Horizon>,
    /// Mode probabilities per group ([`probability`]).
    pub probability: BTreeMap<Group, Calibration>,
    /// Vehicle modes against the map and the kinematic limits ([`feasibility`]).
    pub feasibility: Feasibility,
    /// Scene-level figures ([`joint`]).
    pub joint: Joint,
    pub samples: usize,
    /// Agents whose future is not wholly known (not scored).
    pub unscored: usize,
    /// Under [`Protocol::Once`] and [`Protocol::Standard`], agents not scored in this sample:
    /// scored in another sample of the same window, or (standard) not seen over the whole history.
    pub repeated: usize,
}

impl Evaluation {
    fn merge(mut self, o: Evaluation) -> Evaluation {
        for (mine, theirs) in [(&mut self.groups, o.groups), (&mut self.moving, o.moving)] {
            for (g, a) in theirs {
                mine.entry(g).or_default().merge(&a);
            }
        }
        for (all, theirs) in [(&mut self.buckets, o.buckets), (&mut self.by_history, o.by_history)] {
            for (b, groups) in theirs {
                let mine = all.entry(b).or_default();
                for (g, a) in groups {
                    mine.entry(g).or_default().merge(&a);
                }
            }
        }
        for (b, n) in o.bucket_samples {
            *self.bucket_samples.entry(b).or_default() += n;
        }
        for (g, h) in o.horizon {
            self.horizon.entry(g).or_default().merge(&h);
        }
        for (g, c) in o.probability {
            self.probability.entry(g).or_default().merge(&c);
        }
        self.feasibility.merge(&o.feasibility);
        self.joint.merge(&o.joint);
        self.samples += o.samples;
        self.unscored += o.unscored;
        self.repeated += o.repeated;
        self
    }
}

/// One line of `--dump`: a scored agent with its truth and predictions in world coordinates.
#[derive(Serialize)]
struct DumpLine<'a> {
    predictor: &'a str,
    sample: usize,
    recording: &'a str,
    frame: u32,
    agent: u32,
    class: &'static str,
    truth: Vec<[f64; 2]>,
    modes: Vec<Vec<[f64; 2]>>,
    probabilities: &'a [f32],
}

/// Which agents of the chosen samples are scored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize, clap::ValueEnum, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Protocol {
    /// Every agent of every sample (the paper's: an agent near several egos counts in each).
    #[default]
    Samples,
    /// Every agent with a complete window exactly once per window start: in the sample centred
    /// on it if there is one, else in the first sample that holds it.
    Once,
    /// The pedestrian benchmarks' (ETH/UCY): as `once`, but only agents present over the whole
    /// history as well as the whole future; report minADE taken independently over the modes
    /// (`min_ade_independent`) beside minFDE.
    Standard,
}

/// What to score: a split, at most `limit` of its samples (in order), under `protocol`.
#[derive(Clone, Copy, Debug)]
pub struct Scope {
    pub split: SplitName,
    pub limit: Option<usize>,
    pub protocol: Protocol,
}

impl Scope {
    pub fn split(split: SplitName) -> Scope {
        Scope { split, limit: None, protocol: Protocol::Samples }
    }
}

/// Scores `predictor` on the samples of `split` (in parallel, with a progress bar); with `dump`,
/// writes one JSON line per scored agent.
pub fn evaluate(
    set: &SampleSet,
    predictor: &dyn Predictor,
    split: SplitName,
    dump: Option<&mut dyn Write>,
) -> Result<Evaluation> {
    evaluate_some(set, predictor, Scope::split(split), dump, &Progress::default())
}

/// An evaluation's progress as others see it (a server's job): samples done, and a request to
/// stop.
#[derive(Debug, Default)]
pub struct Progress {
    pub done: AtomicUsize,
    pub cancel: AtomicBool,
}

/// Under [`Protocol::Once`] and [`Protocol::Standard`], the (sample, agent) pairs that are scored;
/// `full_history` keeps only agents seen over the whole history.
fn once_per_window(chosen: &[(usize, &crate::sample::Sample)], full_history: bool) -> HashSet<(usize, usize)> {
    let key = |s: &crate::sample::Sample, a: &crate::sample::AgentSample| (s.recording, s.frame, a.track);
    let mut owner: HashMap<(u32, u32, u32), (usize, usize)> = HashMap::new();
    let counted = |a: &crate::sample::AgentSample| a.scored() && (!full_history || a.history_valid.iter().all(|v| *v));
    for &(index, s) in chosen {
        for (j, a) in s.agents.iter().enumerate().filter(|(_, a)| counted(a)) {
            // Its own sample (j = 0: the centre) wins over any earlier one.
            let slot = owner.entry(key(s, a)).or_insert((index, j));
            if j == 0 && slot.1 != 0 {
                *slot = (index, j);
            }
        }
    }
    owner.into_values().collect()
}

/// [`evaluate`] within `scope`, counting the samples done in `shared`; stops with an error soon
/// after `shared.cancel` is set.
pub fn evaluate_some(
    set: &SampleSet,
    predictor: &dyn Predictor,
    scope: Scope,
    dump: Option<&mut dyn Write>,
    shared: &Progress,
) -> Result<Evaluation> {
    use rayon::prelude::*;
    let split = scope.split;
    let chosen: Vec<(usize, &crate::sample::Sample)> = set
        .samples
        .iter()
        .enumerate()
        .filter(|(_, s)| set.split.contains(split, &set.recordings[s.recording as usize].name))
        .take(scope.limit.unwrap_or(usize::MAX))
        .collect();
    let once = match scope.protocol {
        Protocol::Samples => None,
        Protocol::Once => Some(once_per_window(&chosen, false)),
        Protocol::Standard => Some(once_per_window(&chosen, true)),
    };
    if chosen.is_empty() {
        return Err(Error::Invalid(format!(
            "the {split:?} split holds no samples (recordings: train {:?}, val {:?})",
            set.split.train, set.split.val
        )));
    }
    let name = predictor.name();
    let want_dump = dump.is_some();
    let bar = crate::progress::bar(chosen.len() as u64, &name);
    let (evaluation, lines) = chosen
        .par_iter()
        .map(|&(index, sample)| -> Result<(Evaluation, Vec<String>)> {
            if shared.cancel.load(Ordering::Relaxed) {
                return Err(Error::Invalid("the evaluation was cancelled".into()));
            }
            let mut e = Evaluation { samples: 1, ..Default::default() };
            let bucket = bucket_of(sample.agents.len());
            *e.bucket_samples.entry(bucket).or_default() += 1;
            let mut lines = Vec::new();
            let predictions = predictor.predict(set, sample)?;
            let hard = set.polylines(sample, crate::scene::Constraint::Hard);
            let mut scene = Vec::new();
            for (j, (agent, pred)) in sample.agents.iter().zip(&predictions).enumerate() {
                let Some(group) = Group::of(agent.agent_type.class()) else {
                    continue;
                };
                if once.as_ref().is_some_and(|o| !o.contains(&(index, j))) {
                    e.repeated += agent.scored() as usize;
                    continue;
                }
                let s = agent.scored().then(|| score(&pred.modes, &agent.future)).flatten();
                let Some(s) = s else {
                    e.unscored += 1;
                    continue;
                };
                let moving = !agent.still();
                let observed = agent.history_valid.iter().filter(|v| **v).count();
                for g in [group, Group::All] {
                    e.by_history.entry(observed).or_default().entry(g).or_default().add(&s);
                    e.groups.entry(g).or_default().add(&s);
                    if moving {
                        e.moving.entry(g).or_default().add(&s);
                    }
                    e.buckets.entry(bucket).or_default().entry(g).or_default().add(&s);
                    e.probability.entry(g).or_default().add(&pred.probabilities, &s);
                    e.horizon.entry(g).or_default().add(&pred.modes[s.best], &agent.future);
                }
                let now = agent.history.last().copied().unwrap_or_default();
                let (position, heading, speed) = ([now[0] as f64, now[1] as f64], now[2] as f64, now[3] as f64);
                if group == Group::Vehicle {
                    let velocity = [heading.cos() * speed, heading.sin() * speed];
                    let v =
                        feasibility::Vehicle { size: agent.size, position, heading, velocity, hard: &hard, dt: set.config.dt };
                    e.feasibility.add(&v, &pred.modes, &agent.future);
                }
                let vehicle = group == Group::Vehicle;
                scene.push(SceneAgent { modes: &pred.modes, truth: &agent.future, size: agent.size, position, heading, vehicle });
                if want_dump {
                    let world = |p: &[f32; 2]| sample.ego.to_world([p[0] as f64, p[1] as f64]);
                    let line = DumpLine {
                        predictor: &name,
                        sample: index,
                        recording: &set.recordings[sample.recording as usize].name,
                        frame: sample.frame,
                        agent: agent.track,
                        class: group.name(),
                        truth: agent.future.iter().map(world).collect(),
                        modes: pred.modes.iter().map(|m| m.iter().map(world).collect()).collect(),
                        probabilities: &pred.probabilities,
                    };
                    lines.push(serde_json::to_string(&line).expect("dump lines serialise"));
                }
            }
            e.joint.add(&scene);
            bar.inc(1);
            shared.done.fetch_add(1, Ordering::Relaxed);
            Ok((e, lines))
        })
        .try_reduce(
            || (Evaluation::default(), Vec::new()),
            |(a, mut la), (b, lb)| {
                la.extend(lb);
                Ok((a.merge(b), la))
            },
        )?;
    bar.finish_and_clear();
    if let Some(out) = dump {
        for line in lines {
            writeln!(out, "{line}").map_err(|e| Error::Invalid(format!("writing the dump: {e}")))?;
        }
    }
    Ok(evaluation)
}
