//! Masked multi-head attention (the agent encoder's self-attention, the dual map encoder's
//! attention to polylines, paper Sec. III-C, Eq. (4)), with a one-query form for an agent over
//! its own polylines.

use super::blocks::{Linear, apply, exp, linear};
use candle_core::{CpuStorage, D, DType, Layout, Result, Shape, Tensor};
use candle_nn::VarBuilder;

/// Multi-head attention of queries `x` [b, n, d] over keys and values `y` [b, m, d], where
/// `mask` [b, m] (1 valid, 0 padding) hides keys. A query whose keys are all hidden gets zeros,
/// so that an empty set of polylines or agents contributes nothing (and no NaN). A loaded
/// checkpoint projects keys and values in one matmul (they read the same input).
pub struct Attention {
    q: Linear,
    k: Linear,
    v: Linear,
    o: Linear,
    kv: Option<Linear>,
    heads: usize,
}

impl Attention {
    pub fn new(dim: usize, heads: usize, vb: VarBuilder) -> Result<Attention> {
        let (k, v) = (linear(dim, dim, vb.pp("k"))?, linear(dim, dim, vb.pp("v"))?);
        Ok(Attention {
            q: linear(dim, dim, vb.pp("q"))?,
            kv: Linear::stacked(&[&k, &v])?,
            k,
            v,
            o: linear(dim, dim, vb.pp("o"))?,
            heads,
        })
    }

    pub fn forward(&self, x: &Tensor, y: &Tensor, mask: &Tensor) -> Result<Tensor> {
        self.attend(x, &self.keys_values(y)?, mask)
    }

    /// Keys and values of `y` [b, m, d], side by side: [b, m, 2d].
    pub fn keys_values(&self, y: &Tensor) -> Result<Tensor> {
        match &self.kv {
            Some(kv) => apply(kv, y),
            None => Tensor::cat(&[apply(&self.k, y)?, apply(&self.v, y)?], 2),
        }
    }

    /// `layer`, then the projection to keys and values, as one layer, where both are laid out
    /// (see [`Linear::then`]).
    pub fn keys_values_after(&self, layer: &Linear) -> Result<Option<Linear>> {
        self.kv.as_ref().map_or(Ok(None), |kv| layer.then(kv))
    }

    /// The attention of `x` [b, n, d] with `kv` [b, m, 2d] from [`Attention::keys_values`].
    pub fn attend(&self, x: &Tensor, kv: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (b, n, d) = x.dims3()?;
        let Some((keys, values)) = self.split(kv)? else { return x.zeros_like() };
        let (m, h, dh) = (kv.dim(1)?, self.heads, d / self.heads);
        let q = apply(&self.q, x)?.reshape((b, n, h, dh))?.transpose(1, 2)?.contiguous()?;
        let keys = keys.permute((0, 2, 3, 1))?.contiguous()?;
        let values = values.transpose(1, 2)?.contiguous()?;
        let scores = (q.matmul(&keys)? / (dh as f64).sqrt())?;
        let weights = masked_softmax(&scores, &mask.reshape((b, 1, 1, m))?, 3)?;
        let out = weights.matmul(&values)?.transpose(1, 2)?.reshape((b, n, d))?;
        apply(&self.o, &out)
    }

    /// The same for one query per batch row, `x` [b, d] → [b, d], as the map encoder's local
    /// view asks it (an agent over its own few polylines). Where nothing tracks gradients (a
    /// loaded checkpoint) one pass over the rows ([`OneQuery`]); else products and sums over the
    /// last axis rather than a batch of b·h matmuls of one row each, which cost more in calls
    /// than in arithmetic.
    pub fn attend_one(&self, x: &Tensor, kv: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (b, d) = x.dims2()?;
        let q = apply(&self.q, x)?;
        let tracked = q.track_op() || kv.track_op() || mask.track_op();
        if !tracked && x.device().is_cpu() && x.dtype() == DType::F32 {
            let out = q.apply_op3_no_bwd(&kv.contiguous()?, &mask.contiguous()?, &OneQuery { heads: self.heads })?;
            return apply(&self.o, &out);
        }
        let Some((keys, values)) = self.split(kv)? else { return x.zeros_like() };
        let (m, h, dh) = (kv.dim(1)?, self.heads, d / self.heads);
        let q = q.reshape((b, 1, h, dh))?;
        let scores = (keys.broadcast_mul(&q)?.sum(D::Minus1)? / (dh as f64).sqrt())?; // [b, m, h]
        let weights = masked_softmax(&scores, &mask.reshape((b, m, 1))?, 1)?;
        // The weighted sum over the keys as a sum over the last, contiguous axis: a sum over a
        // middle one took twice as long.
        let values = values.permute((0, 2, 3, 1))?.contiguous()?; // [b, h, dh, m]
        let out = values.broadcast_mul(&weights.permute((0, 2, 1))?.unsqueeze(2)?)?.sum(D::Minus1)?;
        apply(&self.o, &out.reshape((b, d))?)
    }

