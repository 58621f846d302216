//! Building blocks shared by the model's parts: the layers with the way each starts, linear layers
//! applied to any leading shape (as one 2-D matmul, which is what is fast on a CPU), a two-layer
//! MLP, a convolution over steps, a layer norm with a backward pass, a pre-norm transformer encoder layer (candle-nn has
//! none) and an exponential the compiler can vectorise.
//!
//! Every layer states its initialisation as a hint to the `VarBuilder`: matrices and kernels
//! uniform in ±1/√fan-in, biases uniform in ±0.05, embeddings standard normal, layer norms 1 and 0.
//! Training draws every weight from its hint with the run's seed (`train::init`).

use super::attention::Attention;
use candle_core::{CpuStorage, Layout, Module, Result, Shape, Tensor};
use candle_nn::{Embedding, Init, VarBuilder};

/// Uniform in ±1/√`fan_in` (the bound in f32, as the weights are).
pub(super) fn matrix(fan_in: usize) -> Init {
    let bound = (1.0 / (fan_in as f32).sqrt()) as f64;
    Init::Uniform { lo: -bound, up: bound }
}

pub(super) const BIAS: Init = Init::Uniform { lo: -0.05, up: 0.05 };

pub fn linear(input: usize, output: usize, vb: VarBuilder) -> Result<Linear> {
    let weight = vb.get_with_hints((output, input), "weight", matrix(input))?;
    Linear::new(weight, Some(vb.get_with_hints(output, "bias", BIAS)?))
}

pub fn linear_no_bias(input: usize, output: usize, vb: VarBuilder) -> Result<Linear> {
    Linear::new(vb.get_with_hints((output, input), "weight", matrix(input))?, None)
}

/// y = x·Wᵀ + b for `x` [n, in], W [out, in] (PyTorch's layout and checkpoint names, as in
/// candle-nn). Where W is not a variable (a loaded checkpoint) Wᵀ is also kept laid out in memory:
/// the matmul on it is faster than on the transposed view (for [25, 64]·[64, 192] 8.2 against
/// 12.5 µs), and the result is the same.
pub struct Linear {
    weight: Tensor,
    bias: Option<Tensor>,
    laid_out: Option<Tensor>,
}

impl Linear {
    pub fn new(weight: Tensor, bias: Option<Tensor>) -> Result<Linear> {
        let laid_out = if weight.track_op() { None } else { Some(weight.t()?.contiguous()?) };
        Ok(Linear { weight, bias, laid_out })
    }

    pub fn weight(&self) -> &Tensor {
        &self.weight
    }

    pub fn bias(&self) -> Option<&Tensor> {
        self.bias.as_ref()
    }

    /// Wᵀ [in, out]: the laid-out copy where there is one, else the transposed view.
    pub fn transposed(&self) -> Result<Tensor> {
        self.laid_out.clone().map_or_else(|| self.weight.t(), Ok)
    }

    /// The layers side by side, one matmul giving their outputs concatenated: for laid-out
    /// layers (a loaded checkpoint) that all have a bias, `None` otherwise.
    pub fn stacked(layers: &[&Linear]) -> Result<Option<Linear>> {
        let parts = layers.iter().map(|l| l.laid_out.as_ref().zip(l.bias.as_ref())).collect::<Option<Vec<_>>>();
        let Some((laid_out, bias)): Option<(Vec<_>, Vec<_>)> = parts.map(|p| p.into_iter().unzip()) else {
            return Ok(None);
        };
        let laid_out = Tensor::cat(&laid_out, 1)?;
        Ok(Some(Linear { weight: laid_out.t()?, bias: Some(Tensor::cat(&bias, 0)?), laid_out: Some(laid_out) }))
    }

