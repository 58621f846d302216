//! ParkDiffusion (paper Sec. III), one module per part of the paper: [`agent_encoder`],
//! [`map_encoder`] (dual, soft and hard), [`type_embedding`], [`initializer`] (leapfrog), the
//! [`kinematics`] layers and the [`denoiser`] with its [`schedule`]. One struct serves training
//! (built from a `VarMap`) and inference (from safetensors); the names given to `vb.pp` are the
//! checkpoint keys. Knows nothing of files or HTTP.
//!
//! Context C = type-modulated, map-fused agent features; it is computed once per scene and shared
//! by the initializer and the denoiser (a deviation from LED, which gives each its own encoder:
//! on a CPU the context dominates the cost). Trajectories are positions relative to each agent's
//! current position in the ego frame, scaled by [`Y_SCALE`] inside the diffusion.

pub mod agent_encoder;
pub mod batch;
pub mod blocks;
pub mod denoiser;
pub mod initializer;
pub mod kinematics;
pub mod map_encoder;
pub mod predictor;
pub mod schedule;
pub mod type_embedding;

use crate::sample::SampleConfig;
use crate::scene::{AgentType, Class};
use agent_encoder::AgentEncoder;
use batch::Batch;
use candle_core::{D, DType, Result, Tensor};
use candle_nn::VarBuilder;
use denoiser::Denoiser;
use initializer::Initializer;
use kinematics::Kinematics;
use map_encoder::MapEncoder;
use schedule::Schedule;
use serde::{Deserialize, Serialize};
use type_embedding::TypeEmbedding;

/// Metres to the diffusion's units.
pub const Y_SCALE: f64 = 0.1;

/// Which of the paper's components are on (Table III's ablations).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Components {
    pub map: bool,
    pub types: bool,
    /// Off: the initializer proposes positions directly (LED-style).
    pub kinematics: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub sample: SampleConfig,
    pub components: Components,
    /// Model width.
    pub dim: usize,
    pub heads: usize,
    /// Width of the initializer's and the denoiser's hidden layers.
    pub hidden: usize,
    /// K, the number of modes (an inference-time setting up to this trained value).
    pub modes: usize,
    pub diffusion_steps: usize,
    pub beta_start: f64,
    pub beta_end: f64,
    /// Leapfrog: the initializer stands in for step τ; τ denoising steps follow.
    pub leapfrog_steps: usize,
}

impl Config {
    pub fn new(sample: SampleConfig) -> Config {
        Config {
            sample,
            components: Components { map: true, types: true, kinematics: true },
            dim: 64,
            heads: 4,
            hidden: 128,
            modes: 6,
            diffusion_steps: 100,
            beta_start: 1e-4,
            beta_end: 5e-2,
            leapfrog_steps: 5,
        }
    }
}

pub struct ParkDiffusion {
    pub config: Config,
    agents: AgentEncoder,
    map: Option<MapEncoder>,
    types: Option<TypeEmbedding>,
    initializer: Initializer,
    kinematics: Option<Kinematics>,
    denoiser: Denoiser,
    schedule: Schedule,
}

/// Per agent of a batch: K trajectories (ego frame) [b, a, K, T_f, 2] and probabilities [b, a, K].
pub struct Output {
    pub trajectories: Tensor,
    pub probabilities: Tensor,
}

impl ParkDiffusion {
    pub fn new(config: Config, vb: VarBuilder) -> Result<ParkDiffusion> {
        let (s, c) = (&config.sample, config.components);
        let (dim, hidden, values) = (config.dim, config.hidden, s.future * 2);
        Ok(ParkDiffusion {
            agents: AgentEncoder::new(s.history, dim, config.heads, vb.pp("agent_encoder"))?,
            map: c.map.then(|| MapEncoder::new(s.polyline_points, dim, config.heads, vb.pp("map_encoder"))).transpose()?,
            types: c.types.then(|| TypeEmbedding::new(dim, vb.pp("type_embedding"))).transpose()?,
            initializer: Initializer::new(dim, hidden, config.modes, s.future, vb.pp("initializer"))?,
            kinematics: c.kinematics.then(|| Kinematics::new(32, s.dt, vb.pp("kinematics"))).transpose()?,
            denoiser: Denoiser::new(values, hidden, dim, vb.pp("denoiser"))?,
            schedule: Schedule::linear(config.diffusion_steps, config.beta_start, config.beta_end),
            config,
        })
    }

    /// The context C [b, a, dim].
    pub fn context(&self, b: &Batch) -> Result<Tensor> {
        let mut e = self.agents.forward(&b.features, &b.step_mask, &b.agent_mask)?;
        if let Some(map) = &self.map {
            e = map.forward(&e, &b.soft, &b.soft_mask, &b.hard, &b.hard_mask)?;
        }
        if let Some(types) = &self.types {
            e = types.forward(&e, &b.types)?;
        }
        Ok(e)
    }

