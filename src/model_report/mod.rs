//! The report shipped beside a trained model (`models/NAME/report.{json,md}`): the paper's
//! Table I against the CV and EKF baselines with the ratios to the EKF, Table III (the ablation
//! models), Table IV (context masking), Table V (agent counts), the mode probabilities tempered
//! on the validation split, the data, the seeds, the training time and the commands that
//! reproduce it.

use crate::baselines::{ConstantVelocity, Ekf};
use crate::eval::feasibility::FeasibilitySummary;
use crate::eval::held::Held;
use crate::eval::metrics::Summary;
use crate::eval::probability::{CalibrationSummary, temperature};
use crate::eval::report::{PredictorReport, Report, predictor_report};
use crate::eval::{Evaluation, Group, evaluate};
use crate::model::predictor::ModelPredictor;
use crate::model::{Components, MapView, ParkDiffusion};
use crate::predict::Predictor;
use crate::sample::{SampleSet, SplitName};
use crate::scene::Class;
use crate::train::TrainConfig;
use crate::train::checkpoint::{Checkpoint, EpochLog};
use crate::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod ladder;
mod markdown;

pub use ladder::Ladder;

pub use markdown::report_markdown;

/// Percentages of polylines hidden for Table IV.
pub const MASKING: [f64; 5] = [0.0, 25.0, 50.0, 75.0, 100.0];

/// A trained model with where it came from.
pub struct Trained {
    pub dir: PathBuf,
    pub model: ParkDiffusion,
    pub checkpoint: Checkpoint,
}

#[derive(Serialize)]
pub struct ModelInfo {
    pub dir: PathBuf,
    pub parameters: usize,
    pub weights_bytes: u64,
    pub components: Components,
    pub seed: u64,
    pub git_commit: String,
    pub training: TrainConfig,
    pub training_seconds: f64,
    pub history: Vec<EpochLog>,
    pub inference_steps: usize,
    /// The mode probabilities' temperatures per class, fitted on the validation split.
    pub temperatures: BTreeMap<Class, f64>,
}

#[derive(Serialize)]
pub struct DataSizes {
    pub content_hash: String,
    pub train_recordings: usize,
    pub val_recordings: usize,
    pub test_recordings: usize,
    pub train_samples: usize,
    pub val_samples: usize,
    pub test_samples: usize,
}

/// The model's figures over the EKF's, for one group of agents.
#[derive(Serialize)]
pub struct Ratios {
    pub min_ade: f64,
    pub min_fde: f64,
    pub miss_rate: f64,
}

#[derive(Serialize)]
pub struct Row {
    pub name: String,
    pub groups: BTreeMap<Group, Summary>,
}

#[derive(Serialize)]
pub struct AblationRow {
    pub row: Row,
    /// The feasibility of its vehicle modes: what the kinematic layers are for.
    pub feasibility: Option<FeasibilitySummary>,
    /// For a model without kinematic layers, its figures with the vehicles' and cyclists' modes
    /// held to μg after the fact ([`crate::eval::held`]); a model with them holds its own.
    pub held: Option<HeldRow>,
    pub model: ModelInfo,
}

#[derive(Serialize)]
pub struct HeldRow {
    pub groups: BTreeMap<Group, Summary>,
    pub feasibility: Option<FeasibilitySummary>,
}

#[derive(Serialize)]
pub struct ModelReport {
    pub model: ModelInfo,
    pub data: DataSizes,
    /// Table I and Table V: CV, EKF and the model on the test split.
    pub table_1: Report,
    /// Per group (vehicle, pedestrian, all): the model's figures over the EKF's.
    pub ratios_to_ekf: BTreeMap<Group, Ratios>,
    /// Table III, in the order given (vanilla → + map → + type → + kinematics).
    pub ablations: Vec<AblationRow>,
    /// Table III's verdict: the paper's steps in each setting that has all four.
    pub ladders: Vec<Ladder>,
    /// The same with the rows without kinematic layers held to μg: whether the kinematic step
    /// costs more than holding the modes to what a car can do.
    pub ladders_held: Vec<Ladder>,
    /// Table IV: the model with a share of each sample's polylines hidden.
    pub masking: Vec<Row>,
    /// The model with 1, 2, … denoising steps on the **validation** split, the table that
    /// chose its `inference_steps` (rows named by the steps).
    pub steps_on_val: Vec<Row>,
    /// Per group: the mode probabilities with one more temperature, on top of the model's own,
    /// fitted on the validation split (at the model's inference steps), scored on the test split
    /// before and after.
    pub temperature: Vec<Tempering>,
    /// The commands that train the models and write this report again.
    pub reproduce: Vec<String>,
}

