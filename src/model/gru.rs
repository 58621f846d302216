//! The GRU of the agent encoder's spatio-temporal branch (paper Sec. III-C), with PyTorch's gate
//! layout and checkpoint names, that can hold its state over the steps an agent was not seen in.

use super::blocks::{BIAS, Kernel, Linear, apply, contiguous_f32, exp, matrix, tanh, wide};
use candle_core::{DType, Module, Result, Tensor};
use candle_nn::VarBuilder;

/// The GRU. candle-nn's projects the input anew at every step; here all steps are projected in
/// one matmul. A step is then a matmul and the gates: about twenty small ops
/// where gradients are needed (the parts a training stage updates), one pass over the rows
/// ([`Gates`]) where nothing tracks them (a loaded checkpoint, and the parts a stage keeps
/// frozen), since those small ops were most of the agent encoder's CPU time.
pub struct Gru {
    input: Linear,
    hidden: Linear,
    width: usize,
}

impl Gru {
    pub fn new(input: usize, hidden: usize, vb: VarBuilder) -> Result<Gru> {
        let part = |name: &str, fan_in: usize| -> Result<Linear> {
            let weight = vb.get_with_hints((3 * hidden, fan_in), &format!("weight_{name}_l0"), matrix(fan_in))?;
            Linear::new(weight, Some(vb.get_with_hints(3 * hidden, &format!("bias_{name}_l0"), BIAS)?))
        };
        Ok(Gru { input: part("ih", input)?, hidden: part("hh", hidden)?, width: hidden })
    }

    /// The final state [n, hidden] after the steps `x` [n, t, input], skipping those where
    /// `observed` [n, t] is 0: r = σ(i_r + h_r), z = σ(i_z + h_z), c = tanh(i_c + r·h_c), and the
    /// state moves by (1 − z)·(c − h) where the step was observed.
    pub fn last(&self, x: &Tensor, observed: &Tensor) -> Result<Tensor> {
        let (n, t, _) = x.dims3()?;
        let w = self.width;
        let inputs = apply(&self.input, x)?.contiguous()?;
        let mut h = Tensor::zeros((n, w), x.dtype(), x.device())?;
        let tracked = inputs.track_op() || self.hidden.weight().track_op() || observed.track_op();
        if !tracked && x.device().is_cpu() && x.dtype() == DType::F32 {
            let bias = self.hidden.bias().map(|b| b.to_vec1::<f32>()).transpose()?.unwrap_or_else(|| vec![0.0; 3 * w]);
            let observed = observed.flatten_all()?.to_vec1::<f32>()?;
            let weight = self.hidden.transposed()?;
            for step in 0..t {
                let gates = Gates { step, steps: t, width: w, bias: &bias, observed: &observed };
                h = inputs.apply_op3_no_bwd(&h.matmul(&weight)?, &h, &gates)?;
            }
            return Ok(h);
        }
        for step in 0..t {
            let i = inputs.narrow(1, step, 1)?.squeeze(1)?;
            let g = self.hidden.forward(&h)?;
            let rz = candle_nn::ops::sigmoid(&(i.narrow(1, 0, 2 * w)? + g.narrow(1, 0, 2 * w)?)?)?;
            let candidate = tanh(&(i.narrow(1, 2 * w, w)? + rz.narrow(1, 0, w)?.mul(&g.narrow(1, 2 * w, w)?)?)?)?;
            let open = (1.0 - rz.narrow(1, w, w)?)?.broadcast_mul(&observed.narrow(1, step, 1)?)?;
            h = (&h + open.mul(&(candidate - &h)?)?)?;
        }
        Ok(h)
    }
}

/// One GRU step's gates and state update in one pass over the rows, as [`Gru::last`] computes
/// them with tensor ops: inputs projected for every step [n, t, 3w], the state projected without
/// its bias [n, 3w], the state [n, w] → the next state. No backward pass.
struct Gates<'a> {
    step: usize,
    steps: usize,
    width: usize,
    bias: &'a [f32],
    /// [n, t], 1 where the step was observed.
    observed: &'a [f32],
}

