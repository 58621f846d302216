//! ParkDiffusion (paper Sec. III), one module per part of the paper: [`agent_encoder`],
//! [`map_encoder`] (dual, soft and hard), [`type_embedding`], [`initializer`] (leapfrog), the
//! [`kinematics`] layers and the [`denoiser`] with its [`schedule`]; the two stages' losses are
//! in `loss`. One struct serves training (built from a `VarMap`) and inference (from
//! safetensors); the names given to `vb.pp` are the checkpoint keys. Knows nothing of files or
//! HTTP.
//!
//! Context C = type-modulated, map-fused agent features ([`context`]). LED gives the denoiser a
//! context encoder of its own, trained with it in stage 1 and frozen with it in stage 2
//! ([`DenoiserContext::Own`]); [`DenoiserContext::Shared`] computes one context per scene for both
//! (cheaper on a CPU, where the context dominates the cost, but stage 2 then changes what the
//! frozen denoiser sees). Trajectories are positions relative to each agent's current position,
//! in the ego's axes or (with `agent_frame`) the agent's own ([`frame`]), turned back into the
//! ego frame at the end; scaled by [`Y_SCALE`] inside the diffusion. The agent encoder's GRU is
//! in [`gru`].

pub mod agent_encoder;
pub mod attention;
pub mod batch;
pub mod blocks;
pub mod context;
pub mod denoiser;
pub mod frame;
pub mod gru;
pub mod initializer;
pub mod kinematics;
mod loss;
pub mod map_encoder;
pub mod predictor;
pub mod schedule;
pub mod type_embedding;

use crate::sample::SampleConfig;
use crate::scene::Class;
use batch::Batch;
use candle_core::{D, Result, Tensor};
use candle_nn::VarBuilder;
use context::{ContextEncoder, ContextInput};
use denoiser::Denoiser;
pub use frame::PedestrianAxis;
use frame::Present;
use initializer::Initializer;
use kinematics::Kinematics;
pub use map_encoder::MapView;
use schedule::Schedule;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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

/// Which context the denoiser is conditioned on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DenoiserContext {
    /// Its own encoder, trained in stage 1 and frozen in stage 2 (LED).
    Own,
    /// The initializer's encoder, computed once per scene and trained in both stages.
    Shared,
}

/// The whole architecture: every width, depth, head count, K and the diffusion schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Architecture {
    pub components: Components,
    pub denoiser_context: DenoiserContext,
    /// Trajectories inside the model in each agent's own frame (origin at its current position,
    /// x along its heading) rather than in the ego's (origin at the agent, axes the ego's).
    pub agent_frame: bool,
    pub pedestrian_axis: PedestrianAxis,
    /// The polylines each agent attends to: the whole scene's or its nearest.
    pub map_view: MapView,
    /// Model width.
    pub dim: usize,
    pub heads: usize,
    /// Transformer encoder layers of the agent encoder.
    pub encoder_layers: usize,
    /// Width of the initializer's and the denoiser's hidden layers.
    pub hidden: usize,
    /// Concat-squash layers of the denoiser (at least 2).
    pub denoiser_layers: usize,
    /// Width of the pedestrians' neural ODE.
    pub ode_hidden: usize,
    /// K, the number of modes (an inference-time setting up to this trained value).
    pub modes: usize,
    pub diffusion_steps: usize,
    pub beta_start: f64,
    pub beta_end: f64,
    /// Leapfrog: the initializer stands in for step τ; τ denoising steps follow in training.
    pub leapfrog_steps: usize,
    /// Denoising steps at inference (τ' ≤ τ: the initializer then stands in for step τ'),
    /// chosen on the validation split once the model is trained.
    pub inference_steps: usize,
    /// Temperatures of the mode probabilities per class (p_k ∝ p_k^(1/T)), fitted on the
    /// validation split once the model is trained; a class not named keeps the trained ones.
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub temperatures: BTreeMap<Class, f64>,
}