#[derive(Serialize)]
pub struct Tempering {
    pub group: Group,
    pub temperature: f64,
    pub before: CalibrationSummary,
    pub after: CalibrationSummary,
}

/// Fits a temperature per group on `val` and scores it on `test`.
fn tempering(val: &Evaluation, test: &Evaluation) -> Vec<Tempering> {
    [Group::Vehicle, Group::Pedestrian, Group::All]
        .into_iter()
        .filter_map(|group| {
            let index = val.probability.get(&group)?.fitted()?;
            let on_test = test.probability.get(&group)?;
            Some(Tempering {
                group,
                temperature: temperature(index),
                before: on_test.summary()?,
                after: on_test.summary_at(index)?,
            })
        })
        .collect()
}

/// The Table III name of a trained configuration: its components, then what differs from the
/// paper's setting ([`ladder::setting_parts`]): the agent frame, a local view of the map (when
/// there is a map to view), the shared context and another loss.
pub fn ablation_name(t: &TrainConfig) -> String {
    let (a, c) = (&t.model, t.model.components);
    let name = match (c.map, c.types, c.kinematics) {
        (false, false, false) => "vanilla (LED)",
        (true, false, false) => "+ map encoder",
        (true, true, false) => "+ type embedding",
        (true, true, true) => "+ kinematics (full)",
        _ => "other components",
    };
    let (frame, map, others) = ladder::setting_parts(t);
    let differs = [a.agent_frame.then_some(frame), (c.map && a.map_view != MapView::Scene).then_some(map)];
    std::iter::once(name.to_string()).chain(differs.into_iter().flatten()).chain(others).collect::<Vec<_>>().join(", ")
}

fn info(t: &Trained) -> Result<ModelInfo> {
    let weights = t.dir.join(crate::train::checkpoint::WEIGHTS);
    let bytes = std::fs::metadata(&weights).map_err(|e| Error::io(&weights, e))?.len();
    let c = &t.checkpoint;
    Ok(ModelInfo {
        dir: t.dir.clone(),
        parameters: crate::train::checkpoint::parameter_count(&t.dir)?,
        weights_bytes: bytes,
        components: c.model.architecture.components,
        seed: c.provenance.seed,
        git_commit: c.provenance.git_commit.clone(),
        training: c.training.clone(),
        training_seconds: c.progress.seconds,
        history: c.history.clone(),
        inference_steps: c.model.architecture.inference_steps,
        temperatures: c.model.architecture.temperatures.clone(),
    })
}

fn scored(set: &SampleSet, p: &dyn Predictor) -> Result<PredictorReport> {
    Ok(predictor_report(&p.name(), &evaluate(set, p, SplitName::Test, None)?))
}

/// Every step count up to the trained ones, and the shipped ones.
fn step_counts(trained: usize, shipped: usize) -> Vec<usize> {
    let mut counts: Vec<usize> = (1..=trained).collect();
    if shipped > trained {
        counts.push(shipped);
    }
    counts
}

/// The switched-on components as the training configuration names them.
fn component_names(c: Components) -> String {
    let on: Vec<&str> = [("map", c.map), ("types", c.types), ("kinematics", c.kinematics)]
        .into_iter()
        .filter_map(|(name, on)| on.then_some(name))
        .collect();
    if on.is_empty() { "none".into() } else { on.join(", ") }
}

fn all(r: &PredictorReport) -> Result<&Summary> {
    r.groups.get(&Group::All).ok_or_else(|| Error::Invalid(format!("{}: no agent was scored", r.predictor)))
}

