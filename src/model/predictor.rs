//! The model behind the shared [`Predictor`] interface, so that `eval` scores it like the
//! baselines. K (up to the trained value) and the number of denoising steps are inference-time
//! settings; modes come out most probable first.

use super::ParkDiffusion;
use super::batch::Batch;
use crate::predict::{AgentPrediction, Predictor};
use crate::sample::{Sample, SampleSet};

pub struct ModelPredictor<'a> {
    pub model: &'a ParkDiffusion,
    pub modes: usize,
    pub steps: usize,
    /// Share of each sample's polylines hidden from the model, chosen at random but the same for
    /// the same sample (the paper's context masking, Table IV).
    pub hide: f64,
    pub name: String,
}

/// Whether polyline `id` of `sample` stays visible when a share `hide` is hidden: a hash of the
/// sample and the polyline against the share, so that a rerun hides the same ones.
fn visible(sample: &Sample, id: u32, hard: bool, hide: f64) -> bool {
    let key = [sample.recording, sample.frame, sample.agents[0].track, id, hard as u32];
    let h = key.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, v| (h ^ *v as u64).wrapping_mul(0x0000_0100_0000_01b3));
    // The top 53 bits as a uniform number in [0, 1).
    ((h >> 11) as f64 / (1u64 << 53) as f64) >= hide
}

impl<'a> ModelPredictor<'a> {
    pub fn new(model: &'a ParkDiffusion, name: &str) -> ModelPredictor<'a> {
        let (modes, steps) = (model.config.architecture.modes, model.config.architecture.inference_steps);
        ModelPredictor { model, modes, steps, hide: 0.0, name: name.to_string() }
    }

    /// Predictions for several samples of `set` in one batch of the model (the batched
    /// throughput is far above one sample at a time); per sample, one per agent.
    pub fn predict_many(&self, set: &SampleSet, samples: &[&Sample]) -> crate::Result<Vec<Vec<AgentPrediction>>> {
        self.run(set, samples).map_err(|e| crate::Error::Invalid(format!("model {}: {e}", self.name)))
    }

    /// As [`Self::predict_many`], the samples split into `threads` batches run at once: a stream
    /// frame of several scenes is answered sooner when cores are free.
    pub fn predict_parallel(
        &self,
        set: &SampleSet,
        samples: &[&Sample],
        threads: usize,
    ) -> crate::Result<Vec<Vec<AgentPrediction>>> {
        let size = samples.len().div_ceil(threads.max(1)).max(1);
        let parts = std::thread::scope(|s| {
            let running: Vec<_> = samples.chunks(size).map(|part| s.spawn(move || self.predict_many(set, part))).collect();
            running.into_iter().map(|r| r.join().expect("prediction does not panic")).collect::<crate::Result<Vec<_>>>()
        })?;
        Ok(parts.into_iter().flatten().collect())
    }

    fn run(&self, set: &SampleSet, samples: &[&Sample]) -> candle_core::Result<Vec<Vec<AgentPrediction>>> {
        let cfg = &self.model.config.sample;
        if samples.is_empty() {
            return Ok(Vec::new());
        }
        let seen: Vec<Sample> = samples
            .iter()
            .map(|&sample| {
                let mut seen = sample.clone();
                if self.hide > 0.0 {
                    seen.soft.retain(|&id| visible(sample, id, false, self.hide));
                    seen.hard.retain(|&id| visible(sample, id, true, self.hide));
                }
                seen
            })
            .collect();
        let batch = Batch::new(set, &seen.iter().collect::<Vec<_>>(), cfg.max_soft, cfg.max_hard, self.model.device())?;
        let out = self.model.predict(&batch, Some(self.steps))?;
        let (b, a, k) = out.probabilities.dims3()?;
        let trajectories: Vec<Vec<Vec<f32>>> = out.trajectories.reshape((b * a, k, cfg.future * 2))?.to_vec3()?;
        let probabilities: Vec<Vec<f32>> = out.probabilities.reshape((b * a, k))?.to_vec2()?;
        Ok(samples
            .iter()
            .enumerate()
            .map(|(n, sample)| {
                (0..sample.agents.len()).map(|i| self.ranked(&trajectories[n * a + i], &probabilities[n * a + i])).collect()
            })
            .collect())
    }

    /// The K most probable modes of one agent, most probable first, probabilities renormalised.
    fn ranked(&self, trajectories: &[Vec<f32>], probabilities: &[f32]) -> AgentPrediction {
        let mut order: Vec<usize> = (0..probabilities.len()).collect();
        order.sort_by(|&a, &b| probabilities[b].total_cmp(&probabilities[a]));
        order.truncate(self.modes.max(1));
        let total: f32 = order.iter().map(|&k| probabilities[k]).sum();
        AgentPrediction {
            modes: order.iter().map(|&k| trajectories[k].chunks(2).map(|p| [p[0], p[1]]).collect()).collect(),
            probabilities: order.iter().map(|&k| probabilities[k] / total.max(1e-12)).collect(),
        }
    }
}

impl Predictor for ModelPredictor<'_> {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn predict(&self, set: &SampleSet, sample: &Sample) -> crate::Result<Vec<AgentPrediction>> {
        Ok(self.predict_many(set, &[sample])?.pop().unwrap_or_default())
    }
}