impl Default for Architecture {
    fn default() -> Architecture {
        Architecture {
            components: Components { map: true, types: true, kinematics: true },
            denoiser_context: DenoiserContext::Own,
            agent_frame: false,
            pedestrian_axis: PedestrianAxis::Heading,
            map_view: MapView::Scene,
            dim: 64,
            heads: 4,
            encoder_layers: 2,
            hidden: 128,
            denoiser_layers: 3,
            ode_hidden: 32,
            modes: 6,
            diffusion_steps: 100,
            beta_start: 1e-4,
            beta_end: 5e-2,
            leapfrog_steps: 5,
            inference_steps: 5,
            temperatures: BTreeMap::new(),
        }
    }
}

impl Architecture {
    /// Refuses what no model can be built or run with, naming the field.
    pub fn check(&self) -> crate::Result<()> {
        let fail = |what: String| Err(crate::Error::Invalid(format!("model configuration: {what}")));
        if self.dim == 0 || self.heads == 0 || !self.dim.is_multiple_of(self.heads) {
            return fail(format!("dim {} must be a positive multiple of heads {}", self.dim, self.heads));
        }
        if self.denoiser_layers < 2 || self.modes == 0 || self.hidden == 0 || self.ode_hidden == 0 {
            return fail("denoiser_layers must be at least 2, and modes, hidden and ode_hidden positive".into());
        }
        if self.map_view == MapView::Local(0) {
            return fail("map_view: a local view needs at least one polyline of each kind".into());
        }
        let within = |steps: usize| (1..=self.diffusion_steps).contains(&steps);
        if !within(self.leapfrog_steps) || !within(self.inference_steps) {
            return fail(format!(
                "leapfrog_steps {} and inference_steps {} must lie in 1..={} (diffusion_steps)",
                self.leapfrog_steps, self.inference_steps, self.diffusion_steps
            ));
        }
        if let Some((class, t)) = self.temperatures.iter().find(|(_, t)| !(t.is_finite() && **t > 0.0)) {
            return fail(format!("temperatures.{}: {t} is not a positive number", class.name()));
        }
        Ok(())
    }
}

/// A model's configuration (`config.json` of a checkpoint): the samples it reads and its
/// architecture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Config {
    pub sample: SampleConfig,
    pub architecture: Architecture,
}

impl Config {
    pub fn new(sample: SampleConfig) -> Config {
        Config { sample, architecture: Architecture::default() }
    }
}

/// The weights of the stage-2 loss (LED's, plus the paper's cross-entropy).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LossWeights {
    /// The min-over-K step-weighted distance (LED: 50).
    pub distance: f64,
    /// The weight of that distance at the first future step and at the last, linear between
    /// (LED: 2.0 and 0.1, most on the near future). The best mode is the one nearest under them.
    pub steps: [f64; 2],
    /// The uncertainty term exp(−logvar)·d̄ + logvar (LED: 1).
    pub variance: f64,
    /// The cross-entropy of the mode probabilities against the best mode.
    pub probability: f64,
}

impl Default for LossWeights {
    fn default() -> LossWeights {
        LossWeights { distance: 50.0, steps: [2.0, 0.1], variance: 1.0, probability: 1.0 }
    }
}

pub struct ParkDiffusion {
    pub config: Config,
    context: ContextEncoder,
    /// The denoiser's own context encoder ([`DenoiserContext::Own`]).
    denoiser_context: Option<ContextEncoder>,
    initializer: Initializer,
    kinematics: Option<Kinematics>,
    denoiser: Denoiser,
    schedule: Schedule,
    /// Where the weights live, as the VarBuilder gave them; batches are made there.
    device: candle_core::Device,
}

/// Per agent of a batch: K trajectories (ego frame) [b, a, K, T_f, 2] and probabilities [b, a, K].
pub struct Output {
    pub trajectories: Tensor,
    pub probabilities: Tensor,
}

impl ParkDiffusion {
    pub fn new(config: Config, vb: VarBuilder) -> Result<ParkDiffusion> {
        let (s, m) = (&config.sample, &config.architecture);
        let (dim, hidden, values) = (m.dim, m.hidden, s.future * 2);
        let own = m.denoiser_context == DenoiserContext::Own;
        Ok(ParkDiffusion {
            context: ContextEncoder::new(&config, vb.clone())?,
            denoiser_context: own.then(|| ContextEncoder::new(&config, vb.pp("denoiser").pp("context"))).transpose()?,
            initializer: Initializer::new(dim, hidden, m.modes, s.future, vb.pp("initializer"))?,
            kinematics: m.components.kinematics.then(|| Kinematics::new(m.ode_hidden, s.dt, vb.pp("kinematics"))).transpose()?,
            denoiser: Denoiser::new(values, hidden, dim, m.denoiser_layers, vb.pp("denoiser"))?,
            schedule: Schedule::linear(m.diffusion_steps, m.beta_start, m.beta_end),
            device: vb.device().clone(),
            config,
        })
    }