    /// This layer then `next`, as one layer: x·W₁ᵀW₂ᵀ + (b₁W₂ᵀ + b₂), for laid-out layers (a
    /// loaded checkpoint) that both have a bias, `None` otherwise.
    pub fn then(&self, next: &Linear) -> Result<Option<Linear>> {
        let (Some(w1), Some(b1), Some(w2), Some(b2)) = (&self.laid_out, &self.bias, &next.laid_out, &next.bias) else {
            return Ok(None);
        };
        let laid_out = w1.matmul(w2)?;
        let bias = (b1.unsqueeze(0)?.matmul(w2)?.squeeze(0)? + b2)?;
        Ok(Some(Linear { weight: laid_out.t()?, bias: Some(bias), laid_out: Some(laid_out) }))
    }

    /// The layer on inputs `start..start + len` alone, with the bias or without it.
    pub fn columns(&self, start: usize, len: usize, bias: bool) -> Result<Linear> {
        let laid_out = self.laid_out.as_ref().map(|w| w.narrow(0, start, len)).transpose()?;
        let weight = self.weight.narrow(1, start, len)?;
        Ok(Linear { weight, bias: self.bias.clone().filter(|_| bias), laid_out })
    }
}

impl Module for Linear {
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let y = x.matmul(&self.transposed()?)?;
        match &self.bias {
            Some(b) => y.broadcast_add(b),
            None => Ok(y),
        }
    }
}

/// A 1-D convolution over the steps of a sequence, zero-padded to keep its length, as a linear
/// layer over each step's window (PyTorch's `Conv1d` names and layout: weight [out, in, kernel],
/// bias [out]). Not candle's conv1d: on the CPU it misreads strided inputs, and its backward pass
/// hands it transposed ones, so the kernel's gradient comes out wrong; here it is a matmul's.
pub struct StepConv {
    layer: Linear,
    kernel: usize,
    /// A loaded checkpoint's weight as [in, kernel · out], each tap's outputs side by side, so
    /// that one matmul of the steps as they are serves all taps (no windows to copy).
    taps: Option<Tensor>,
}

impl StepConv {
    /// An odd `kernel` wide: step s sees steps s − kernel/2 ..= s + kernel/2.
    pub fn new(input: usize, output: usize, kernel: usize, vb: VarBuilder) -> Result<StepConv> {
        let weight = vb.get_with_hints((output, input, kernel), "weight", matrix(input * kernel))?;
        let taps = if weight.track_op() {
            None
        } else {
            Some(weight.permute((1, 2, 0))?.reshape((input, kernel * output))?.contiguous()?)
        };
        let layer = Linear::new(weight.reshape((output, input * kernel))?, Some(vb.get_with_hints(output, "bias", BIAS)?))?;
        Ok(StepConv { layer, kernel, taps })
    }

    /// `x` [n, t, in] → [n, t, out].
    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        let (n, t, input) = x.dims3()?;
        if let (Some(taps), Some(bias)) = (&self.taps, self.layer.bias())
            && !x.track_op()
            && x.device().is_cpu()
        {
            let each = x.reshape((n * t, input))?.matmul(taps)?;
            return each.apply_op2_no_bwd(bias, &Taps { steps: t, kernel: self.kernel })?.reshape((n, t, ()));
        }
        let half = self.kernel / 2;
        let padded = x.pad_with_zeros(1, half, half)?;
        let windows = (0..self.kernel).map(|k| padded.narrow(1, k, t)).collect::<Result<Vec<_>>>()?;
        // [n, t, in, kernel]: the weight's columns are input-major.
        apply(&self.layer, &Tensor::stack(&windows, 3)?.reshape((n, t, input * self.kernel))?)
    }
}

/// The convolution from each step's tap outputs [n · t, kernel · out] and the bias [out]: step s
/// sums tap k of step s + k − kernel/2 where that step exists (zero padding). No backward pass.
struct Taps {
    steps: usize,
    kernel: usize,
}

