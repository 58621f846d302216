//! The agent-type embedding (paper Sec. III-C, "Agent Type Embedding"): a learned embedding of the
//! agent's type, through an MLP, gives a scale and a shift of the features:
//! f_c = e · (1 + γ) + β.

use super::blocks::{Mlp, embedding};
use crate::scene::AgentType;
use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Embedding, VarBuilder};

pub struct TypeEmbedding {
    table: Embedding,
    film: Mlp,
}

impl TypeEmbedding {
    pub fn new(dim: usize, vb: VarBuilder) -> Result<TypeEmbedding> {
        Ok(TypeEmbedding {
            table: embedding(AgentType::ALL.len(), dim, vb.pp("table"))?,
            film: Mlp::new(dim, dim, 2 * dim, vb.pp("film"))?,
        })
    }

    /// `features` [b, a, dim] and `types` [b, a] (indices into `AgentType::ALL`) → [b, a, dim].
    pub fn forward(&self, features: &Tensor, types: &Tensor) -> Result<Tensor> {
        let film = self.film.forward(&self.table.forward(types)?)?;
        let dim = features.dim(D::Minus1)?;
        let (gamma, beta) = (film.narrow(D::Minus1, 0, dim)?, film.narrow(D::Minus1, dim, dim)?);
        features.broadcast_mul(&(gamma + 1.0)?)? + beta
    }
}
