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
//! paper's addition); at inference [`tempered`] divides them by their agent's class temperature,
//! fitted on the validation split once the model is trained.

use super::blocks::{Linear, Mlp, apply, linear};
use crate::scene::{AgentType, Class};
use candle_core::{D, Result, Tensor};
use candle_nn::VarBuilder;
use std::collections::BTreeMap;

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

/// The mode logits [b, a, K] of agents of `types` [b, a] (indices into [`AgentType::ALL`]), each
/// divided by its class's temperature: softmax(l / T) is p^(1/T) renormalised, softer above 1 and
/// sharper below; a class without one keeps its logits.
pub fn tempered(logits: &Tensor, types: &Tensor, temperatures: &BTreeMap<Class, f64>) -> Result<Tensor> {
    if temperatures.is_empty() {
        return Ok(logits.clone());
    }
    let (b, a, _) = logits.dims3()?;
    let inverse: Vec<f32> =
        AgentType::ALL.iter().map(|t| (1.0 / temperatures.get(&t.class()).copied().unwrap_or(1.0)) as f32).collect();
    let scale = Tensor::new(inverse.as_slice(), logits.device())?.index_select(&types.flatten_all()?, 0)?;
    logits.broadcast_mul(&scale.reshape((b, a, 1))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    #[test]
    fn each_agent_is_tempered_by_its_class_and_the_others_are_left_as_they_are() {
        let cpu = &Device::Cpu;
        let logits = Tensor::new(&[[[2.0f32, 0.0], [1.0, -1.0], [4.0, 2.0]]], cpu).unwrap();
        let index = |t: AgentType| AgentType::ALL.iter().position(|x| *x == t).unwrap() as u32;
        let types =
            Tensor::new(&[[index(AgentType::Pedestrian), index(AgentType::Bus), index(AgentType::Bicycle)]], cpu).unwrap();
        let temperatures = BTreeMap::from([(Class::Pedestrian, 2.0), (Class::Vehicle, 0.5)]);
        let out: Vec<Vec<f32>> = tempered(&logits, &types, &temperatures).unwrap().squeeze(0).unwrap().to_vec2().unwrap();
        assert_eq!(out, vec![vec![1.0, 0.0], vec![2.0, -2.0], vec![4.0, 2.0]]);
        // softmax of the halved logits is p^(1/2) renormalised.
        let p = [2f64.exp() / (2f64.exp() + 1.0), 1.0 / (2f64.exp() + 1.0)];
        let q = 1f64.exp() / (1f64.exp() + 1.0);
        assert!((q - p[0].sqrt() / (p[0].sqrt() + p[1].sqrt())).abs() < 1e-12);
        let untouched = tempered(&logits, &types, &BTreeMap::new()).unwrap();
        assert_eq!(untouched.to_vec3::<f32>().unwrap(), logits.to_vec3::<f32>().unwrap());
    }
}
