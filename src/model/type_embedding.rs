//! The agent-type embedding (paper Sec. III-C, "Agent Type Embedding"): a learned embedding of the
//! agent's type, through an MLP, gives a scale and a shift of the features:
//! f_c = e · (1 + γ) + β.

use super::blocks::{Mlp, embedding};
use crate::scene::AgentType;
use candle_core::{D, Module, Result, Tensor};
use candle_nn::{Embedding, VarBuilder};

/// The scale and shift depend on the type alone, so a loaded checkpoint computes them once per
/// type ([`TypeEmbedding::per_type`]) and looks them up.
pub struct TypeEmbedding {
    table: Embedding,
    film: Mlp,
    per_type: Option<Tensor>,
}

impl TypeEmbedding {
    pub fn new(dim: usize, vb: VarBuilder) -> Result<TypeEmbedding> {
        let table = embedding(AgentType::ALL.len(), dim, vb.pp("table"))?;
        let film = Mlp::new(dim, dim, 2 * dim, vb.pp("film"))?;
        let tracked = table.embeddings().track_op() || film.second().weight().track_op();
        let per_type = (!tracked).then(|| film.forward(table.embeddings())).transpose()?;
        Ok(TypeEmbedding { table, film, per_type })
    }

    /// `features` [b, a, dim] and `types` [b, a] (indices into `AgentType::ALL`) → [b, a, dim].
    pub fn forward(&self, features: &Tensor, types: &Tensor) -> Result<Tensor> {
        let film = match &self.per_type {
            Some(per_type) => {
                let (b, a) = types.dims2()?;
                per_type.index_select(&types.flatten_all()?, 0)?.reshape((b, a, ()))?
            }
            None => self.film.forward(&self.table.forward(types)?)?,
        };
        let dim = features.dim(D::Minus1)?;
        let (gamma, beta) = (film.narrow(D::Minus1, 0, dim)?, film.narrow(D::Minus1, dim, dim)?);
        features.broadcast_mul(&(gamma + 1.0)?)? + beta
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    #[test]
    fn a_loaded_checkpoint_looks_up_the_scale_and_shift_training_computes() {
        let varmap = VarMap::new();
        let trained = TypeEmbedding::new(8, VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu)).unwrap();
        let served = TypeEmbedding::new(8, crate::model::blocks::served(&varmap)).unwrap();
        assert!(trained.per_type.is_none() && served.per_type.is_some());
        let features = Tensor::randn(0f32, 1.0, (2, 3, 8), &Device::Cpu).unwrap();
        let types = Tensor::new(&[[0u32, 1, 2], [2, 0, 1]], &Device::Cpu).unwrap();
        let (a, b) = (trained.forward(&features, &types).unwrap(), served.forward(&features, &types).unwrap());
        let gap = (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(gap < 1e-6, "{gap}");
    }
}