impl candle_core::CustomOp2 for Taps {
    fn name(&self) -> &'static str {
        "step-convolution-taps"
    }

    fn cpu_fwd(
        &self,
        each: &CpuStorage,
        each_layout: &Layout,
        bias: &CpuStorage,
        bias_layout: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (each, bias) = (contiguous_f32(self.name(), each, each_layout)?, contiguous_f32(self.name(), bias, bias_layout)?);
        let (width, half) = (bias.len(), self.kernel / 2);
        let rows = each.len() / (self.kernel * width);
        let mut out = Vec::with_capacity(rows * width);
        for row in 0..rows {
            let step = row % self.steps;
            out.extend_from_slice(bias);
            let target = &mut out[row * width..];
            for k in (half.saturating_sub(step)..self.kernel).take_while(|k| step + k - half < self.steps) {
                let source = &each[((row + k - half) * self.kernel + k) * width..][..width];
                target.iter_mut().zip(source).for_each(|(t, s)| *t += s);
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((rows, width))))
    }
}

/// tanh x = 2σ(2x) − 1: candle's tanh calls the C library's, a few times slower than its
/// sigmoid (measured on [25, 64]: 15–26 µs against 3.6–7.2 µs).
pub fn tanh(x: &Tensor) -> Result<Tensor> {
    (candle_nn::ops::sigmoid(&(x * 2.0)?)? * 2.0)? - 1.0
}

/// eˣ as a polynomial the compiler can vectorise (the C library's expf is one call per value,
/// most of the fused gates' time): x = k·ln 2 + r with |r| ≤ ln 2 / 2, eˣ = 2ᵏ · p(r), p the
/// degree-6 Taylor polynomial (relative error below 3e-7, a few f32 roundings).
#[inline(always)]
pub(super) fn exp(x: f32) -> f32 {
    // Adding 1.5·2²³ rounds to an integer in the low bits of the mantissa (no rounding
    // instruction needed on baseline x86-64).
    const SHIFTER: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let shifted = x * std::f32::consts::LOG2_E + SHIFTER;
    let k = shifted - SHIFTER;
    // ln 2 in two parts (the first is 355/512, exact in few bits), so that k·ln 2 loses nothing.
    let r = (x - k * 0.693_359_4) + k * 2.121_944_4e-4;
    let p = 1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r / 720.0)))));
    let two_k = (shifted.to_bits().wrapping_sub(SHIFTER.to_bits()).wrapping_add(127)) << 23;
    f32::from_bits(two_k) * p
}

/// A custom op's loop over its rows, which [`wide`] runs. `run` must be `#[inline(always)]`, so
/// that it is compiled into the wide copy.
pub(super) trait Kernel {
    type Output;
    fn run(self) -> Self::Output;
}

/// Runs `kernel`, compiled for AVX2 where the CPU has it: the release build targets baseline
/// x86-64, whose 4-wide vectors halve the throughput of the custom ops' loops.
pub(super) fn wide<K: Kernel>(kernel: K) -> K::Output {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2")]
        fn avx2<K: Kernel>(kernel: K) -> K::Output {
            kernel.run()
        }
        if std::arch::is_x86_feature_detected!("avx2") {
            // Safety: the CPU has the feature `avx2` is compiled for.
            return unsafe { avx2(kernel) };
        }
    }
    kernel.run()
}

/// The f32 values of a custom op's input `s` laid out as `l`; an error naming `op` where the
/// input is strided (the ops read their inputs as plain rows).
pub(super) fn contiguous_f32<'s>(op: &str, s: &'s CpuStorage, l: &Layout) -> Result<&'s [f32]> {
    let (start, end) = l.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg(format!("{op}: strided input")))?;
    Ok(&s.as_slice::<f32>()?[start..end])
}

pub fn embedding(count: usize, dim: usize, vb: VarBuilder) -> Result<Embedding> {
    Ok(Embedding::new(vb.get_with_hints((count, dim), "weight", Init::Randn { mean: 0.0, stdev: 1.0 })?, dim))
}

/// `layer` over the last dimension of `x`, whatever its leading dimensions.
pub fn apply(layer: &Linear, x: &Tensor) -> Result<Tensor> {
    let dims = x.dims().to_vec();
    let (last, lead) = dims.split_last().expect("a tensor with at least one dimension");
    let flat = x.reshape((lead.iter().product::<usize>(), *last))?;
    let out = layer.forward(&flat)?;
    let mut shape = lead.to_vec();
    shape.push(out.dim(1)?);
    out.reshape(shape)
}

