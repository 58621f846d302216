//! The denoiser (paper Sec. III-E; LED's core): predicts the noise in a noisy future trajectory,
//! conditioned on the diffusion step and the context C (agent, map and type features). Its layers
//! are LED's "concat-squash" linears, out = W·x ⊙ σ(G·c) + B·c, with c = [C, β, sin β, cos β]
//! (LED conditions on β_t itself). Widths are chosen for a CPU (LED: 512/256/128).

use super::blocks::{Kernel, Linear, apply, contiguous_f32, linear, linear_no_bias, wide};
use candle_core::{CpuStorage, D, DType, Layout, Result, Shape, Tensor};
use candle_nn::VarBuilder;

/// The step's features beside C: β, sin β and cos β.
const STEP_FEATURES: usize = 3;

struct Squash {
    layer: Linear,
    gate: Linear,
    shift: Linear,
    /// A loaded checkpoint's bias of `layer`, for the one-pass form of [`Squash::forward`].
    bias: Option<Vec<f32>>,
}

impl Squash {
    fn new(input: usize, output: usize, context: usize, vb: VarBuilder) -> Result<Squash> {
        let c = context + STEP_FEATURES;
        let layer = linear(input, output, vb.pp("layer"))?;
        let bias = if layer.weight().track_op() { None } else { layer.bias().map(Tensor::to_vec1).transpose()? };
        Ok(Squash { layer, gate: linear(c, output, vb.pp("gate"))?, shift: linear_no_bias(c, output, vb.pp("shift"))?, bias })
    }

    /// The gate σ(G·c) and the shift B·c [S, n, 1, out] for `context` [n, ctx] at the steps
    /// whose features are `step` [S, n, 3]. They depend on the agent and the step only, so they
    /// are shared by the agent's K modes.
    fn condition(&self, context: &Tensor, step: &Tensor) -> Result<(Tensor, Tensor)> {
        let (s, n, _) = step.dims3()?;
        let part = |layer: &Linear| -> Result<Tensor> {
            let w = layer.weight();
            let out = if w.track_op() {
                // Training: one matmul over c = [C, φ(β)] for every step's rows.
                let c = Tensor::cat(&[&context.unsqueeze(0)?.broadcast_as((s, n, context.dim(1)?))?, step], D::Minus1)?;
                apply(layer, &c)?
            } else {
                // A loaded checkpoint: G·c = G_C·C + G_β·φ(β), C's share projected once for all
                // the steps (the same function in another order of summation, so not in
                // training, whose runs repeat bit for bit).
                let ctx = context.dim(1)?;
                let (own, of_step) = (layer.columns(0, ctx, true)?, layer.columns(ctx, STEP_FEATURES, false)?);
                apply(&of_step, step)?.broadcast_add(&apply(&own, context)?)?
            };
            out.reshape((s, n, 1, ()))
        };
        Ok((candle_nn::ops::sigmoid(&part(&self.gate)?)?, part(&self.shift)?))
    }

    /// `x` [n, K, input] with one step's gate and shift [n, 1, out] → [n, K, out], through a ReLU
    /// where `relu`. For a loaded checkpoint, all but the matmul run as one pass ([`Squashed`]).
    fn forward(&self, x: &Tensor, gate: &Tensor, shift: &Tensor, relu: bool) -> Result<Tensor> {
        if let Some(bias) = &self.bias
            && !x.track_op()
            && x.device().is_cpu()
            && x.dtype() == DType::F32
        {
            let (n, k, input) = x.dims3()?;
            let y = x.reshape((n * k, input))?.matmul(&self.layer.transposed()?)?;
            return y.apply_op3_no_bwd(gate, shift, &Squashed { bias, modes: k, relu })?.reshape((n, k, ()));
        }
        let out = apply(&self.layer, x)?.broadcast_mul(gate)?.broadcast_add(shift)?;
        if relu { out.relu() } else { Ok(out) }
    }
}

/// A concat-squash layer after its matmul, in one pass: W·x [n · K, out], gate and shift
/// [n, 1, out] → ReLU?((W·x + b) ⊙ gate + shift). No backward pass.
struct Squashed<'a> {
    bias: &'a [f32],
    /// The rows of an agent (its modes), which share its gate and shift.
    modes: usize,
    relu: bool,
}

/// [`Squashed`] over its rows.
struct SquashedRows<'a> {
    op: &'a Squashed<'a>,
    y: &'a [f32],
    gate: &'a [f32],
    shift: &'a [f32],
}

impl Kernel for SquashedRows<'_> {
    type Output = Vec<f32>;

    #[inline(always)]
    fn run(self) -> Vec<f32> {
        let Squashed { bias, modes, relu } = *self.op;
        let width = bias.len();
        let mut out = vec![0f32; self.y.len()];
        for (r, (row, y)) in out.chunks_exact_mut(width).zip(self.y.chunks_exact(width)).enumerate() {
            let agent = r / modes;
            let (gate, shift) = (&self.gate[agent * width..][..width], &self.shift[agent * width..][..width]);
            for i in 0..width {
                let v = (y[i] + bias[i]) * gate[i] + shift[i];
                row[i] = if relu { v.max(0.0) } else { v };
            }
        }
        out
    }
}

