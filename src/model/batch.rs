//! Samples as tensors: a batch of padded samples (see [`crate::sample::Padded`]) stacked along a
//! leading batch dimension, the agents padded to the largest sample of the batch.

use crate::sample::{FEATURES, Padded, Sample, SampleSet};
use candle_core::{Device, Result, Tensor};

#[derive(Clone)]
pub struct Batch {
    /// [b, a, t_p, FEATURES]
    pub features: Tensor,
    /// [b, a, t_p], 1 where the step is known.
    pub step_mask: Tensor,
    /// [b, a]
    pub agent_mask: Tensor,
    /// [b, a] indices into `AgentType::ALL`.
    pub types: Tensor,
    /// [b, s, p·2] and [b, s]; the same for hard polylines.
    pub soft: Tensor,
    pub soft_mask: Tensor,
    pub hard: Tensor,
    pub hard_mask: Tensor,
    /// [b, a, t_f, 2] ego-frame positions and [b, a, t_f] their mask.
    pub target: Tensor,
    pub target_mask: Tensor,
}

fn mask(values: impl Iterator<Item = bool>) -> Vec<f32> {
    values.map(|v| v as u8 as f32).collect()
}

impl Batch {
    /// Stacks `samples` of `set`, keeping at most `soft` and `hard` polylines each.
    pub fn new(set: &SampleSet, samples: &[&Sample], soft: usize, hard: usize, device: &Device) -> Result<Batch> {
        let agents = samples.iter().map(|s| s.agents.len()).max().unwrap_or(1).max(1);
        let padded: Vec<Padded> = samples.iter().map(|s| Padded::new(set, s, agents, soft, hard)).collect();
        let (b, cfg) = (samples.len(), &set.config);
        let (t_p, t_f, points) = (cfg.history, cfg.future, cfg.polyline_points);
        let cat = |f: &dyn Fn(&Padded) -> Vec<f32>| padded.iter().flat_map(f).collect::<Vec<f32>>();
        Ok(Batch {
            features: Tensor::from_vec(cat(&|p| p.features.clone()), (b, agents, t_p, FEATURES), device)?,
            step_mask: Tensor::from_vec(cat(&|p| mask(p.step_mask.iter().copied())), (b, agents, t_p), device)?,
            agent_mask: Tensor::from_vec(cat(&|p| mask(p.agent_mask.iter().copied())), (b, agents), device)?,
            types: Tensor::from_vec(
                padded.iter().flat_map(|p| p.types.iter().map(|t| *t as u32)).collect::<Vec<u32>>(),
                (b, agents),
                device,
            )?,
            soft: Tensor::from_vec(cat(&|p| p.soft.clone()), (b, soft, points * 2), device)?,
            soft_mask: Tensor::from_vec(cat(&|p| mask(p.soft_mask.iter().copied())), (b, soft), device)?,
            hard: Tensor::from_vec(cat(&|p| p.hard.clone()), (b, hard, points * 2), device)?,
            hard_mask: Tensor::from_vec(cat(&|p| mask(p.hard_mask.iter().copied())), (b, hard), device)?,
            target: Tensor::from_vec(cat(&|p| p.target.clone()), (b, agents, t_f, 2), device)?,
            target_mask: Tensor::from_vec(cat(&|p| mask(p.target_mask.iter().copied())), (b, agents, t_f), device)?,
        })
    }
}
