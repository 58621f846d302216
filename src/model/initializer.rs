//! The leapfrog initializer (paper Sec. III-C/E, after LED's): from the combined feature f_c it
//! estimates, per agent, a mean sequence μ (T_f × 2), one log-variance and K raw samples S_k, and
//! forms the K candidates as LED does,
//!
//!   Y_k = μ + exp(logvar / 2) · S_k / std_K(S),
//!
//! with std_K(S) the spread of the raw samples over the K modes, averaged over steps and
//! coordinates. With the kinematic layers the candidates are control sequences u that those
//! layers integrate (the paper's change); without them (the vanilla ablation) they are position
//! offsets, as in LED. A linear head gives a logit per mode for the probability branch (the
//! paper's addition).

use super::blocks::{Linear, Mlp, apply, linear};
use candle_core::{D, Result, Tensor};
use candle_nn::VarBuilder;

pub struct Initializer {
    mean: Mlp,
    variance: Mlp,
    samples: Mlp,
    probability: Linear,
    modes: usize,
    future: usize,
}

/// What the initializer proposes for every agent.
pub struct Proposal {
    /// The K candidates [b, a, K, T_f, 2].
    pub candidates: Tensor,
    /// The log-variance [b, a].
    pub log_variance: Tensor,
    /// The mode logits [b, a, K].
    pub logits: Tensor,
}

impl Initializer {
    pub fn new(dim: usize, hidden: usize, modes: usize, future: usize, vb: VarBuilder) -> Result<Initializer> {
        Ok(Initializer {
            mean: Mlp::new(dim, hidden, future * 2, vb.pp("mean"))?,
            variance: Mlp::new(dim, hidden / 2, 1, vb.pp("variance"))?,
            samples: Mlp::new(dim, hidden, modes * future * 2, vb.pp("samples"))?,
            probability: linear(dim, modes, vb.pp("probability"))?,
            modes,
            future,
        })
    }

    /// `features` [b, a, dim] → the agents' proposals.
    pub fn forward(&self, features: &Tensor) -> Result<Proposal> {
        let (b, a, _) = features.dims3()?;
        let (k, t) = (self.modes, self.future);
        let mean = self.mean.forward(features)?.reshape((b, a, 1, t, 2))?;
        let log_variance = self.variance.forward(features)?.reshape((b, a))?;
        let raw = self.samples.forward(features)?.reshape((b, a, k, t, 2))?;
        // The spread over K (one number per agent); with a single mode there is none to take.
        let spread = if k > 1 {
            let centred = raw.broadcast_sub(&raw.mean_keepdim(2)?)?;
            let std = ((centred.sqr()?.sum_keepdim(2)? / (k - 1) as f64)? + 1e-12)?.sqrt()?;
            (std.mean_keepdim(D::Minus1)?.mean_keepdim(D::Minus2)? + 1e-6)?
        } else {
            raw.ones_like()?.narrow(3, 0, 1)?.narrow(4, 0, 1)?
        };
        let scale = (log_variance.clone() / 2.0)?.exp()?.reshape((b, a, 1, 1, 1))?;
        let candidates = mean.broadcast_add(&raw.broadcast_div(&spread)?.broadcast_mul(&scale)?)?;
        Ok(Proposal { candidates, log_variance, logits: apply(&self.probability, features)? })
    }
}