    /// The current position [b, a, 2] and velocity vector [b, a, 2] of every agent.
    fn now(&self, b: &Batch) -> Result<(Tensor, Tensor)> {
        let last = b.features.narrow(2, self.config.sample.history - 1, 1)?.squeeze(2)?;
        let (h, v) = (last.narrow(2, 2, 1)?, last.narrow(2, 3, 1)?);
        let velocity = Tensor::cat(&[&(h.cos()? * &v)?, &(h.sin()? * &v)?], 2)?;
        Ok((last.narrow(2, 0, 2)?, velocity))
    }

    /// 1 for agents that move as pedestrians (a first-order ODE), 0 for point masses [b, a].
    fn pedestrians(&self, types: &Tensor) -> Result<Tensor> {
        let table: Vec<f32> = AgentType::ALL.iter().map(|t| (t.class() == Class::Pedestrian) as u8 as f32).collect();
        let table = Tensor::new(table.as_slice(), types.device())?;
        table.index_select(&types.flatten_all()?, 0)?.reshape(types.shape())
    }

    /// The initializer's K proposals (relative positions [b, a, K, T_f, 2]) and logits [b, a, K].
    pub fn propose(&self, b: &Batch, context: &Tensor) -> Result<(Tensor, Tensor)> {
        let (raw, logits) = self.initializer.forward(context)?;
        let Some(kin) = &self.kinematics else { return Ok((raw, logits)) };
        let (bs, a, k, t, _) = raw.dims5()?;
        let u = raw.reshape((bs * a, k, t, 2))?;
        let (_, velocity) = self.now(b)?;
        let mass = kin.point_mass(&u, &velocity.reshape((bs * a, 2))?)?;
        let walk = kin.pedestrian(&u)?;
        Ok((self.by_class(b, &walk, &mass)?.reshape((bs, a, k, t, 2))?, logits))
    }

    /// `walk` for pedestrians, `mass` for the rest (both [b·a, K, T_f, 2]).
    fn by_class(&self, b: &Batch, walk: &Tensor, mass: &Tensor) -> Result<Tensor> {
        let ped = self.pedestrians(&b.types)?.reshape((walk.dim(0)?, 1, 1, 1))?;
        walk.broadcast_mul(&ped)? + mass.broadcast_mul(&(ped.ones_like()? - &ped)?)?
    }

    /// With kinematics, the refined point-mass trajectories held to ||a|| ≤ μg once more.
    fn bounded(&self, b: &Batch, y: Tensor) -> Result<Tensor> {
        if self.kinematics.is_none() {
            return Ok(y);
        }
        let (bs, a, k, t, _) = y.dims5()?;
        let flat = y.reshape((bs * a, k, t, 2))?;
        let (_, velocity) = self.now(b)?;
        let mass = kinematics::clamp_acceleration(&flat, &velocity.reshape((bs * a, 2))?, self.config.sample.dt)?;
        self.by_class(b, &flat, &mass)?.reshape((bs, a, k, t, 2))
    }

    /// Leapfrog refinement: `y` (relative positions [b, a, K, T_f, 2]) stands in for the sample at
    /// step `steps`, and the last `steps` reverse steps run (deterministically: no noise added).
    pub fn refine(&self, y: &Tensor, context: &Tensor, steps: usize) -> Result<Tensor> {
        let (bs, a, k, t, _) = y.dims5()?;
        let n = bs * a;
        let ctx = context.reshape((n, ()))?;
        let mut x = (y.reshape((n, k, t * 2))? * Y_SCALE)?;
        for step in (0..steps.min(self.schedule.len())).rev() {
            let (beta, alpha, alpha_bar) =
                (self.schedule.betas[step], self.schedule.alphas[step], self.schedule.alpha_bars[step]);
            let betas = Tensor::full(beta as f32, n, y.device())?;
            let eps = self.denoiser.forward(&x, &betas, &ctx)?;
            x = ((x - (eps * (beta / (1.0 - alpha_bar).sqrt()))?)? / alpha.sqrt())?;
        }
        (x / Y_SCALE)?.reshape((bs, a, k, t, 2))
    }

