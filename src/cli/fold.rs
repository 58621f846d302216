//! `parkdiffusion fold`: one leave-one-out fold of a pedestrian benchmark in the usual layout
//! (`<fold>/{train,val,test}/*.txt`, rows `frame agent x y`) under the standard protocol: 8
//! observed steps (the current one included) and 12 predicted at 0.4 s, K = 20, every agent
//! present over its whole window scored once per window start, minADE and minFDE each the
//! smallest over the modes. It trains with a stated budget on `train/` (validating on `val/`),
//! scores the model and constant velocity on `test/`, prints the standard table and writes JSON.

use parkdiffusion::baselines::ConstantVelocity;
use parkdiffusion::data::{Format, Source, load_samples};
use parkdiffusion::eval::report::{Report, predictor_report};
use parkdiffusion::eval::{Group, Protocol, Scope, evaluate_some};
use parkdiffusion::model::Architecture;
use parkdiffusion::model::predictor::ModelPredictor;
use parkdiffusion::predict::Predictor;
use parkdiffusion::sample::{SampleConfig, SplitName};
use parkdiffusion::train::{TrainConfig, train};
use parkdiffusion::{Error, Result};
use std::path::{Path, PathBuf};

/// The stated default budget: K = 20, 6,000 samples per epoch, 2 + 3 epochs.
fn default_budget() -> TrainConfig {
    TrainConfig {
        model: Architecture { modes: 20, ..Architecture::default() },
        denoiser_epochs: 2,
        initializer_epochs: 3,
        samples_per_epoch: Some(6000),
        ..TrainConfig::default()
    }
}

pub fn run(data: &Path, config: Option<&Path>, out: &Path, output: super::Output) -> Result<()> {
    if !data.join("test").is_dir() {
        return Err(Error::format(data, "directory", "a fold holds train/, val/ and test/ folders of tables"));
    }
    let cfg: TrainConfig = config.map(parkdiffusion::error::read_json).transpose()?.unwrap_or_else(default_budget);
    let source = Source { data: Some(data.to_path_buf()), format: Format::Table, ..Source::default() };
    let (set, hash) = load_samples(&source, &SampleConfig::pedestrian_benchmark(), SplitName::All)?;
    train(&set.clone().without(SplitName::Test), &hash, &cfg, out, false)?;
    let (model, _) = parkdiffusion::train::checkpoint::load_model(out)?;
    let ours = ModelPredictor { modes: 20.min(model.config.architecture.modes), ..ModelPredictor::new(&model, "ParkDiffusion") };
    let scope = Scope { split: SplitName::Test, limit: None, protocol: Protocol::Standard };
    let predictors: [&dyn Predictor; 2] = [&ConstantVelocity, &ours];
    let mut reports = Vec::new();
    let mut samples = 0;
    for p in predictors {
        let e = evaluate_some(&set, p, scope, None, &Default::default())?;
        samples = e.samples;
        reports.push(predictor_report(&p.name(), &e));
    }
    let report = Report::new(&set, &hash, SplitName::Test, samples, reports);
    if output.table() {
        println!("{}", table(&report, data));
    }
    output.json(&report)
}

/// The standard table: minADE (independent over modes) and minFDE of every scored agent.
fn table(report: &Report, data: &Path) -> String {
    let fold = data.file_name().map_or(PathBuf::from("fold"), PathBuf::from);
    let mut out = format!(
        "Fold `{}`, test split ({} recordings), standard protocol (8 observed + 12 predicted steps of 0.4 s, K = 20):\n\n| method | agents | minADE | minFDE |\n|---|---:|---:|---:|\n",
        fold.display(),
        report.data.recordings.len()
    );
    for p in &report.predictors {
        match p.groups.get(&Group::All) {
            Some(s) => out += &format!("| {} | {} | {:.2} | {:.2} |\n", p.predictor, s.agents, s.min_ade_independent, s.min_fde),
            None => out += &format!("| {} | 0 | – | – |\n", p.predictor),
        }
    }
    out
}
