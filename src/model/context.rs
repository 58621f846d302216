//! The context encoder (paper Sec. III-C): the agent encoder, then the dual map encoder, then the
//! type embedding — C = f_c, one vector per agent. Components switched off by the ablations are
//! left out.

use super::Config;
use super::agent_encoder::AgentEncoder;
use super::batch::Batch;
use super::map_encoder::{MapEncoder, MapInput};
use super::type_embedding::TypeEmbedding;
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// The checkpoint names of the context's parts (under the prefix it is built with).
const PARTS: [&str; 3] = ["agent_encoder", "map_encoder", "type_embedding"];

pub struct ContextEncoder {
    agents: AgentEncoder,
    map: Option<MapEncoder>,
    types: Option<TypeEmbedding>,
}

impl ContextEncoder {
    pub fn new(config: &Config, vb: VarBuilder) -> Result<ContextEncoder> {
        let (s, m) = (&config.sample, &config.architecture);
        let (c, dim) = (m.components, m.dim);
        Ok(ContextEncoder {
            agents: AgentEncoder::new(s.history, dim, m.heads, m.encoder_layers, vb.pp(PARTS[0]))?,
            map: c.map.then(|| MapEncoder::new(s.polyline_points, dim, m.heads, vb.pp(PARTS[1]))).transpose()?,
            types: c.types.then(|| TypeEmbedding::new(dim, vb.pp(PARTS[2]))).transpose()?,
        })
    }

    /// Whether the top-level weight `name` belongs to a context encoder built without a prefix.
    pub fn owns(name: &str) -> bool {
        PARTS.iter().any(|p| name.strip_prefix(p).is_some_and(|rest| rest.starts_with('.')))
    }

    /// C [b, a, dim] for the agents of `b`, with its polylines as `map` (`None` without the map
    /// encoder).
    pub fn forward(&self, b: &Batch, map: Option<&MapInput>) -> Result<Tensor> {
        let mut e = self.agents.forward(&b.features, &b.step_mask, &b.agent_mask)?;
        if let (Some(encoder), Some(map)) = (&self.map, map) {
            e = encoder.forward(&e, map)?;
        }
        if let Some(types) = &self.types {
            e = types.forward(&e, &b.types)?;
        }
        Ok(e)
    }
}