    /// K trajectories and probabilities for every agent of the batch, with `steps` denoising
    /// steps (the trained `leapfrog_steps` by default).
    pub fn predict(&self, b: &Batch, steps: Option<usize>) -> Result<Output> {
        let context = self.context(b)?;
        let (proposals, logits) = self.propose(b, &context)?;
        let refined = self.refine(&proposals, &context, steps.unwrap_or(self.config.leapfrog_steps))?;
        let refined = self.bounded(b, refined)?;
        let (position, _) = self.now(b)?;
        let trajectories = refined.broadcast_add(&position.unsqueeze(2)?.unsqueeze(2)?)?;
        Ok(Output { trajectories, probabilities: candle_nn::ops::softmax(&logits, D::Minus1)? })
    }

    /// Agents scored in training: real, with a wholly known future [b, a] (1 or 0).
    fn scored(b: &Batch) -> Result<Tensor> {
        let t = b.target_mask.dim(2)? as f64;
        let full = b.target_mask.sum(2)?.ge(t - 0.5)?.to_dtype(DType::F32)?;
        full.mul(&b.agent_mask)
    }

    /// The ground truth relative to each agent's current position [b, a, T_f, 2].
    fn truth(&self, b: &Batch) -> Result<Tensor> {
        let (position, _) = self.now(b)?;
        b.target.broadcast_sub(&position.unsqueeze(2)?)
    }

    /// Stage 1: the denoiser's noise-prediction error on noised ground truth at random steps
    /// (mean squared error over the scored agents). `t` and `noise` come from the caller's seeded
    /// generator: `t` [b·a] step indices, `noise` [b·a, T_f·2].
    pub fn denoising_loss(&self, b: &Batch, t: &[usize], noise: &Tensor) -> Result<Tensor> {
        let context = self.context(b)?;
        let (bs, a, tf, _) = b.target.dims4()?;
        let n = bs * a;
        let y0 = (self.truth(b)?.reshape((n, tf * 2))? * Y_SCALE)?;
        let pick = |f: &dyn Fn(usize) -> f64| -> Result<Tensor> {
            Tensor::from_vec(t.iter().map(|&s| f(s) as f32).collect::<Vec<f32>>(), (n, 1), y0.device())
        };
        let keep = pick(&|s| self.schedule.alpha_bars[s].sqrt())?;
        let spread = pick(&|s| (1.0 - self.schedule.alpha_bars[s]).sqrt())?;
        let noisy = (y0.broadcast_mul(&keep)? + noise.broadcast_mul(&spread)?)?;
        let betas = pick(&|s| self.schedule.betas[s])?.squeeze(1)?;
        let predicted = self.denoiser.forward(&noisy.unsqueeze(1)?, &betas, &context.reshape((n, ()))?)?.squeeze(1)?;
        let per_agent = (predicted - noise)?.sqr()?.mean(1)?;
        masked_mean(&per_agent, &Self::scored(b)?.flatten_all()?)
    }

    /// Stage 2 (denoiser frozen by the caller): the smallest over K of the step-weighted mean
    /// distance to the ground truth (weights from 2.0 at the first step down to 0.1 at the last,
    /// as LED), plus the cross-entropy of the mode probabilities against the best mode.
    pub fn proposal_loss(&self, b: &Batch) -> Result<Tensor> {
        let context = self.context(b)?;
        let (proposals, logits) = self.propose(b, &context)?;
        let refined = self.refine(&proposals, &context, self.config.leapfrog_steps)?;
        let (bs, a, k, t, _) = refined.dims5()?;
        let truth = self.truth(b)?.unsqueeze(2)?;
        let distance = (refined.broadcast_sub(&truth)?.sqr()?.sum(D::Minus1)? + 1e-9)?.sqrt()?;
        let w: Vec<f32> = (0..t).map(|i| (2.0 - 1.9 * i as f64 / (t - 1).max(1) as f64) as f32).collect();
        let weights = Tensor::from_vec(w, t, refined.device())?;
        let per_mode = distance.broadcast_mul(&weights)?.mean(D::Minus1)?;
        let best = per_mode.min(D::Minus1)?;
        let target = per_mode.argmin(D::Minus1)?;
        let log_probs = candle_nn::ops::log_softmax(&logits, D::Minus1)?;
        let picked = log_probs.reshape((bs * a, k))?.gather(&target.reshape((bs * a, 1))?, 1)?.reshape((bs, a))?;
        let scored = Self::scored(b)?;
        let regression = masked_mean(&best.flatten_all()?, &scored.flatten_all()?)?;
        let classification = masked_mean(&picked.neg()?.flatten_all()?, &scored.flatten_all()?)?;
        regression + classification
    }
}

/// Mean of `values` where `mask` is 1 (0 when nothing is masked in).
fn masked_mean(values: &Tensor, mask: &Tensor) -> Result<Tensor> {
    (values.mul(mask)?.sum_all()? / (mask.sum_all()? + 1e-9)?)?.to_dtype(DType::F32)
}
