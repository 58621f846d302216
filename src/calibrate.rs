//! The serving settings of a trained model, chosen on the validation split once training is done
//! (training reads neither, and the test split is not read at all):
//! - the denoising steps at inference: the fewest whose all-agent minFDE lies within
//!   [`STEPS_TOLERANCE`] of the trained count's (the leapfrog initializer then stands in for that
//!   step; paper Sec. III-E);
//! - at those steps, one temperature per class for the mode probabilities (p_k ∝ p_k^(1/T)): the
//!   grid temperature under which each class's best modes are most likely
//!   ([`Calibration::fitted`]), so that a top mode given 0.3 is the best one about 30 % of the time.

use crate::eval::probability::{Calibration, CalibrationSummary, temperature};
use crate::eval::{Evaluation, Group, evaluate};
use crate::model::ParkDiffusion;
use crate::model::predictor::ModelPredictor;
use crate::sample::{SampleSet, SplitName};
use crate::scene::Class;
use crate::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;

/// How much minFDE fewer denoising steps may cost, relative to the trained count.
pub const STEPS_TOLERANCE: f64 = 0.03;

/// The validation figures of one step count.
#[derive(Clone, Debug, Serialize)]
pub struct StepsRow {
    pub steps: usize,
    /// All agents, metres.
    pub min_fde: f64,
}

/// One class's fitted temperature, with its validation figures before and after.
#[derive(Clone, Debug, Serialize)]
pub struct ClassTemperature {
    pub class: Class,
    pub temperature: f64,
    pub before: CalibrationSummary,
    pub after: CalibrationSummary,
}

/// What [`calibrate`] chose, and the figures it chose by.
#[derive(Clone, Debug, Serialize)]
pub struct Calibrated {
    pub steps: Vec<StepsRow>,
    pub inference_steps: usize,
    pub temperatures: Vec<ClassTemperature>,
}

impl Calibrated {
    /// The temperatures as the model's configuration holds them.
    pub fn by_class(&self) -> BTreeMap<Class, f64> {
        self.temperatures.iter().map(|t| (t.class, t.temperature)).collect()
    }
}

fn min_fde(e: &Evaluation) -> Option<f64> {
    Some(e.groups.get(&Group::All)?.summary()?.min_fde)
}

/// The fewest of `rows` (step count, minFDE) within [`STEPS_TOLERANCE`] of the row of `trained`.
fn fewest_within(rows: &[StepsRow], trained: usize) -> Option<usize> {
    let reference = rows.iter().find(|r| r.steps == trained)?.min_fde;
    rows.iter().filter(|r| r.min_fde <= reference * (1.0 + STEPS_TOLERANCE)).map(|r| r.steps).min()
}

/// The grid temperature fitted on `c`, with its figures before and after; none for no agents.
fn fitted(class: Class, c: &Calibration) -> Option<ClassTemperature> {
    let index = c.fitted()?;
    Some(ClassTemperature { class, temperature: temperature(index), before: c.summary()?, after: c.summary_at(index)? })
}

/// Scores `model` on the validation split of `set` at 1 … its trained leapfrog steps, with the
/// trained probabilities (any temperatures it holds are set aside), and chooses its inference
/// steps and its temperatures.
pub fn calibrate(set: &SampleSet, model: &mut ParkDiffusion) -> Result<Calibrated> {
    model.config.architecture.temperatures.clear();
    let trained = model.config.architecture.leapfrog_steps;
    let mut evaluations = Vec::new();
    for steps in 1..=trained {
        let p = ModelPredictor { steps, ..ModelPredictor::new(model, &format!("{steps} steps")) };
        evaluations.push(evaluate(set, &p, SplitName::Val, None)?);
    }
    let steps = evaluations
        .iter()
        .zip(1..)
        .map(|(e, steps)| Some(StepsRow { steps, min_fde: min_fde(e)? }))
        .collect::<Option<Vec<_>>>()
        .ok_or_else(|| Error::Invalid("calibrate: the validation split holds no scored agent".into()))?;
    let inference_steps = fewest_within(&steps, trained).expect("the trained count is a row and within its own tolerance");
    let chosen = &evaluations[inference_steps - 1];
    let temperatures = [Class::Vehicle, Class::Pedestrian, Class::Cyclist]
        .into_iter()
        .filter_map(|class| fitted(class, chosen.probability.get(&Group::of(class)?)?))
        .collect();
    Ok(Calibrated { steps, inference_steps, temperatures })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(fdes: &[f64]) -> Vec<StepsRow> {
        fdes.iter().zip(1..).map(|(&min_fde, steps)| StepsRow { steps, min_fde }).collect()
    }

    #[test]
    fn the_fewest_steps_within_three_percent_of_the_trained_count_are_chosen() {
        // 0.384 is within 3 % of 0.376 (0.387); 0.406 is not.
        assert_eq!(fewest_within(&rows(&[0.477, 0.439, 0.406, 0.384, 0.376]), 5), Some(4));
        // More steps that are worse do not move the reference.
        assert_eq!(fewest_within(&rows(&[0.50, 0.40, 0.41]), 2), Some(2));
        assert_eq!(fewest_within(&rows(&[0.40, 0.40]), 2), Some(1));
        assert_eq!(fewest_within(&rows(&[0.40]), 3), None);
    }
}
