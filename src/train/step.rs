//! One optimisation step (paper Sec. III-F): the loss of a batch, its gradient clipped to a global
//! norm, an AdamW update. The batch is cut into the configuration's number of shards, whose
//! forward and backward passes run side by side on rayon's pool; each shard's loss is weighted by its share of
//! the batch's scored agents, so the summed gradient is the whole batch's (up to f32 rounding)
//! whatever the number of shards. Stage 1's noise is drawn for the whole batch, as one batch
//! would draw it, and dealt out to the shards.

use super::TrainConfig;
use super::optimizer::AdamW;
use crate::Result;
use crate::model::ParkDiffusion;
use crate::model::batch::Batch;
use crate::sample::{Sample, SampleSet};
use crate::seeded::SeededRng;
use candle_core::backprop::GradStore;
use candle_core::{Device, Tensor, Var};
use rand::Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

/// Stage 1's draws for a batch: per agent slot (sample-major, `width` slots a sample) a diffusion
/// step and the noise added to its T_f·2 values.
struct Draws {
    width: usize,
    steps: Vec<usize>,
    noise: Vec<f32>,
}

impl Draws {
    fn new(chunk: &[&Sample], model: &ParkDiffusion, rng: &mut SeededRng) -> Draws {
        let width = chunk.iter().map(|s| s.agents.len()).max().unwrap_or(1).max(1);
        let (n, values) = (chunk.len() * width, model.config.sample.future * 2);
        let steps = (0..n).map(|_| rng.random_range(0..model.config.architecture.diffusion_steps)).collect();
        let noise = (0..n * values).map(|_| StandardNormal.sample(rng)).collect();
        Draws { width, steps, noise }
    }

    /// The draws of the shard of samples `first..first + len`, padded to `width` agents a sample.
    fn shard(&self, first: usize, len: usize, width: usize, device: &Device) -> Result<(Vec<usize>, Tensor)> {
        let values = self.noise.len() / self.steps.len();
        let slots = || (first..first + len).flat_map(|s| (0..width).map(move |a| s * self.width + a));
        let steps = slots().map(|i| self.steps[i]).collect();
        let noise = slots().flat_map(|i| self.noise[i * values..(i + 1) * values].iter().copied()).collect();
        Ok((steps, Tensor::from_vec(noise, (len * width, values), device)?))
    }
}

/// One optimisation step of `stage` on `chunk`, in `cfg.shards` shards; returns the loss.
pub(super) fn step(
    model: &ParkDiffusion,
    set: &SampleSet,
    chunk: &[&Sample],
    stage: u8,
    rng: &mut SeededRng,
    cfg: &TrainConfig,
    opt: &mut AdamW,
) -> Result<f64> {
    let draws = (stage == 1).then(|| Draws::new(chunk, model, rng));
    let (value, mut grads) = gradient(model, set, chunk, draws.as_ref(), cfg, cfg.shards, opt.vars())?;
    clip_gradients(&mut grads, opt.vars(), cfg.clip)?;
    opt.step(&grads)?;
    Ok(value)
}

/// The loss of `chunk` (stage 1 with `draws`, stage 2 without) and its gradient for `vars`,
/// computed in `shards` shards side by side.
fn gradient<'v>(
    model: &ParkDiffusion,
    set: &SampleSet,
    chunk: &[&Sample],
    draws: Option<&Draws>,
    cfg: &TrainConfig,
    shards: usize,
    vars: impl Iterator<Item = &'v Var> + Clone,
) -> Result<(f64, GradStore)> {
    let s = &model.config.sample;
    let size = chunk.len().div_ceil(shards.clamp(1, chunk.len().max(1))).max(1);
    let batches: Vec<(usize, Batch)> = chunk
        .chunks(size)
        .enumerate()
        .map(|(i, part)| Ok((i * size, Batch::new(set, part, s.max_soft, s.max_hard, model.device())?)))
        .collect::<Result<_>>()?;
    let scored: Vec<f64> = batches.iter().map(|(_, b)| ParkDiffusion::scored_agents(b)).collect::<candle_core::Result<_>>()?;
    let total: f64 = scored.iter().sum();
    let share = |n: f64| if total > 0.0 { n / total } else { 1.0 / batches.len() as f64 };
    let passes: Vec<(f64, GradStore)> = batches
        .par_iter()
        .zip(&scored)
        .map(|((first, b), &n)| -> Result<(f64, GradStore)> {
            let loss = match draws {
                Some(d) => {
                    let (steps, noise) = d.shard(*first, b.agent_mask.dim(0)?, b.agent_mask.dim(1)?, model.device())?;
                    model.denoising_loss(b, &steps, &noise)
                }
                None => model.proposal_loss(b, &cfg.loss),
            }?;
            let weighted = (loss * share(n))?;
            Ok((weighted.to_scalar::<f32>()? as f64, weighted.backward()?))
        })
        .collect::<Result<_>>()?;
    let value = passes.iter().map(|(v, _)| v).sum();
    Ok((value, summed(passes.into_iter().map(|(_, g)| g), vars)?))
}