/// Linear → ReLU → Linear.
pub struct Mlp {
    first: Linear,
    second: Linear,
}

impl Mlp {
    pub fn new(input: usize, hidden: usize, output: usize, vb: VarBuilder) -> Result<Mlp> {
        Ok(Mlp { first: linear(input, hidden, vb.pp("fc1"))?, second: linear(hidden, output, vb.pp("fc2"))? })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        apply(&self.second, &self.hidden(x)?)
    }

    /// The hidden layer's output, ReLU(x·W₁ᵀ + b₁).
    pub fn hidden(&self, x: &Tensor) -> Result<Tensor> {
        apply(&self.first, x)?.relu()
    }

    pub fn first(&self) -> &Linear {
        &self.first
    }

    pub fn second(&self) -> &Linear {
        &self.second
    }
}

/// Layer normalisation over the last dimension, built from ops that all have gradients (the fused
/// `candle_nn::LayerNorm` has no backward pass on contiguous input).
pub struct LayerNorm {
    weight: Tensor,
    bias: Tensor,
}

impl LayerNorm {
    pub fn new(dim: usize, vb: VarBuilder) -> Result<LayerNorm> {
        Ok(LayerNorm {
            weight: vb.get_with_hints(dim, "weight", candle_nn::Init::Const(1.0))?,
            bias: vb.get_with_hints(dim, "bias", candle_nn::Init::Const(0.0))?,
        })
    }

    pub fn forward(&self, x: &Tensor) -> Result<Tensor> {
        candle_nn::ops::layer_norm_slow(x, &self.weight, &self.bias, 1e-5)
    }
}

/// A pre-norm transformer encoder layer: self-attention, then a feed-forward network, each with
/// a residual connection.
pub struct EncoderLayer {
    norm1: LayerNorm,
    attention: Attention,
    norm2: LayerNorm,
    ffn: Mlp,
}

impl EncoderLayer {
    pub fn new(dim: usize, heads: usize, ffn: usize, vb: VarBuilder) -> Result<EncoderLayer> {
        Ok(EncoderLayer {
            norm1: LayerNorm::new(dim, vb.pp("norm1"))?,
            attention: Attention::new(dim, heads, vb.pp("attention"))?,
            norm2: LayerNorm::new(dim, vb.pp("norm2"))?,
            ffn: Mlp::new(dim, ffn, dim, vb.pp("ffn"))?,
        })
    }

    pub fn forward(&self, x: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let h = self.norm1.forward(x)?;
        let x = (x + self.attention.forward(&h, &h, mask)?)?;
        let h = self.norm2.forward(&x)?;
        &x + self.ffn.forward(&h)?
    }
}

