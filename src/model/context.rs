//! The context encoder (paper Sec. III-C): the agent encoder, then the dual map encoder, then the
//! type embedding — C = f_c, one vector per agent. Components switched off by the ablations are
//! left out.

use super::agent_encoder::AgentEncoder;
use super::batch::Batch;
use super::map_encoder::{MapEncoder, MapInput};
use super::type_embedding::TypeEmbedding;
use super::{Architecture, Config};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;

/// The checkpoint names of the context's parts (under the prefix it is built with).
const PARTS: [&str; 3] = ["agent_encoder", "map_encoder", "type_embedding"];

/// What both context encoders read of a batch, made once for the two: each agent's steps as the
/// agent encoder reads them, and the polylines as the map encoder does (`None` without it).
pub struct ContextInput {
    steps: Tensor,
    map: Option<MapInput>,
}

impl ContextInput {
    pub fn new(b: &Batch, a: &Architecture) -> Result<ContextInput> {
        Ok(ContextInput {
            steps: AgentEncoder::inputs(&b.features, &b.step_mask)?,
            map: a.components.map.then(|| MapInput::new(b, a.map_view)).transpose()?,
        })
    }
}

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

    /// C [b, a, dim] for the agents of `b`, which `input` was made from.
    pub fn forward(&self, b: &Batch, input: &ContextInput) -> Result<Tensor> {
        let mut e = self.agents.forward(&input.steps, &b.step_mask, &b.agent_mask)?;
        if let (Some(encoder), Some(map)) = (&self.map, &input.map) {
            e = encoder.forward(&e, map)?;
        }
        if let Some(types) = &self.types {
            e = types.forward(&e, &b.types)?;
        }
        Ok(e)
    }
}
