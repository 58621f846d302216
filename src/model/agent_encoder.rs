//! The agent encoder (paper Sec. III-C, "Agent Encoder"): each agent's history, projected by a
//! linear layer and refined by transformer encoder layers (two in the paper) attending across the agents of the
//! sample (masked, so that agents interact and padding does not), with a residual; beside it a
//! spatio-temporal branch, a convolution over the steps followed by a GRU that skips the steps an
//! agent was not seen in. The two are concatenated and projected to the model width: e_a.

use super::blocks::{EncoderLayer, Linear, StepConv, apply, linear};
use super::gru::Gru;
use crate::sample::FEATURES;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// Per-feature scales that bring metres, radians and m/s to unit size: (x, y, h, v, a_x, a_y) and
/// the same relative to the ego.
const SCALE: [f32; FEATURES] = [0.1, 0.1, 1.0, 0.3, 0.3, 0.3, 0.1, 0.1, 1.0, 0.3, 0.3, 0.3];

/// The features derived from the state per step (see [`derived`]), and all inputs of a step: the
/// state, the derived features and the step mask.
const DERIVED: usize = 8;
const INPUT: usize = FEATURES + DERIVED + 1;

/// What a linear layer cannot read off the raw state: the cosine and sine of the heading and of
/// the heading relative to the ego (no jump at ±π), the velocity vector v·(cos h, sin h), and the
/// position relative to the agent's current one (the agent-centric view of its path), each scaled
/// to unit size. `masked` [b, a, t, F] holds zeros in the padded steps, the current step last.
fn derived(masked: &Tensor) -> Result<Tensor> {
    let t = masked.dim(2)?;
    let column = |i: usize| masked.narrow(3, i, 1);
    let (heading, speed, relative) = (column(2)?, column(3)?, column(8)?);
    let (cos, sin) = (heading.cos()?, heading.sin()?);
    let position = masked.narrow(3, 0, 2)?;
    let moved = position.broadcast_sub(&position.narrow(2, t - 1, 1)?)?;
    let velocity = [(cos.mul(&speed)? * 0.3)?, (sin.mul(&speed)? * 0.3)?];
    Tensor::cat(&[&cos, &sin, &relative.cos()?, &relative.sin()?, &velocity[0], &velocity[1], &(moved * 0.2)?], 3)
}

pub struct AgentEncoder {
    project: Linear,
    layers: Vec<EncoderLayer>,
    conv: StepConv,
    gru: Gru,
    out: Linear,
}

impl AgentEncoder {
    pub fn new(history: usize, dim: usize, heads: usize, layers: usize, vb: VarBuilder) -> Result<AgentEncoder> {
        let layers =
            (0..layers).map(|i| EncoderLayer::new(dim, heads, 2 * dim, vb.pp(format!("layer{i}")))).collect::<Result<_>>()?;
        Ok(AgentEncoder {
            project: linear(history * INPUT, dim, vb.pp("project"))?,
            layers,
            conv: StepConv::new(INPUT, dim, 3, vb.pp("conv"))?,
            gru: Gru::new(dim, dim, vb.pp("gru"))?,
            out: linear(2 * dim, dim, vb.pp("out"))?,
        })
    }

    /// What the encoder reads of each step, [b, a, t, INPUT], from `features` [b, a, t, F] and
    /// `step_mask` [b, a, t]: the scaled state, the derived features and the mask. It has no
    /// weights, so both context encoders read one copy.
    pub fn inputs(features: &Tensor, step_mask: &Tensor) -> Result<Tensor> {
        // Whatever a padded step holds is zeroed here, before anything is derived from it, so that
        // it cannot reach any output; the step mask rides along as a feature, so that a missing
        // step is not a zero state.
        let mask = step_mask.unsqueeze(3)?;
        let masked = features.broadcast_mul(&mask)?;
        let derived = derived(&masked)?.broadcast_mul(&mask)?;
        let scale = Tensor::new(&SCALE, features.device())?;
        Tensor::cat(&[&masked.broadcast_mul(&scale)?, &derived, &mask], 3)
    }