impl candle_core::CustomOp3 for Squashed<'_> {
    fn name(&self) -> &'static str {
        "concat-squash"
    }

    fn cpu_fwd(
        &self,
        y: &CpuStorage,
        y_layout: &Layout,
        gate: &CpuStorage,
        gate_layout: &Layout,
        shift: &CpuStorage,
        shift_layout: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let slice = |s, l| contiguous_f32(self.name(), s, l);
        let (y, gate, shift) = (slice(y, y_layout)?, slice(gate, gate_layout)?, slice(shift, shift_layout)?);
        let rows = y.len() / self.bias.len();
        let out = wide(SquashedRows { op: self, y, gate, shift });
        Ok((CpuStorage::F32(out), Shape::from((rows, self.bias.len()))))
    }
}

/// Every layer's gates and shifts for a run of steps, made by [`Denoiser::condition`] before the
/// steps run rather than at each step.
pub struct Conditioning {
    /// Per layer: gate and shift [S, n, 1, out].
    layers: Vec<(Tensor, Tensor)>,
}

pub struct Denoiser {
    layers: Vec<Squash>,
}

impl Denoiser {
    /// `values` = T_f · 2, `context` = the width of C, `depth` ≥ 2 layers.
    pub fn new(values: usize, hidden: usize, context: usize, depth: usize, vb: VarBuilder) -> Result<Denoiser> {
        let depth = depth.max(2);
        let layers = (0..depth)
            .map(|i| {
                let input = if i == 0 { values } else { hidden };
                let output = if i + 1 == depth { values } else { hidden };
                Squash::new(input, output, context, vb.pp(format!("squash{i}")))
            })
            .collect::<Result<_>>()?;
        Ok(Denoiser { layers })
    }

    /// The conditioning on `context` [n, ctx] of S steps with betas `betas` [S, n].
    pub fn condition(&self, context: &Tensor, betas: &Tensor) -> Result<Conditioning> {
        let beta = betas.unsqueeze(D::Minus1)?;
        let step = Tensor::cat(&[&beta, &beta.sin()?, &beta.cos()?], D::Minus1)?;
        Ok(Conditioning { layers: self.layers.iter().map(|l| l.condition(context, &step)).collect::<Result<_>>()? })
    }

    /// Noise for `y` [n, K, values] at step `s` (0-based) of those `conditioning` was made for.
    pub fn forward(&self, y: &Tensor, conditioning: &Conditioning, s: usize) -> Result<Tensor> {
        let mut x = y.clone();
        let last = self.layers.len() - 1;
        for (i, (layer, (gate, shift))) in self.layers.iter().zip(&conditioning.layers).enumerate() {
            x = layer.forward(&x, &gate.get(s)?, &shift.get(s)?, i < last)?;
        }
        Ok(x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device, Module};
    use candle_nn::VarMap;

    #[test]
    fn the_conditioning_made_before_the_steps_gives_the_concat_squash_layers_of_every_step() {
        let varmap = VarMap::new();
        let cpu = &Device::Cpu;
        let trained = Denoiser::new(6, 16, 8, 3, VarBuilder::from_varmap(&varmap, DType::F32, cpu)).unwrap();
        // The same weights as plain tensors, as a checkpoint loads them (the other path).
        let served = Denoiser::new(6, 16, 8, 3, super::super::blocks::served(&varmap)).unwrap();
        assert!(served.layers.iter().all(|l| l.bias.is_some()) && trained.layers.iter().all(|l| l.bias.is_none()));
        let (n, k) = (5, 4);
        let context = Tensor::randn(0f32, 1.0, (n, 8), cpu).unwrap();
        let y = Tensor::randn(0f32, 1.0, (n, k, 6), cpu).unwrap();
        let betas = Tensor::new(&[[0.05f32, 0.01, 0.3, 0.001, 0.02], [0.0001, 0.04, 0.2, 0.5, 0.03]], cpu).unwrap();
        for denoiser in [&trained, &served] {
            let conditioning = denoiser.condition(&context, &betas).unwrap();
            for s in 0..2 {
                // LED's layer as written: c = [C, β, sin β, cos β], out = W·x ⊙ σ(G·c) + B·c.
                let beta = betas.get(s).unwrap().unsqueeze(1).unwrap();
                let c = Tensor::cat(&[&context, &beta, &beta.sin().unwrap(), &beta.cos().unwrap()], 1).unwrap();
                let mut want = y.clone();
                for (i, layer) in denoiser.layers.iter().enumerate() {
                    let gate = candle_nn::ops::sigmoid(&layer.gate.forward(&c).unwrap()).unwrap().unsqueeze(1).unwrap();
                    let shift = layer.shift.forward(&c).unwrap().unsqueeze(1).unwrap();
                    want = apply(&layer.layer, &want).unwrap().broadcast_mul(&gate).unwrap().broadcast_add(&shift).unwrap();
                    if i + 1 < denoiser.layers.len() {
                        want = want.relu().unwrap();
                    }
                }
                let got = denoiser.forward(&y, &conditioning, s).unwrap();
                let gap = (got - want).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
                assert!(gap < 1e-5, "step {s}: {gap}");
            }
        }
    }
}
