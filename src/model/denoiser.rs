//! The denoiser (paper Sec. III-E; LED's core): predicts the noise in a noisy future trajectory,
//! conditioned on the diffusion step and the context C (agent, map and type features). Its layers
//! are LED's "concat-squash" linears, out = W·x ⊙ σ(G·c) + B·c, with c = [C, β, sin β, cos β]
//! (LED conditions on β_t itself). Widths are chosen for a CPU (LED: 512/256/128).

use super::blocks::{apply, linear, linear_no_bias};
use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Linear, VarBuilder};

struct Squash {
    layer: Linear,
    gate: Linear,
    shift: Linear,
}

impl Squash {
    fn new(input: usize, output: usize, context: usize, vb: VarBuilder) -> Result<Squash> {
        Ok(Squash {
            layer: linear(input, output, vb.pp("layer"))?,
            gate: linear(context, output, vb.pp("gate"))?,
            shift: linear_no_bias(context, output, vb.pp("shift"))?,
        })
    }

    /// `x` [n, K, input], `c` [n, context] → [n, K, output]. The gate and shift depend on the
    /// agent and the step only, so they are computed once per agent and shared by its K modes.
    fn forward(&self, x: &Tensor, c: &Tensor) -> Result<Tensor> {
        let gate = candle_nn::ops::sigmoid(&self.gate.forward(c)?)?.unsqueeze(1)?;
        let shift = self.shift.forward(c)?.unsqueeze(1)?;
        apply(&self.layer, x)?.broadcast_mul(&gate)?.broadcast_add(&shift)
    }
}

pub struct Denoiser {
    layers: Vec<Squash>,
}

impl Denoiser {
    /// `values` = T_f · 2, `context` = the width of C, `depth` ≥ 2 layers.
    pub fn new(values: usize, hidden: usize, context: usize, depth: usize, vb: VarBuilder) -> Result<Denoiser> {
        let c = context + 3;
        let depth = depth.max(2);
        let layers = (0..depth)
            .map(|i| {
                let input = if i == 0 { values } else { hidden };
                let output = if i + 1 == depth { values } else { hidden };
                Squash::new(input, output, c, vb.pp(format!("squash{i}")))
            })
            .collect::<Result<_>>()?;
        Ok(Denoiser { layers })
    }

    /// Noise for `y` [n, K, values] at steps with betas `beta` [n], context `context` [n, ctx].
    pub fn forward(&self, y: &Tensor, beta: &Tensor, context: &Tensor) -> Result<Tensor> {
        let beta = beta.unsqueeze(1)?;
        let c = Tensor::cat(&[context, &beta, &beta.sin()?, &beta.cos()?], D::Minus1)?;
        let mut x = y.clone();
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(&x, &c)?;
            if i + 1 < self.layers.len() {
                x = x.relu()?;
            }
        }
        Ok(x)
    }
}
