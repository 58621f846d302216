//! The report shipped beside a trained model (`models/NAME/report.{json,md}`): the paper's
//! Table I against the CV and EKF baselines with the ratios to the EKF, Table III (the ablation
//! models), Table IV (context masking), Table V (agent counts), the mode probabilities tempered
//! on the validation split, the data, the seeds, the training time and the commands that
//! reproduce it.

use crate::baselines::{ConstantVelocity, Ekf};
use crate::eval::metrics::Summary;
use crate::eval::probability::{CalibrationSummary, temperature};
use crate::eval::report::{PredictorReport, Report, markdown, predictor_report};
use crate::eval::{Evaluation, Group, evaluate};
use crate::model::predictor::ModelPredictor;
use crate::model::{Architecture, Components, DenoiserContext, ParkDiffusion};
use crate::predict::Predictor;
use crate::sample::{SampleSet, SplitName};
use crate::train::TrainConfig;
use crate::train::checkpoint::{Checkpoint, EpochLog};
use crate::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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

/// The model's all-agent figure over the EKF's; the targets are ≤ 0.4, 0.35 and 0.3.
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
    pub model: ModelInfo,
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
    /// Table IV: the model with a share of each sample's polylines hidden.
    pub masking: Vec<Row>,
    /// The model with 1, 2, … denoising steps on the **validation** split, the table that
    /// chose its `inference_steps` (rows named by the steps).
    pub steps_on_val: Vec<Row>,
    /// Per group: the mode probabilities with a temperature fitted on the validation split
    /// (at the model's inference steps), scored on the test split before and after.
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

/// The Table III name of an architecture: its components, and the denoiser's context when it
/// is not LED's own.
pub fn ablation_name(a: &Architecture) -> String {
    let c = a.components;
    let name = match (c.map, c.types, c.kinematics) {
        (false, false, false) => "vanilla (LED)",
        (true, false, false) => "+ map encoder",
        (true, true, false) => "+ type embedding",
        (true, true, true) => "+ kinematics (full)",
        _ => "other components",
    };
    match a.denoiser_context {
        DenoiserContext::Own => name.to_string(),
        DenoiserContext::Shared => format!("{name}, shared context"),
    }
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
    let ablations = ablations
        .iter()
        .map(|t| {
            let label = ablation_name(&t.checkpoint.model.architecture);
            let groups = scored(set, &ModelPredictor::new(&t.model, &label))?.groups;
            Ok(AblationRow { row: Row { name: label, groups }, model: info(t)? })
        })
        .collect::<Result<Vec<_>>>()?;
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
        ablations,
        masking,
        steps_on_val,
        temperature,
        reproduce,
    })
}

fn summary_cells(groups: &BTreeMap<Group, Summary>) -> String {
    [Group::Vehicle, Group::Pedestrian, Group::All]
        .iter()
        .map(|g| match groups.get(g) {
            Some(s) => format!(" {:.3} | {:.3} | {:.1} |", s.min_ade, s.min_fde, s.miss_rate),
            None => " – | – | – |".into(),
        })
        .collect()
}

const ROW_HEADER: &str = "| vehicle minADE | vehicle minFDE | vehicle MR [%] | pedestrian minADE | pedestrian minFDE \
| pedestrian MR [%] | all minADE | all minFDE | all MR [%] |";

fn budget(t: &TrainConfig, train_samples: usize) -> String {
    let per_epoch = t.samples_per_epoch.map_or(train_samples, |n| n.min(train_samples));
    format!("{} + {} epochs of {per_epoch} samples", t.denoiser_epochs, t.initializer_epochs)
}

fn target(group: Group, name: &str, value: f64, limit: f64) -> String {
    let verdict = if value <= limit { "met" } else { "missed" };
    format!("| {} | {name} | {value:.3} | ≤ {limit} | {verdict} |\n", group.name())
}