    pub fn device(&self) -> &candle_core::Device {
        &self.device
    }

    /// The contexts [b, a, dim] of the initializer and of the denoiser (the same tensor when
    /// shared).
    pub fn contexts(&self, b: &Batch) -> Result<(Tensor, Tensor)> {
        let input = ContextInput::new(b, &self.config.architecture)?;
        let own = self.context.forward(b, &input)?;
        let denoiser = self.denoiser_context.as_ref().map(|c| c.forward(b, &input)).transpose()?;
        Ok((own.clone(), denoiser.unwrap_or(own)))
    }

    /// The denoiser's context [b, a, dim].
    pub fn denoiser_context(&self, b: &Batch) -> Result<Tensor> {
        let input = ContextInput::new(b, &self.config.architecture)?;
        self.denoiser_context.as_ref().unwrap_or(&self.context).forward(b, &input)
    }

    /// Whether training stage `stage` (1 or 2) updates the weight named `name`: stage 1 the
    /// denoiser with its context, stage 2 everything else (the denoiser, and its own context,
    /// stay frozen).
    pub fn trains(&self, name: &str, stage: u8) -> bool {
        let denoiser = name.starts_with("denoiser.");
        let shared_context = self.denoiser_context.is_none() && ContextEncoder::owns(name);
        match stage {
            1 => denoiser || shared_context,
            _ => !denoiser,
        }
    }

    /// Every agent's current state and frame for batch `b`.
    pub fn present(&self, b: &Batch) -> Result<Present> {
        let a = &self.config.architecture;
        Present::new(b, self.config.sample.history, a.agent_frame, a.pedestrian_axis)
    }

    /// The initializer's proposal, its K candidates turned into relative positions
    /// [b, a, K, T_f, 2] by the kinematic layers (when on). The neural ODE, a step after step
    /// loop, runs for the pedestrians' rows only.
    pub fn propose(&self, present: &Present, context: &Tensor) -> Result<initializer::Proposal> {
        let proposal = self.initializer.forward(context)?;
        let Some(kin) = &self.kinematics else { return Ok(proposal) };
        let (bs, a, k, t, _) = proposal.candidates.dims5()?;
        let u = proposal.candidates.reshape((bs * a, k, t, 2))?;
        let mass = kin.point_mass(&u, &present.velocity.reshape((bs * a, 2))?)?;
        let walk = |rows: &Tensor| kin.pedestrian(&u.index_select(rows, 0)?);
        let candidates = with_rows(&mass, &present.walking, walk)?.reshape((bs, a, k, t, 2))?;
        Ok(initializer::Proposal { candidates, ..proposal })
    }

    /// With kinematics, the refined point-mass trajectories held to ||a|| ≤ μg once more.
    fn bounded(&self, present: &Present, y: Tensor) -> Result<Tensor> {
        if self.kinematics.is_none() {
            return Ok(y);
        }
        let (bs, a, k, t, _) = y.dims5()?;
        let flat = y.reshape((bs * a, k, t, 2))?;
        let mass = kinematics::clamp_acceleration(&flat, &present.velocity.reshape((bs * a, 2))?, self.config.sample.dt)?;
        let as_refined = |rows: &Tensor| flat.index_select(rows, 0);
        with_rows(&mass, &present.walking, as_refined)?.reshape((bs, a, k, t, 2))
    }