/// The weights of `varmap` as plain tensors, as a checkpoint loads them: nothing tracks them.
#[cfg(test)]
pub(crate) fn served(varmap: &candle_nn::VarMap) -> VarBuilder<'static> {
    crate::train::init::frozen_but(varmap, &candle_core::Device::Cpu, |_| false)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn stacked_layers_give_their_outputs_side_by_side_and_columns_their_share_of_the_input() {
        let varmap = VarMap::new();
        let training = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let trained = linear(4, 3, training.pp("a")).unwrap();
        linear(4, 2, training.pp("b")).unwrap();
        let vb = served(&varmap);
        let (a, b) = (linear(4, 3, vb.pp("a")).unwrap(), linear(4, 2, vb.pp("b")).unwrap());
        let x = Tensor::randn(0f32, 1.0, (5, 4), &Device::Cpu).unwrap();
        let both = Linear::stacked(&[&a, &b]).unwrap().expect("served layers stack").forward(&x).unwrap();
        let want = Tensor::cat(&[&a.forward(&x).unwrap(), &b.forward(&x).unwrap()], 1).unwrap();
        let gap = (both - want).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap < 1e-6, "{gap}");
        // The first two inputs alone, without the bias: what the layer adds for them.
        let zero_rest =
            Tensor::cat(&[&x.narrow(1, 0, 2).unwrap(), &x.narrow(1, 2, 2).unwrap().zeros_like().unwrap()], 1).unwrap();
        let got = a.columns(0, 2, false).unwrap().forward(&x.narrow(1, 0, 2).unwrap()).unwrap();
        let want = a.forward(&zero_rest).unwrap().broadcast_sub(a.bias().unwrap()).unwrap();
        let gap = (got - want).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap < 1e-6, "{gap}");
        // Variables do not stack: training keeps one matmul per layer.
        assert!(Linear::stacked(&[&trained, &b]).unwrap().is_none());
    }

    #[test]
    fn the_vectorisable_exponential_is_the_exponential() {
        for i in 0..=20_000 {
            let x = -87.0 + 175.0 * i as f32 / 20_000.0;
            let (got, want) = (exp(x), (x as f64).exp());
            assert!(((got as f64 - want) / want).abs() < 3e-7, "exp({x}) = {got}, not {want}");
        }
        assert_eq!(exp(-1000.0), exp(-87.0));
        assert!(exp(1000.0).is_finite() && exp(0.0) == 1.0);
    }

    #[test]
    fn the_step_convolution_its_loaded_form_and_its_kernel_gradient_are_those_computed_by_hand() {
        let varmap = VarMap::new();
        let conv = StepConv::new(2, 3, 3, VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu)).unwrap();
        let (n, t) = (4, 5);
        let x = Tensor::randn(0f32, 1.0, (n, t, 2), &Device::Cpu).unwrap();
        let r = Tensor::randn(0f32, 1.0, (n, t, 3), &Device::Cpu).unwrap();
        let y = conv.forward(&x).unwrap();
        // A loaded checkpoint's convolution, from its taps, gives the same.
        let loaded = StepConv::new(2, 3, 3, served(&varmap)).unwrap();
        assert!(loaded.taps.is_some() && conv.taps.is_none());
        let gap = (loaded.forward(&x).unwrap() - &y).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap < 1e-5, "{gap}");
        let grads = (&y * &r).unwrap().sum_all().unwrap().backward().unwrap();
        let weight = varmap.get((3, 2, 3), "weight", Init::Const(0.0), DType::F32, &Device::Cpu).unwrap();
        let bias = varmap.get(3, "bias", Init::Const(0.0), DType::F32, &Device::Cpu).unwrap();
        let got: Vec<f32> = grads.get(&weight).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        let [x, y, r, w, b]: [Vec<f32>; 5] = [&x, &y, &r, &weight, &bias].map(|v| v.flatten_all().unwrap().to_vec1().unwrap());
        // x at step s of row i, input c (zero beyond the ends).
        let at = |i: usize, s: isize, c: usize| if (0..t as isize).contains(&s) { x[(i * t + s as usize) * 2 + c] } else { 0.0 };
        for (o, i, s) in (0..3).flat_map(|o| (0..n).flat_map(move |i| (0..t).map(move |s| (o, i, s)))) {
            let want = b[o]
                + (0..2)
                    .flat_map(|c| (0..3).map(move |k| (c, k)))
                    .map(|(c, k)| w[(o * 2 + c) * 3 + k] * at(i, s as isize + k as isize - 1, c))
                    .sum::<f32>();
            assert!((y[(i * t + s) * 3 + o] - want).abs() < 1e-5);
        }
        for (o, c, k) in (0..3).flat_map(|o| (0..2).flat_map(move |c| (0..3).map(move |k| (o, c, k)))) {
            let want: f32 = (0..n)
                .flat_map(|i| (0..t).map(move |s| (i, s)))
                .map(|(i, s)| r[(i * t + s) * 3 + o] * at(i, s as isize + k as isize - 1, c))
                .sum();
            assert!((got[(o * 2 + c) * 3 + k] - want).abs() < 1e-4, "{o} {c} {k}: {} against {want}", got[(o * 2 + c) * 3 + k]);
        }
    }
}