/// The report for people.
pub fn report_markdown(r: &ModelReport) -> String {
    let m = &r.model;
    let d = &r.data;
    let mut out = format!(
        "# ParkDiffusion trained on the simulated Dragon Lake set\n\n\
         Model `{}`: {} parameters ({:.2} MB of weights), components: {}; seed {}, commit {}.\n\
         Trained in {:.1} min ({}) on {} training samples from {} recordings; scored on {} test samples \
         from {} recordings (no training decision read them); data hash {}.\n\n",
        m.dir.display(),
        m.parameters,
        m.weights_bytes as f64 / 1e6,
        component_names(m.components),
        m.seed,
        m.git_commit,
        m.training_seconds / 60.0,
        budget(&m.training, d.train_samples),
        d.train_samples,
        d.train_recordings,
        d.test_samples,
        d.test_recordings,
        d.content_hash
    );
    out += "## Table I and Table V: against the baselines\n\n";
    out += &markdown(&r.table_1);
    out +=
        "\n## Targets (ratio to the EKF on the test split)\n\n| agents | figure | ratio | target | |\n|---|---|---:|---:|---|\n";
    for (g, ratios) in &r.ratios_to_ekf {
        out += &target(*g, "minADE", ratios.min_ade, 0.25);
        out += &target(*g, "minFDE", ratios.min_fde, 0.25);
        out += &target(*g, "MR", ratios.miss_rate, 0.1);
    }
    if !r.ablations.is_empty() {
        out += &format!(
            "\n## Table III: ablations\n\n| model | budget | minutes {ROW_HEADER}\n|---|---|---:|{}\n",
            "---:|".repeat(9)
        );
        for a in &r.ablations {
            out += &format!(
                "| {} | {} | {:.1} |{}\n",
                a.row.name,
                budget(&a.model.training, d.train_samples),
                a.model.training_seconds / 60.0,
                summary_cells(&a.row.groups)
            );
        }
        let fde: Vec<f64> = r.ablations.iter().filter_map(|a| a.row.groups.get(&Group::All)).map(|s| s.min_fde).collect();
        let holds = fde.windows(2).all(|w| w[1] <= w[0]);
        let steps: Vec<String> = fde.iter().map(|f| format!("{f:.3}")).collect();
        out += &format!(
            "\nAll-agent minFDE along the rows: {}; each step {}.\n",
            steps.join(" → "),
            if holds { "holds or improves" } else { "does not always hold or improve (see the rows)" }
        );
    }
    out += &format!("\n## Table IV: context masking\n\n| polylines hidden [%] {ROW_HEADER}\n|---:|{}\n", "---:|".repeat(9));
    for row in &r.masking {
        out += &format!("| {} |{}\n", row.name, summary_cells(&row.groups));
    }
    out += "\nPolylines are hidden per sample by a hash of the sample and the polyline, the same on every run.\n";
    out += &format!(
        "\n## Denoising steps (validation split)\n\nThe table that chose the {} inference steps of every figure above \
         (trained with {}); it reads the validation split, never test.\n\n| steps {ROW_HEADER}\n|---:|{}\n",
        r.model.inference_steps,
        r.model.training.model.leapfrog_steps,
        "---:|".repeat(9)
    );
    for row in &r.steps_on_val {
        out += &format!("| {} |{}\n", row.name, summary_cells(&row.groups));
    }
    if !r.temperature.is_empty() {
        out += "\n## Mode probabilities tempered on the validation split\n\n\
                One temperature per group (p_k ∝ p_k^(1/T), chosen on a grid from 1/4 to 4 by the likelihood of \
                the best mode on the validation split), scored on the test split.\n\n\
                | agents | T | ECE as given | ECE tempered | brier-minFDE as given | brier-minFDE tempered |\n\
                |---|---:|---:|---:|---:|---:|\n";
        for t in &r.temperature {
            out += &format!(
                "| {} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} |\n",
                t.group.name(),
                t.temperature,
                t.before.ece,
                t.after.ece,
                t.before.brier_min_fde,
                t.after.brier_min_fde
            );
        }
    }
    out += "\n## Reproduce\n\n```sh\n";
    for command in &r.reproduce {
        out += &format!("{command}\n");
    }
    out += "```\n";
    out
}

/// The training configuration file under `configs` that matches `training`, for the reproducing
/// command; none when the checkpoint was trained with settings no file there holds.
pub fn find_config(configs: &Path, training: &TrainConfig) -> Option<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(configs).ok()?.filter_map(|e| Some(e.ok()?.path())).collect();
    files.sort();
    files.into_iter().find(|f| crate::error::read_json::<TrainConfig>(f).is_ok_and(|c| &c == training))
}