/// The gradients of `vars` summed over the shards' stores.
fn summed<'v>(mut stores: impl Iterator<Item = GradStore>, vars: impl Iterator<Item = &'v Var> + Clone) -> Result<GradStore> {
    let mut sum = stores.next().unwrap_or_default();
    for store in stores {
        for v in vars.clone() {
            if let Some(g) = store.get(v.as_tensor()) {
                let total = match sum.remove(v.as_tensor()) {
                    Some(s) => (s + g)?,
                    None => g.clone(),
                };
                sum.insert(v.as_tensor(), total);
            }
        }
    }
    Ok(sum)
}

/// Clips the gradients of `vars` to a global norm of `clip`; returns the norm before.
fn clip_gradients<'v>(grads: &mut GradStore, vars: impl Iterator<Item = &'v Var> + Clone, clip: f64) -> Result<f64> {
    let mut total = 0.0;
    for v in vars.clone() {
        if let Some(g) = grads.get(v.as_tensor()) {
            total += g.sqr().and_then(|s| s.sum_all()).and_then(|s| s.to_scalar::<f32>())? as f64;
        }
    }
    let norm = total.sqrt();
    if norm > clip {
        let scale = clip / norm;
        for v in vars {
            if let Some(g) = grads.remove(v.as_tensor()) {
                grads.insert(v.as_tensor(), (g * scale)?);
            }
        }
    }
    Ok(norm)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Architecture;
    use crate::sample::{SampleConfig, Split, build_set};
    use crate::sim::{SimConfig, simulate_recording};
    use candle_nn::VarMap;
    use rand::SeedableRng;

    const SEED: u64 = 1;

    /// A small set, a configuration and a model with seeded weights.
    fn fixture() -> (SampleSet, TrainConfig, VarMap, ParkDiffusion) {
        let sim = SimConfig { recordings: 1, minutes: 0.5, warmup_s: 90.0, ..SimConfig::default() };
        let rec = simulate_recording(&sim, 5).0;
        let split = Split { train: vec![rec.name.clone()], val: vec![], test: vec![] };
        let set = build_set(&[rec], &SampleConfig::default(), split).unwrap().0;
        let cfg = TrainConfig {
            model: Architecture { dim: 16, heads: 2, hidden: 32, modes: 3, ..Default::default() },
            ..Default::default()
        };
        // Seeded weights, so that every run compares the same gradients.
        let varmap = VarMap::new();
        let (vb, hints) = super::super::init::builder(&varmap, &Device::Cpu);
        let model = ParkDiffusion::new(cfg.model(&set), vb).unwrap();
        super::super::init::reseed(&varmap, &hints, SEED).unwrap();
        (set, cfg, varmap, model)
    }

    /// The loss of stage `stage` and the gradients of `named`'s variables, from `model` on five
    /// samples of `set` of different sizes (so that shards are padded differently and hold
    /// different numbers of scored agents), in `shards` shards (stage 1 with fixed draws).
    fn gradients_of(
        model: &ParkDiffusion,
        set: &SampleSet,
        cfg: &TrainConfig,
        named: &[(String, Var)],
        stage: u8,
        shards: usize,
    ) -> (f64, GradStore) {
        let mut chunk: Vec<&Sample> = Vec::new();
        for s in &set.samples {
            if chunk.len() < 5 && chunk.iter().all(|c| c.agents.len() != s.agents.len()) {
                chunk.push(s);
            }
        }
        assert_eq!(chunk.len(), 5);
        let draws = (stage == 1).then(|| Draws::new(&chunk, model, &mut SeededRng::seed_from_u64(3)));
        gradient(model, set, &chunk, draws.as_ref(), cfg, shards, named.iter().map(|(_, v)| v)).unwrap()
    }

    fn named(varmap: &VarMap) -> Vec<(String, Var)> {
        varmap.data().lock().unwrap().iter().map(|(n, v)| (n.clone(), v.clone())).collect()
    }

    /// The largest difference between `a` and `b`, and the largest magnitude of `a`.
    fn gap(a: &Tensor, b: &Tensor) -> (f32, f32) {
        let max = |t: Tensor| t.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        (max((a - b).unwrap()), max(a.clone()))
    }

    #[test]
    fn shards_weighted_by_their_scored_agents_give_the_whole_batch_loss_and_gradient() {
        let (set, cfg, varmap, model) = fixture();
        let named = named(&varmap);
        for stage in [1u8, 2] {
            let (whole, one) = gradients_of(&model, &set, &cfg, &named, stage, 1);
            let (sharded, three) = gradients_of(&model, &set, &cfg, &named, stage, 3);
            assert!((whole - sharded).abs() < 1e-5 * whole.abs().max(1.0), "stage {stage}: {whole} against {sharded}");
            let mut compared = 0;
            for (name, v) in &named {
                match (one.get(v.as_tensor()), three.get(v.as_tensor())) {
                    (Some(a), Some(b)) => {
                        let (gap, size) = gap(a, b);
                        assert!(gap <= 1e-4 * size + 1e-7, "stage {stage}: {name}'s gradient off by {gap} (largest {size})");
                        compared += 1;
                    }
                    (None, None) => {}
                    _ => panic!("stage {stage}: {name} has a gradient in one form only"),
                }
            }
            assert!(compared > 20, "stage {stage}: only {compared} gradients");
        }
    }

    /// The model a stage trains ([`super::super::staged`]) gives the weights the stage updates
    /// the loss and gradients the whole model of variables gives them, and computes none for the
    /// frozen ones (which the whole model does: that is the work it saves).
    #[test]
    fn a_staged_model_gives_the_trained_weights_their_gradients_and_the_frozen_none() {
        let (set, cfg, varmap, model) = fixture();
        let named = named(&varmap);
        for stage in [1u8, 2] {
            let staged = super::super::staged(&model, &varmap, stage).unwrap();
            let (loss, whole) = gradients_of(&model, &set, &cfg, &named, stage, 1);
            let (staged_loss, only) = gradients_of(&staged, &set, &cfg, &named, stage, 1);
            assert!((loss - staged_loss).abs() < 1e-5 * loss.abs().max(1.0), "stage {stage}: {loss} against {staged_loss}");
            let (mut trained, mut frozen_in_whole) = (0, 0);
            for (name, v) in &named {
                let (a, b) = (whole.get(v.as_tensor()), only.get(v.as_tensor()));
                if !model.trains(name, stage) {
                    assert!(b.is_none(), "stage {stage}: the staged model computed a gradient for frozen {name}");
                    frozen_in_whole += a.is_some() as usize;
                } else if let (Some(a), Some(b)) = (a, b) {
                    let (gap, size) = gap(a, b);
                    assert!(gap <= 1e-4 * size + 1e-7, "stage {stage}: {name}'s gradient off by {gap} (largest {size})");
                    trained += 1;
                } else {
                    assert!(a.is_none() && b.is_none(), "stage {stage}: {name} has a gradient in one model only");
                }
            }
            assert!(trained > 20, "stage {stage}: only {trained} gradients");
            if stage == 2 {
                assert!(frozen_in_whole > 10, "the whole model computes the frozen denoiser's gradients: {frozen_in_whole}");
            }
        }
    }
}
