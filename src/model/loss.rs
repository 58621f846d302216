//! The two training stages' losses (paper Sec. III-E, after LED's): stage 1 the denoiser's
//! noise-prediction error, stage 2 LED's distance and uncertainty terms on the leapfrog output
//! plus the paper's cross-entropy of the mode probabilities.

use super::batch::Batch;
use super::frame::Present;
use super::{LossWeights, ParkDiffusion, Y_SCALE};
use candle_core::{D, DType, Result, Tensor};

impl ParkDiffusion {
    /// Agents scored in training: real, with a wholly known future [b, a] (1 or 0).
    fn scored(b: &Batch) -> Result<Tensor> {
        let t = b.target_mask.dim(2)? as f64;
        let full = b.target_mask.sum(2)?.ge(t - 0.5)?.to_dtype(DType::F32)?;
        full.mul(&b.agent_mask)
    }

    /// How many agents of `b` the losses average over.
    pub fn scored_agents(b: &Batch) -> Result<f64> {
        Ok(Self::scored(b)?.sum_all()?.to_scalar::<f32>()? as f64)
    }

    /// The ground truth relative to each agent's current position [b, a, T_f, 2], in the model's
    /// frame.
    fn truth(b: &Batch, present: &Present) -> Result<Tensor> {
        present.turn(&b.target.broadcast_sub(&present.position.unsqueeze(2)?)?, false)
    }

    /// Stage 1: the denoiser's noise-prediction error on noised ground truth at random steps
    /// (mean squared error over the scored agents). `t` and `noise` come from the caller's seeded
    /// generator: `t` [b·a] step indices, `noise` [b·a, T_f·2].
    pub fn denoising_loss(&self, b: &Batch, t: &[usize], noise: &Tensor) -> Result<Tensor> {
        let context = self.denoiser_context(b)?;
        let (bs, a, tf, _) = b.target.dims4()?;
        let n = bs * a;
        let y0 = (Self::truth(b, &self.present(b)?)?.reshape((n, tf * 2))? * Y_SCALE)?;
        let pick = |f: &dyn Fn(usize) -> f64| -> Result<Tensor> {
            Tensor::from_vec(t.iter().map(|&s| f(s) as f32).collect::<Vec<f32>>(), (n, 1), y0.device())
        };
        let keep = pick(&|s| self.schedule.alpha_bars[s].sqrt())?;
        let spread = pick(&|s| (1.0 - self.schedule.alpha_bars[s]).sqrt())?;
        let noisy = (y0.broadcast_mul(&keep)? + noise.broadcast_mul(&spread)?)?;
        let betas = pick(&|s| self.schedule.betas[s])?.reshape((1, n))?;
        let conditioning = self.denoiser.condition(&context.reshape((n, ()))?, &betas)?;
        let predicted = self.denoiser.forward(&noisy.unsqueeze(1)?, &conditioning, 0)?.squeeze(1)?;
        let per_agent = (predicted - noise)?.sqr()?.mean(1)?;
        masked_mean(&per_agent, &Self::scored(b)?.flatten_all()?)
    }

    /// Stage 2 (denoiser frozen by the caller), LED's loss plus the paper's cross-entropy:
    /// `distance` × the smallest over K of the step-weighted mean distance to the ground truth
    /// (weights `steps`, LED's from 2.0 at the first step down to 0.1 at the last), `variance` × the uncertainty
    /// term exp(−logvar)·d̄ + logvar (d̄ the mean distance over modes and steps), and
    /// `probability` × the cross-entropy of the mode probabilities against the best mode.
    pub fn proposal_loss(&self, b: &Batch, weights: &LossWeights) -> Result<Tensor> {
        let (context, denoiser_context) = self.contexts(b)?;
        // The denoiser's own context is frozen with it: nothing to learn behind it, so the
        // backward pass stops there (a shared context is trained here, through the denoiser).
        let denoiser_context = if self.denoiser_context.is_some() { denoiser_context.detach() } else { denoiser_context };
        let present = self.present(b)?;
        let proposal = self.propose(&present, &context)?;
        let refined = self.refine(&proposal.candidates, &denoiser_context, self.config.architecture.leapfrog_steps)?;
        let (bs, a, k, t, _) = refined.dims5()?;
        let truth = Self::truth(b, &present)?.unsqueeze(2)?;
        let distance = (refined.broadcast_sub(&truth)?.sqr()?.sum(D::Minus1)? + 1e-9)?.sqrt()?;
        let [first, last] = weights.steps;
        let w: Vec<f32> = (0..t).map(|i| (first + (last - first) * i as f64 / (t - 1).max(1) as f64) as f32).collect();
        let steps = Tensor::from_vec(w, t, refined.device())?;
        let per_mode = distance.broadcast_mul(&steps)?.mean(D::Minus1)?;
        let best = per_mode.min(D::Minus1)?;
        let target = per_mode.argmin(D::Minus1)?;
        let log_probs = candle_nn::ops::log_softmax(&proposal.logits, D::Minus1)?;
        let picked = log_probs.reshape((bs * a, k))?.gather(&target.reshape((bs * a, 1))?, 1)?.reshape((bs, a))?;
        let spread = distance.mean(D::Minus1)?.mean(D::Minus1)?;
        let logvar = &proposal.log_variance;
        let uncertainty = (logvar.neg()?.exp()?.mul(&spread)? + logvar)?;
        let scored = Self::scored(b)?.flatten_all()?;
        let term = |x: &Tensor, weight: f64| masked_mean(&x.flatten_all()?, &scored)? * weight;
        (term(&best, weights.distance)? + term(&uncertainty, weights.variance)?)? + term(&picked.neg()?, weights.probability)?
    }
}

/// Mean of `values` where `mask` is 1 (0 when nothing is masked in).
fn masked_mean(values: &Tensor, mask: &Tensor) -> Result<Tensor> {
    (values.mul(mask)?.sum_all()? / (mask.sum_all()? + 1e-9)?)?.to_dtype(DType::F32)
}
