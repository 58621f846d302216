//! `parkdiffusion eval`: scores predictors on a split and prints the paper's tables; `--json`
//! writes the same figures, `--dump` one line per scored agent.

use super::data::load_samples;
use super::source::Source;
use parkdiffusion::baselines::{ConstantVelocity, Ekf};
use parkdiffusion::eval::report::{Report, markdown, predictor_report};
use parkdiffusion::eval::{Scope, evaluate_some};
use parkdiffusion::model::ParkDiffusion;
use parkdiffusion::model::predictor::ModelPredictor;
use parkdiffusion::predict::Predictor;
use parkdiffusion::train::checkpoint::load_model;
use parkdiffusion::{Error, Result};
use std::path::PathBuf;
use std::sync::atomic::AtomicUsize;

fn predictor<'a>(name: &str, model: Option<&'a ParkDiffusion>, hide: f64) -> Result<Box<dyn Predictor + 'a>> {
    match (name, model) {
        ("cv", _) => Ok(Box::new(ConstantVelocity)),
        ("ekf", _) => Ok(Box::new(Ekf)),
        ("model", Some(m)) => Ok(Box::new(ModelPredictor { hide, ..ModelPredictor::new(m, "model") })),
        ("model", None) => Err(Error::Invalid("--predictor model needs --model DIR".into())),
        (other, _) => Err(Error::Invalid(format!("--predictor: unknown predictor `{other}` (known: cv, ekf, model)"))),
    }
}

#[allow(clippy::too_many_arguments)]
pub fn run(
    names: &[String],
    model: Option<PathBuf>,
    hide_percent: f64,
    source: &Source,
    samples: Option<PathBuf>,
    scope: Scope,
    json: Option<PathBuf>,
    dump: Option<PathBuf>,
) -> Result<()> {
    if !(0.0..=100.0).contains(&hide_percent) {
        return Err(Error::Invalid(format!("--hide-polylines must be a percentage in [0, 100], not {hide_percent}")));
    }
    let loaded = model.as_deref().map(load_model).transpose()?;
    let model = loaded.as_ref().map(|(m, _)| m);
    let predictors = names.iter().map(|n| predictor(n, model, hide_percent / 100.0)).collect::<Result<Vec<_>>>()?;
    let (set, hash) = load_samples(source, samples)?;
    let mut dump_file = dump.as_ref().map(|p| parkdiffusion::error::create_file(p)).transpose()?;
    let mut reports = Vec::new();
    let mut count = 0;
    for p in &predictors {
        let out = dump_file.as_mut().map(|f| f as &mut dyn std::io::Write);
        let e = evaluate_some(&set, p.as_ref(), scope, out, &AtomicUsize::new(0))?;
        count = e.samples;
        reports.push(predictor_report(&p.name(), &e));
    }
    if let (Some(f), Some(path)) = (dump_file.as_mut(), &dump) {
        std::io::Write::flush(f).map_err(|e| Error::io(path, e))?;
    }
    let report = Report::new(&set, &hash, scope.split, count, reports);
    print!("{}", markdown(&report));
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(&report).expect("reports serialise");
        std::fs::write(&path, text).map_err(|e| Error::io(&path, e))?;
    }
    Ok(())
}