/// One step of [`Gates`] over every row: the inputs, the projected state and the state.
struct Rows<'a> {
    gates: &'a Gates<'a>,
    inputs: &'a [f32],
    projected: &'a [f32],
    state: &'a [f32],
}

impl Kernel for Rows<'_> {
    type Output = Vec<f32>;

    #[inline(always)]
    fn run(self) -> Vec<f32> {
        /// The reset, update and candidate parts of a row's 3·w values.
        fn thirds(s: &[f32], w: usize) -> [&[f32]; 3] {
            [&s[..w], &s[w..2 * w], &s[2 * w..3 * w]]
        }
        let Gates { step, steps: t, width: w, bias, observed } = *self.gates;
        let sigmoid = |x: f32| 1.0 / (1.0 + exp(-x));
        let [br, bz, bc] = thirds(bias, w);
        let mut next = vec![0f32; self.state.len()];
        for (r, out) in next.chunks_exact_mut(w).enumerate() {
            let [ir, iz, ic] = thirds(&self.inputs[(r * t + step) * 3 * w..], w);
            let [gr, gz, gc] = thirds(&self.projected[r * 3 * w..], w);
            let h = &self.state[r * w..][..w];
            let seen = observed[r * t + step];
            for k in 0..w {
                let reset = sigmoid(ir[k] + gr[k] + br[k]);
                let update = sigmoid(iz[k] + gz[k] + bz[k]);
                let candidate = 2.0 * sigmoid(2.0 * (ic[k] + reset * (gc[k] + bc[k]))) - 1.0;
                out[k] = h[k] + (1.0 - update) * seen * (candidate - h[k]);
            }
        }
        next
    }
}

impl candle_core::CustomOp3 for Gates<'_> {
    fn name(&self) -> &'static str {
        "gru-gates"
    }

    fn cpu_fwd(
        &self,
        inputs: &candle_core::CpuStorage,
        inputs_layout: &candle_core::Layout,
        projected: &candle_core::CpuStorage,
        projected_layout: &candle_core::Layout,
        state: &candle_core::CpuStorage,
        state_layout: &candle_core::Layout,
    ) -> Result<(candle_core::CpuStorage, candle_core::Shape)> {
        let slice = |s, l| contiguous_f32(self.name(), s, l);
        let (inputs, projected, state) =
            (slice(inputs, inputs_layout)?, slice(projected, projected_layout)?, slice(state, state_layout)?);
        let n = state.len() / self.width;
        let next = wide(Rows { gates: self, inputs, projected, state });
        Ok((candle_core::CpuStorage::F32(next), candle_core::Shape::from((n, self.width))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::blocks::served;
    use candle_core::Device;
    use candle_nn::VarMap;

    #[test]
    fn the_fused_gates_compute_what_the_tensor_ops_do() {
        let varmap = VarMap::new();
        let trained = Gru::new(6, 8, VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu)).unwrap();
        let served = Gru::new(6, 8, served(&varmap)).unwrap();
        let x = Tensor::randn(0f32, 1.0, (3, 5, 6), &Device::Cpu).unwrap();
        let observed = Tensor::new(&[[1f32, 1.0, 1.0, 1.0, 1.0], [0.0, 0.0, 1.0, 0.0, 1.0], [0.0; 5]], &Device::Cpu).unwrap();
        let (a, b) = (trained.last(&x, &observed).unwrap(), served.last(&x, &observed).unwrap());
        assert!(a.track_op() && !b.track_op(), "each GRU must take its own path");
        let gap = (a - &b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap < 1e-6, "{gap}");
        // An agent never seen keeps the zero state.
        assert_eq!(b.get(2).unwrap().abs().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap(), 0.0);
    }
}