    /// Leapfrog refinement: `y` (relative positions [b, a, K, T_f, 2]) stands in for the sample at
    /// step `steps`, and the last `steps` reverse steps run (deterministically: no noise added;
    /// none at all for 0 steps, which leaves the initializer's proposal).
    pub fn refine(&self, y: &Tensor, context: &Tensor, steps: usize) -> Result<Tensor> {
        let (bs, a, k, t, _) = y.dims5()?;
        let n = bs * a;
        let order: Vec<usize> = (0..steps.min(self.schedule.len())).rev().collect();
        if order.is_empty() {
            return Ok(y.clone());
        }
        let betas: Vec<f32> = order.iter().flat_map(|&step| std::iter::repeat_n(self.schedule.betas[step] as f32, n)).collect();
        let conditioning =
            self.denoiser.condition(&context.reshape((n, ()))?, &Tensor::from_vec(betas, (order.len(), n), y.device())?)?;
        let mut x = (y.reshape((n, k, t * 2))? * Y_SCALE)?;
        for (s, &step) in order.iter().enumerate() {
            let (beta, alpha, alpha_bar) =
                (self.schedule.betas[step], self.schedule.alphas[step], self.schedule.alpha_bars[step]);
            let eps = self.denoiser.forward(&x, &conditioning, s)?;
            x = ((x - (eps * (beta / (1.0 - alpha_bar).sqrt()))?)? / alpha.sqrt())?;
        }
        (x / Y_SCALE)?.reshape((bs, a, k, t, 2))
    }

    /// K trajectories and probabilities for every agent of the batch, with `steps` denoising
    /// steps (`inference_steps` by default).
    pub fn predict(&self, b: &Batch, steps: Option<usize>) -> Result<Output> {
        let (context, denoiser_context) = self.contexts(b)?;
        let present = self.present(b)?;
        let proposal = self.propose(&present, &context)?;
        let refined =
            self.refine(&proposal.candidates, &denoiser_context, steps.unwrap_or(self.config.architecture.inference_steps))?;
        let refined = present.turn(&self.bounded(&present, refined)?, true)?;
        let trajectories = refined.broadcast_add(&present.position.unsqueeze(2)?.unsqueeze(2)?)?;
        let logits = initializer::tempered(&proposal.logits, &b.types, &self.config.architecture.temperatures)?;
        Ok(Output { trajectories, probabilities: candle_nn::ops::softmax(&logits, D::Minus1)? })
    }
}

/// `base` [n, ..] with its rows `rows` replaced, in order, by those `replacement` makes for them
/// (given the rows as an index tensor; not called when there are none).
fn with_rows(base: &Tensor, rows: &[u32], replacement: impl FnOnce(&Tensor) -> Result<Tensor>) -> Result<Tensor> {
    if rows.is_empty() {
        return Ok(base.clone());
    }
    let (n, device) = (base.dim(0)?, base.device());
    let replaced = replacement(&Tensor::new(rows, device)?)?;
    let mut pick: Vec<u32> = (0..n as u32).collect();
    for (j, &r) in rows.iter().enumerate() {
        pick[r as usize] = (n + j) as u32;
    }
    Tensor::cat(&[base, &replaced], 0)?.index_select(&Tensor::from_vec(pick, n, device)?, 0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn a_loss_written_before_its_step_weights_were_stated_reads_leds() {
        let w: LossWeights = serde_json::from_str(r#"{"distance": 50.0, "variance": 1.0, "probability": 1.0}"#).unwrap();
        assert_eq!(w, LossWeights::default());
        assert_eq!(w.steps, [2.0, 0.1]);
    }

    #[test]
    fn with_rows_replaces_just_those_rows_in_order_and_skips_the_work_when_there_are_none() {
        let mass = Tensor::new(&[[0f32, 0.0], [1.0, 1.0], [2.0, 2.0]], &Device::Cpu).unwrap();
        let walk = |rows: &Tensor| {
            assert_eq!(rows.to_vec1::<u32>()?, [2, 0]);
            Tensor::new(&[[20f32, 20.0], [10.0, 10.0]], &Device::Cpu)
        };
        let out: Vec<Vec<f32>> = with_rows(&mass, &[2, 0], walk).unwrap().to_vec2().unwrap();
        assert_eq!(out, [[10.0, 10.0], [1.0, 1.0], [20.0, 20.0]]);
        let untouched = with_rows(&mass, &[], |_| panic!("no rows, no work")).unwrap();
        assert_eq!(untouched.to_vec2::<f32>().unwrap(), mass.to_vec2::<f32>().unwrap());
    }
}
