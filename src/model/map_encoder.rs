//! The dual map encoder (paper Sec. III-C, Eq. (3)–(4)): soft polylines (painted lines that may be
//! crossed) and hard polylines (obstacles that may not) are encoded by separate two-layer MLPs;
//! the agent features then attend to the soft polylines and, with the result, to the hard ones,
//! each step with a residual. Padded polylines are masked; with none at all a step adds zero.

use super::blocks::{Attention, Mlp};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// Metres to unit size.
const SCALE: f64 = 0.1;

pub struct MapEncoder {
    soft: Mlp,
    hard: Mlp,
    to_soft: Attention,
    to_hard: Attention,
}

impl MapEncoder {
    pub fn new(points: usize, dim: usize, heads: usize, vb: VarBuilder) -> Result<MapEncoder> {
        Ok(MapEncoder {
            soft: Mlp::new(points * 2, dim, dim, vb.pp("soft_mlp"))?,
            hard: Mlp::new(points * 2, dim, dim, vb.pp("hard_mlp"))?,
            to_soft: Attention::new(dim, heads, vb.pp("soft_attention"))?,
            to_hard: Attention::new(dim, heads, vb.pp("hard_attention"))?,
        })
    }

    /// `agents` [b, a, dim], polylines [b, s, points·2] with masks [b, s] → [b, a, dim].
    pub fn forward(
        &self,
        agents: &Tensor,
        soft: &Tensor,
        soft_mask: &Tensor,
        hard: &Tensor,
        hard_mask: &Tensor,
    ) -> Result<Tensor> {
        let soft = self.soft.forward(&(soft * SCALE)?)?;
        let hard = self.hard.forward(&(hard * SCALE)?)?;
        let with_soft = (agents + self.to_soft.forward(agents, &soft, soft_mask)?)?;
        &with_soft + self.to_hard.forward(&with_soft, &hard, hard_mask)?
    }
}
