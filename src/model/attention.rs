//! Masked multi-head attention (the agent encoder's self-attention, the dual map encoder's
//! attention to polylines, paper Sec. III-C, Eq. (4)), with a one-query form for an agent over
//! its own polylines.

use super::blocks::{Linear, apply, contiguous_f32, exp, linear};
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
    /// view asks it (an agent over its own few polylines): on the CPU one pass over the rows
    /// ([`OneQuery`], with its backward pass), elsewhere [`Attention::attend_one_with_ops`].
    pub fn attend_one(&self, x: &Tensor, kv: &Tensor, mask: &Tensor) -> Result<Tensor> {
        if kv.dim(1)? == 0 {
            return x.zeros_like();
        }
        if !(x.device().is_cpu() && x.dtype() == DType::F32) {
            return self.attend_one_with_ops(x, kv, mask);
        }
        let q = apply(&self.q, x)?;
        apply(&self.o, &q.apply_op3(&kv.contiguous()?, &mask.contiguous()?, OneQuery { heads: self.heads })?)
    }

    /// [`Attention::attend_one`] as tensor ops: products and sums over the last axis rather than
    /// a batch of b·h matmuls of one row each, which cost more in calls than in arithmetic.
    fn attend_one_with_ops(&self, x: &Tensor, kv: &Tensor, mask: &Tensor) -> Result<Tensor> {
        let (b, d) = x.dims2()?;
        let Some((keys, values)) = self.split(kv)? else { return x.zeros_like() };
        let (m, h, dh) = (kv.dim(1)?, self.heads, d / self.heads);
        let q = apply(&self.q, x)?.reshape((b, 1, h, dh))?;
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
/// keys and values [b, m, 2d] (keys first), mask [b, m] → [b, d]. The softmax runs over the kept
/// keys only, and a row that keeps none gets zeros, as [`masked_softmax`] gives them.
struct OneQuery {
    heads: usize,
}

impl OneQuery {
    /// For each row and head (its offset in d) that keeps a key: `each(row, head, weights)`
    /// with the softmax weights over the row's m keys (0 for those hidden).
    fn weights(&self, q: &[f32], kv: &[f32], mask: &[f32], d: usize, mut each: impl FnMut(usize, usize, &[f32])) {
        let b = q.len() / d;
        let (m, dh) = (mask.len() / b.max(1), d / self.heads);
        let scale = 1.0 / (dh as f32).sqrt();
        let mut weights = vec![0f32; m];
        for row in 0..b {
            for head in (0..d).step_by(dh) {
                let query = &q[row * d + head..][..dh];
                let mut top = f32::NEG_INFINITY;
                for (j, w) in weights.iter_mut().enumerate() {
                    let key = &kv[(row * m + j) * 2 * d + head..][..dh];
                    let kept = mask[row * m + j] > 0.0;
                    *w = if kept { scale * query.iter().zip(key).map(|(a, b)| a * b).sum::<f32>() } else { f32::NEG_INFINITY };
                    top = top.max(*w);
                }
                if top == f32::NEG_INFINITY {
                    continue;
                }
                let mut total = 0.0;
                for w in weights.iter_mut() {
                    *w = if *w == f32::NEG_INFINITY { 0.0 } else { exp(*w - top) };
                    total += *w;
                }
                weights.iter_mut().for_each(|w| *w /= total);
                each(row, head, &weights);
            }
        }
    }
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
        let (b, d) = q_layout.shape().dims2()?;
        let m = kv_layout.shape().dims3()?.1;
        let contiguous = |s, l| contiguous_f32(self.name(), s, l);
        let kv = contiguous(kv, kv_layout)?;
        let mut out = vec![0f32; b * d];
        let dh = d / self.heads;
        self.weights(contiguous(q, q_layout)?, kv, contiguous(mask, mask_layout)?, d, |row, head, weights| {
            let target = &mut out[row * d + head..][..dh];
            for (j, w) in weights.iter().enumerate() {
                let value = &kv[(row * m + j) * 2 * d + d + head..][..dh];
                target.iter_mut().zip(value).for_each(|(t, v)| *t += w * v);
            }
        });
        Ok((CpuStorage::F32(out), Shape::from((b, d))))
    }

    /// With s the scaled scores and w their softmax: ∂v_j = w_j·g, ∂s_j = w_j (g·v_j − Σ_l w_l g·v_l),
    /// ∂q = scale Σ_j ∂s_j k_j, ∂k_j = scale ∂s_j q. The mask gets none.
    fn bwd(
        &self,
        q: &Tensor,
        kv: &Tensor,
        mask: &Tensor,
        _out: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (b, d) = q.dims2()?;
        let m = kv.dim(1)?;
        let dh = d / self.heads;
        let scale = 1.0 / (dh as f32).sqrt();
        let host = |t: &Tensor| t.flatten_all()?.to_vec1::<f32>();
        let (qs, kvs, g) = (host(q)?, host(kv)?, host(grad)?);
        let (mut dq, mut dkv) = (vec![0f32; b * d], vec![0f32; b * m * 2 * d]);
        let mut dw = vec![0f32; m];
        self.weights(&qs, &kvs, &host(mask)?, d, |row, head, weights| {
            let g = &g[row * d + head..][..dh];
            let at = |j: usize, part: usize| (row * m + j) * 2 * d + part * d + head;
            for (j, w) in weights.iter().enumerate() {
                dw[j] = g.iter().zip(&kvs[at(j, 1)..][..dh]).map(|(a, v)| a * v).sum();
                dkv[at(j, 1)..][..dh].iter_mut().zip(g).for_each(|(t, a)| *t += w * a);
            }
            let mean: f32 = weights.iter().zip(&dw).map(|(w, x)| w * x).sum();
            let query = &qs[row * d + head..][..dh];
            for (j, w) in weights.iter().enumerate() {
                let ds = scale * w * (dw[j] - mean);
                dq[row * d + head..][..dh].iter_mut().zip(&kvs[at(j, 0)..][..dh]).for_each(|(t, k)| *t += ds * k);
                dkv[at(j, 0)..][..dh].iter_mut().zip(query).for_each(|(t, x)| *t += ds * x);
            }
        });
        let device = q.device();
        Ok((Some(Tensor::from_vec(dq, (b, d), device)?), Some(Tensor::from_vec(dkv, (b, m, 2 * d), device)?), None))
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

    #[test]
    fn one_query_in_one_pass_computes_what_the_tensor_ops_do_forward_and_backward() {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let attention = Attention::new(8, 2, vb.pp("attention")).unwrap();
        let x = vb.get_with_hints((3, 8), "x", candle_nn::Init::Randn { mean: 0.0, stdev: 1.0 }).unwrap();
        let kv = vb.get_with_hints((3, 4, 16), "kv", candle_nn::Init::Randn { mean: 0.0, stdev: 1.0 }).unwrap();
        // A row with keys hidden, one with all kept and one with none.
        let mask = Tensor::new(&[[1f32, 0.0, 1.0, 1.0], [1.0; 4], [0.0; 4]], &Device::Cpu).unwrap();
        let probe = Tensor::randn(0f32, 1.0, (3, 8), &Device::Cpu).unwrap();
        let run = |fused: bool| {
            let out = if fused { attention.attend_one(&x, &kv, &mask) } else { attention.attend_one_with_ops(&x, &kv, &mask) };
            let out = out.unwrap();
            let grads = (&out * &probe).unwrap().sum_all().unwrap().backward().unwrap();
            // Keys and values come in ready-made: the k and v layers take no part.
            let data = varmap.data().lock().unwrap();
            let used = data.iter().filter(|(name, _)| !name.contains(".k.") && !name.contains(".v."));
            let grads: Vec<Tensor> =
                used.map(|(name, v)| grads.get(v).unwrap_or_else(|| panic!("{name} gets no gradient")).clone()).collect();
            (out, grads)
        };
        let ((fused, fused_grads), (ops, ops_grads)) = (run(true), run(false));
        let gap = |a: &Tensor, b: &Tensor| (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap(&fused, &ops) < 1e-5, "outputs differ by {}", gap(&fused, &ops));
        assert_eq!(fused_grads.len(), ops_grads.len());
        for (a, b) in fused_grads.iter().zip(&ops_grads) {
            assert!(gap(a, b) < 1e-5, "gradients differ by {}", gap(a, b));
        }
        // The row that keeps no key is the output layer's bias alone.
        let rest = fused.get(2).unwrap().broadcast_sub(attention.o.bias().unwrap()).unwrap();
        assert_eq!(rest.abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap(), 0.0);
        // No polylines at all: nothing added.
        let none = attention.attend_one(&x, &kv.narrow(1, 0, 0).unwrap(), &mask.narrow(1, 0, 0).unwrap()).unwrap();
        assert_eq!(none.abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap(), 0.0);
    }
}
