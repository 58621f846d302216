//! Constant velocity: the current position moved on at the current signed speed along the
//! current heading.

use crate::predict::{AgentPrediction, Predictor};
use crate::sample::{Sample, SampleSet};

pub struct ConstantVelocity;

impl Predictor for ConstantVelocity {
    fn name(&self) -> String {
        "cv".into()
    }

    fn predict(&self, set: &SampleSet, sample: &Sample) -> crate::Result<Vec<AgentPrediction>> {
        let (dt, future) = (set.config.dt as f32, set.config.future);
        Ok(sample
            .agents
            .iter()
            .map(|a| {
                let now = a.history[a.history.len() - 1];
                let (x, y, h, v) = (now[0], now[1], now[2], now[3]);
                let (s, c) = h.sin_cos();
                AgentPrediction::single((1..=future).map(|j| [x + v * c * dt * j as f32, y + v * s * dt * j as f32]).collect())
            })
            .collect())
    }
}