    /// Keys and values [b, m, h, dh] of `kv` [b, m, 2d]; `None` when there are no keys.
    fn split(&self, kv: &Tensor) -> Result<Option<(Tensor, Tensor)>> {
        let (b, m, two_d) = kv.dims3()?;
        if m == 0 {
            return Ok(None);
        }
        let (h, dh) = (self.heads, two_d / 2 / self.heads);
        let both = kv.reshape((b, m, 2, h, dh))?;
        Ok(Some((both.narrow(2, 0, 1)?.squeeze(2)?, both.narrow(2, 1, 1)?.squeeze(2)?)))
    }
}

/// Softmax of `scores` along `dim` over the keys that `keep` (1 valid, 0 hidden; broadcast to
/// the scores) lets through; zeros where it lets none through.
fn masked_softmax(scores: &Tensor, keep: &Tensor, dim: usize) -> Result<Tensor> {
    let hidden = ((keep.ones_like()? - keep)? * -1e9)?;
    let weights = candle_nn::ops::softmax(&scores.broadcast_add(&hidden)?, dim)?.broadcast_mul(keep)?;
    weights.broadcast_div(&(weights.sum_keepdim(dim)? + 1e-9)?)
}

/// [`Attention::attend_one`] before its output layer in one pass over the rows: queries [b, d],
/// keys and values [b, m, 2d] (keys first), mask [b, m] → [b, d]. The softmax over the kept keys
/// only, and zeros where none is kept, as [`masked_softmax`] gives them. No backward pass.
struct OneQuery {
    heads: usize,
}

impl candle_core::CustomOp3 for OneQuery {
    fn name(&self) -> &'static str {
        "one-query-attention"
    }

    fn cpu_fwd(
        &self,
        q: &CpuStorage,
        q_layout: &Layout,
        kv: &CpuStorage,
        kv_layout: &Layout,
        mask: &CpuStorage,
        mask_layout: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        fn slice<'s>(s: &'s CpuStorage, l: &Layout) -> Result<&'s [f32]> {
            let (start, end) =
                l.contiguous_offsets().ok_or_else(|| candle_core::Error::Msg("one-query-attention: strided input".into()))?;
            Ok(&s.as_slice::<f32>()?[start..end])
        }
        let (b, d) = q_layout.shape().dims2()?;
        let m = kv_layout.shape().dims3()?.1;
        let (q, kv, mask) = (slice(q, q_layout)?, slice(kv, kv_layout)?, slice(mask, mask_layout)?);
        let dh = d / self.heads;
        let scale = 1.0 / (dh as f32).sqrt();
        let mut out = vec![0f32; b * d];
        let mut weights = vec![0f32; m];
        for row in 0..b {
            let keys_of = |j: usize| &kv[(row * m + j) * 2 * d..][..2 * d];
            for head in (0..d).step_by(dh) {
                let query = &q[row * d + head..][..dh];
                let mut top = f32::NEG_INFINITY;
                for (j, w) in weights.iter_mut().enumerate() {
                    let kept = mask[row * m + j] > 0.0;
                    let key = &keys_of(j)[head..][..dh];
                    *w = if kept { scale * query.iter().zip(key).map(|(a, b)| a * b).sum::<f32>() } else { f32::NEG_INFINITY };
                    top = top.max(*w);
                }
                if top == f32::NEG_INFINITY {
                    continue;
                }
                let mut total = 0.0;
                for w in weights.iter_mut() {
                    *w = exp(*w - top) * f32::from(*w > f32::NEG_INFINITY);
                    total += *w;
                }
                let target = &mut out[row * d + head..][..dh];
                for (j, w) in weights.iter().enumerate() {
                    let value = &keys_of(j)[d + head..][..dh];
                    for (t, v) in target.iter_mut().zip(value) {
                        *t += w / total * v;
                    }
                }
            }
        }
        Ok((CpuStorage::F32(out), Shape::from((b, d))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::blocks::served;
    use candle_core::Device;
    use candle_nn::VarMap;

    #[test]
    fn served_attention_with_its_keys_and_values_in_one_matmul_computes_what_training_does() {
        let varmap = VarMap::new();
        let trained = Attention::new(8, 2, VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu)).unwrap();
        let served = Attention::new(8, 2, served(&varmap)).unwrap();
        assert!(trained.kv.is_none() && served.kv.is_some(), "each attention must take its own path");
        let x = Tensor::randn(0f32, 1.0, (2, 3, 8), &Device::Cpu).unwrap();
        let y = Tensor::randn(0f32, 1.0, (2, 5, 8), &Device::Cpu).unwrap();
        let mask = Tensor::new(&[[1f32, 1.0, 0.0, 1.0, 0.0], [0.0; 5]], &Device::Cpu).unwrap();
        let (a, b) = (trained.forward(&x, &y, &mask).unwrap(), served.forward(&x, &y, &mask).unwrap());
        let gap = (a - &b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap < 1e-6, "{gap}");
        // The second sample sees no key: its queries attend to nothing, leaving the output
        // layer's bias.
        let rest = b.get(1).unwrap().broadcast_sub(served.o.bias().unwrap()).unwrap();
        assert_eq!(rest.abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap(), 0.0);
    }
}