/// Scores `main` (with the baselines and under masking) and each of `ablations` on the
/// test split of `set` (content hash `hash`).
pub fn build(set: &SampleSet, hash: &str, main: &Trained, ablations: &[Trained], reproduce: Vec<String>) -> Result<ModelReport> {
    if main.checkpoint.provenance.data_hash != hash {
        return Err(Error::Invalid(format!(
            "{} was trained on data {}, not on this set ({hash})",
            main.dir.display(),
            main.checkpoint.provenance.data_hash
        )));
    }
    if let Some(other) = ablations.iter().find(|t| t.checkpoint.provenance.data_hash != hash) {
        return Err(Error::Invalid(format!("ablation {} was trained on other data than this set", other.dir.display())));
    }
    let name = "ParkDiffusion";
    let on_test = evaluate(set, &ModelPredictor::new(&main.model, name), SplitName::Test, None)?;
    let predictors = [scored(set, &ConstantVelocity)?, scored(set, &Ekf)?, predictor_report(name, &on_test)];
    all(&predictors[2])?;
    let ratios_to_ekf = [Group::Vehicle, Group::Pedestrian, Group::All]
        .into_iter()
        .filter_map(|g| {
            let (ekf, ours) = (predictors[1].groups.get(&g)?, predictors[2].groups.get(&g)?);
            let ratios = Ratios {
                min_ade: ours.min_ade / ekf.min_ade,
                min_fde: ours.min_fde / ekf.min_fde,
                miss_rate: ours.miss_rate / ekf.miss_rate,
            };
            Some((g, ratios))
        })
        .collect();
    let mut masking = vec![Row { name: "0".into(), groups: predictors[2].groups.clone() }];
    for &percent in &MASKING[1..] {
        let p = ModelPredictor { hide: percent / 100.0, ..ModelPredictor::new(&main.model, name) };
        masking.push(Row { name: format!("{percent}"), groups: scored(set, &p)?.groups });
    }
    let architecture = &main.model.config.architecture;
    let on_val = step_counts(architecture.leapfrog_steps, architecture.inference_steps)
        .into_iter()
        .map(|steps| {
            let p = ModelPredictor { steps, ..ModelPredictor::new(&main.model, name) };
            Ok((steps, evaluate(set, &p, SplitName::Val, None)?))
        })
        .collect::<Result<Vec<_>>>()?;
    let temperature = on_val
        .iter()
        .find(|(steps, _)| *steps == architecture.inference_steps)
        .map_or_else(Vec::new, |(_, e)| tempering(e, &on_test));
    let steps_on_val =
        on_val.iter().map(|(steps, e)| Row { name: steps.to_string(), groups: predictor_report(name, e).groups }).collect();
    let rows = ablations
        .iter()
        .map(|t| {
            let label = ablation_name(&t.checkpoint.training);
            let model = ModelPredictor::new(&t.model, &label);
            let report = scored(set, &model)?;
            let held = (!t.checkpoint.training.model.components.kinematics)
                .then(|| scored(set, &Held { inner: &model }).map(|h| HeldRow { groups: h.groups, feasibility: h.feasibility }))
                .transpose()?;
            let row = Row { name: label, groups: report.groups };
            Ok(AblationRow { row, feasibility: report.feasibility, held, model: info(t)? })
        })
        .collect::<Result<Vec<_>>>()?;
    let minimum = |held: bool| -> Vec<(&TrainConfig, f64)> {
        ablations
            .iter()
            .zip(&rows)
            .filter_map(|(t, row)| {
                let groups = row.held.as_ref().filter(|_| held).map_or(&row.row.groups, |h| &h.groups);
                Some((&t.checkpoint.training, groups.get(&Group::All)?.min_fde))
            })
            .collect()
    };
    let (ladders, ladders_held) = (ladder::ladders(&minimum(false)), ladder::ladders(&minimum(true)));
    let count = |which| set.of_split(which).count();
    let table_1 = Report::new(set, hash, SplitName::Test, count(SplitName::Test), predictors.into());
    Ok(ModelReport {
        model: info(main)?,
        data: DataSizes {
            content_hash: hash.to_string(),
            train_recordings: set.split.train.len(),
            val_recordings: set.split.val.len(),
            train_samples: count(SplitName::Train),
            val_samples: count(SplitName::Val),
            test_recordings: set.split.test.len(),
            test_samples: count(SplitName::Test),
        },
        table_1,
        ratios_to_ekf,
        ablations: rows,
        ladders,
        ladders_held,
        masking,
        steps_on_val,
        temperature,
        reproduce,
    })
}

/// The training configuration file under `configs` that matches `training`, for the reproducing
/// command, with the seed to pass beside it when only the seed differs (a repeat of one
/// configuration, trained with `--seed`); none when no file there holds its settings.
pub fn find_config(configs: &Path, training: &TrainConfig) -> Option<(PathBuf, Option<u64>)> {
    let mut files: Vec<(PathBuf, TrainConfig)> = std::fs::read_dir(configs)
        .ok()?
        .filter_map(|e| {
            let path = e.ok()?.path();
            let config = crate::error::read_json::<TrainConfig>(&path).ok()?;
            Some((path, config))
        })
        .collect();
    files.sort_by(|a, b| a.0.cmp(&b.0));
    let unseeded = |c: &TrainConfig| TrainConfig { seed: 0, ..c.clone() };
    let exact = files.iter().find(|(_, c)| c == training).map(|(p, _)| (p.clone(), None));
    exact.or_else(|| files.into_iter().find(|(_, c)| unseeded(c) == unseeded(training)).map(|(p, _)| (p, Some(training.seed))))
}