    /// `x` [b, a, t, INPUT] (see [`AgentEncoder::inputs`]), `step_mask` [b, a, t], `agent_mask`
    /// [b, a] → [b, a, dim].
    pub fn forward(&self, x: &Tensor, step_mask: &Tensor, agent_mask: &Tensor) -> Result<Tensor> {
        let (b, a, t, _) = x.dims4()?;
        let projected = apply(&self.project, &x.reshape((b, a, t * INPUT))?)?;
        let mut refined = projected.clone();
        for layer in &self.layers {
            refined = layer.forward(&refined, agent_mask)?;
        }
        let social = (projected + refined)?;
        let last = self.temporal(&x.reshape((b * a, t, INPUT))?, &step_mask.reshape((b * a, t))?)?.reshape((b, a, ()))?;
        apply(&self.out, &Tensor::cat(&[&social, &last], 2)?)
    }

    /// The spatio-temporal branch: `steps` [n, t, INPUT] through the convolution, then the GRU over the
    /// observed steps (`observed` [n, t], 1 or 0) → [n, dim].
    fn temporal(&self, steps: &Tensor, observed: &Tensor) -> Result<Tensor> {
        let local = self.conv.forward(steps)?.relu()?;
        // A padded step leaves the state as it was: the GRU reads the observed steps only, so an
        // agent seen for 3 steps is summed up as if its history were 3 steps long.
        self.gru.last(&local, observed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;
    use candle_nn::rnn::RNN;

    #[test]
    fn the_derived_features_are_the_heading_without_its_jump_the_velocity_and_the_path_from_now() {
        // One agent at 2 m/s heading just short of +π, then just past −π (the same way, west).
        let mut steps = [[0f32; FEATURES]; 2];
        steps[0][..4].copy_from_slice(&[1.0, 2.0, 3.13, 2.0]);
        steps[1][..4].copy_from_slice(&[0.2, 2.0, -3.13, 2.0]);
        let features = Tensor::new(&[[steps]], &Device::Cpu).unwrap();
        let d: Vec<Vec<f32>> = derived(&features).unwrap().reshape((2, DERIVED)).unwrap().to_vec2().unwrap();
        for (row, h) in d.iter().zip([3.13f32, -3.13]) {
            let want = [h.cos(), h.sin(), 1.0, 0.0, 0.6 * h.cos(), 0.6 * h.sin()];
            for (got, want) in row[..6].iter().zip(want) {
                assert!((got - want).abs() < 1e-6, "{row:?}");
            }
        }
        // The cosine barely moves across the jump; the path is seen from the current position.
        assert!((d[0][0] - d[1][0]).abs() < 1e-6);
        assert!((d[0][6] - 0.8 * 0.2).abs() < 1e-6 && d[0][7].abs() < 1e-6 && d[1][6] == 0.0 && d[1][7] == 0.0);
    }

    #[test]
    fn the_gru_reads_only_the_observed_steps() {
        let varmap = VarMap::new();
        let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
        let encoder = AgentEncoder::new(5, 8, 2, 1, vb.clone()).unwrap();
        let steps = Tensor::randn(0f32, 1.0, (1, 5, INPUT), &Device::Cpu).unwrap();
        let observed = Tensor::new(&[[0f32, 0.0, 1.0, 1.0, 1.0]], &Device::Cpu).unwrap();
        let held = encoder.temporal(&steps, &observed).unwrap();
        // The same GRU run over the three observed steps alone.
        let local = encoder.conv.forward(&steps).unwrap().relu().unwrap();
        let seen = local.narrow(1, 2, 3).unwrap().contiguous().unwrap();
        // candle-nn's GRU over the same weights (the names are PyTorch's in both).
        let reference = candle_nn::rnn::gru(8, 8, Default::default(), vb.pp("gru")).unwrap();
        let alone = reference.seq(&seen).unwrap().last().unwrap().h().clone();
        let gap = (held - alone).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap < 1e-6, "{gap}");
    }
}
