//! The leapfrog initializer (paper Sec. III-C/E; LED's initializer, changed as the paper says):
//! from the combined feature f_c it proposes, per agent, K control sequences u (T_f × 2) for the
//! kinematic layers — or, in the vanilla ablation, K position offsets directly — and a logit per
//! mode for the probability branch.

use super::blocks::{Mlp, apply};
use candle_core::{Result, Tensor};
use candle_nn::{Linear, VarBuilder, linear};

pub struct Initializer {
    proposals: Mlp,
    probability: Linear,
    modes: usize,
    future: usize,
}

impl Initializer {
    pub fn new(dim: usize, hidden: usize, modes: usize, future: usize, vb: VarBuilder) -> Result<Initializer> {
        Ok(Initializer {
            proposals: Mlp::new(dim, hidden, modes * future * 2, vb.pp("proposals"))?,
            probability: linear(dim, modes, vb.pp("probability"))?,
            modes,
            future,
        })
    }

    /// `features` [b, a, dim] → (proposals [b, a, K, T_f, 2], logits [b, a, K]).
    pub fn forward(&self, features: &Tensor) -> Result<(Tensor, Tensor)> {
        let (b, a, _) = features.dims3()?;
        let proposals = self.proposals.forward(features)?.reshape((b, a, self.modes, self.future, 2))?;
        Ok((proposals, apply(&self.probability, features)?))
    }
}
