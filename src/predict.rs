//! The predictor interface that the baselines and the model share, and that `eval` scores: a
//! sample in; for each of its agents K future trajectories (T_f × 2, in the sample's ego frame)
//! with probabilities out.

use crate::sample::{Sample, SampleSet};

#[derive(Clone, Debug, PartialEq)]
pub struct AgentPrediction {
    /// K modes of T_f positions each.
    pub modes: Vec<Vec<[f32; 2]>>,
    /// One per mode, summing to 1.
    pub probabilities: Vec<f32>,
}

impl AgentPrediction {
    /// A single trajectory with probability 1.
    pub fn single(trajectory: Vec<[f32; 2]>) -> AgentPrediction {
        AgentPrediction { modes: vec![trajectory], probabilities: vec![1.0] }
    }
}

pub trait Predictor: Sync {
    fn name(&self) -> String;
    /// One prediction per agent of `sample`, in the order of `sample.agents`.
    fn predict(&self, set: &SampleSet, sample: &Sample) -> crate::Result<Vec<AgentPrediction>>;
}
