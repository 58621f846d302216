//! `parkdiffusion eval`: scores predictors on a split and prints the paper's tables; `--json`
//! writes the same figures, `--dump` one line per scored agent.

use super::data::samples_of;
use parkdiffusion::baselines::{ConstantVelocity, Ekf};
use parkdiffusion::data::Source;
use parkdiffusion::eval::held::Held;
use parkdiffusion::eval::report::{Report, markdown, predictor_report};
use parkdiffusion::eval::{Scope, evaluate_some};
use parkdiffusion::model::ParkDiffusion;
use parkdiffusion::model::predictor::ModelPredictor;
use parkdiffusion::predict::Predictor;
use parkdiffusion::train::checkpoint::load_model;
use parkdiffusion::{Error, Result};
use std::path::PathBuf;

/// How the model predicts: K and the denoising steps (the trained values by default), and the
/// percentage of polylines hidden; whether every predictor is scored held to μg as well.
pub struct Inference {
    pub modes: Option<usize>,
    pub steps: Option<usize>,
    pub hide_percent: f64,
    pub held: bool,
}

fn model_predictor<'a>(m: &'a ParkDiffusion, how: &Inference) -> Result<ModelPredictor<'a>> {
    let p = ModelPredictor::new(m, "model");
    let modes = how.modes.unwrap_or(p.modes);
    let steps = how.steps.unwrap_or(p.steps);
    if modes == 0 || modes > m.config.architecture.modes {
        return Err(Error::Invalid(format!("--modes: {modes} is not in 1..={} (the trained K)", m.config.architecture.modes)));
    }
    if steps > m.config.architecture.diffusion_steps {
        return Err(Error::Invalid(format!(
            "--steps: {steps} is more than the {} diffusion steps",
            m.config.architecture.diffusion_steps
        )));
    }
    if !(0.0..=100.0).contains(&how.hide_percent) {
        return Err(Error::Invalid(format!("--hide-polylines must be a percentage in [0, 100], not {}", how.hide_percent)));
    }
    Ok(ModelPredictor { modes, steps, hide: how.hide_percent / 100.0, ..p })
}

fn predictor<'a>(name: &str, model: Option<&'a ParkDiffusion>, how: &Inference) -> Result<Box<dyn Predictor + 'a>> {
    match (name, model) {
        ("cv", _) => Ok(Box::new(ConstantVelocity)),
        ("ekf", _) => Ok(Box::new(Ekf)),
        ("model", Some(m)) => Ok(Box::new(model_predictor(m, how)?)),
        ("model", None) => Err(Error::Invalid("--predictor model needs --model DIR".into())),
        (other, _) => Err(Error::Invalid(format!("--predictor: unknown predictor `{other}` (known: cv, ekf, model)"))),
    }
}

#[allow(clippy::too_many_arguments)]
pub fn run(
    names: &[String],
    model: Option<PathBuf>,
    how: Inference,
    source: &Source,
    samples: Option<PathBuf>,
    scope: Scope,
    json: Option<PathBuf>,
    dump: Option<PathBuf>,
) -> Result<()> {
    let loaded = model.as_deref().map(load_model).transpose()?;
    let model = loaded.as_ref().map(|(m, _)| m);
    let predictors = names.iter().map(|n| predictor(n, model, &how)).collect::<Result<Vec<_>>>()?;
    let (set, hash) = samples_of(source, samples, scope.split)?;
    let mut dump_file = dump.as_ref().map(|p| parkdiffusion::error::create_file(p)).transpose()?;
    let mut reports = Vec::new();
    let mut count = 0;
    let held: Vec<Held> = predictors.iter().filter(|_| how.held).map(|p| Held { inner: p.as_ref() }).collect();
    let all = predictors.iter().map(|p| p.as_ref()).chain(held.iter().map(|h| h as &dyn Predictor));
    for p in all {
        let out = dump_file.as_mut().map(|f| f as &mut dyn std::io::Write);
        let e = evaluate_some(&set, p, scope, out, &Default::default())?;
        count = e.samples;
        reports.push(predictor_report(&p.name(), &e));
    }
    if let (Some(f), Some(path)) = (dump_file.as_mut(), &dump) {
        std::io::Write::flush(f).map_err(|e| Error::io(path, e))?;
    }
    let report = Report::new(&set, &hash, scope.split, count, reports);
    let output = super::Output(json.as_deref());
    if output.table() {
        print!("{}", markdown(&report));
    }
    output.json(&report)
}
