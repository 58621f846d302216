//! A sample as fixed-size arrays with validity masks, the form a batched model consumes: `agents`
//! rows (the ego first), `soft` and `hard` polylines; padding is zero and masked out.

use super::{FEATURES, Sample, SampleSet};
use crate::scene::Constraint;

#[derive(Clone, Debug, PartialEq)]
pub struct Padded {
    pub agents: usize,
    pub history: usize,
    pub future: usize,
    /// agents × history × FEATURES
    pub features: Vec<f32>,
    /// agents × history
    pub step_mask: Vec<bool>,
    pub agent_mask: Vec<bool>,
    /// Index into [`crate::scene::AgentType::ALL`] per agent (0 for padding).
    pub types: Vec<u8>,
    /// agents × future × 2
    pub target: Vec<f32>,
    /// agents × future
    pub target_mask: Vec<bool>,
    pub points: usize,
    /// soft × points × 2, and its mask per polyline; the same for hard.
    pub soft: Vec<f32>,
    pub soft_mask: Vec<bool>,
    pub hard: Vec<f32>,
    pub hard_mask: Vec<bool>,
}

impl Padded {
    /// Pads (or cuts, keeping the nearest) `sample` to `agents` agents and `soft` / `hard`
    /// polylines.
    pub fn new(set: &SampleSet, sample: &Sample, agents: usize, soft: usize, hard: usize) -> Padded {
        let cfg = &set.config;
        let (t_p, t_f, points) = (cfg.history, cfg.future, cfg.polyline_points);
        let mut p = Padded {
            agents,
            history: t_p,
            future: t_f,
            features: vec![0.0; agents * t_p * FEATURES],
            step_mask: vec![false; agents * t_p],
            agent_mask: vec![false; agents],
            types: vec![0; agents],
            target: vec![0.0; agents * t_f * 2],
            target_mask: vec![false; agents * t_f],
            points,
            soft: vec![0.0; soft * points * 2],
            soft_mask: vec![false; soft],
            hard: vec![0.0; hard * points * 2],
            hard_mask: vec![false; hard],
        };
        for (i, a) in sample.agents.iter().take(agents).enumerate() {
            p.agent_mask[i] = true;
            p.types[i] = crate::scene::AgentType::ALL.iter().position(|t| *t == a.agent_type).unwrap_or(0) as u8;
            for k in 0..t_p {
                p.step_mask[i * t_p + k] = a.history_valid[k];
                p.features[(i * t_p + k) * FEATURES..][..FEATURES].copy_from_slice(&a.history[k]);
            }
            for k in 0..t_f {
                p.target_mask[i * t_f + k] = a.future_valid[k];
                p.target[(i * t_f + k) * 2..][..2].copy_from_slice(&a.future[k]);
            }
        }
        for (constraint, values, mask) in
            [(Constraint::Soft, &mut p.soft, &mut p.soft_mask), (Constraint::Hard, &mut p.hard, &mut p.hard_mask)]
        {
            for (j, line) in set.polylines(sample, constraint).iter().take(mask.len()).enumerate() {
                mask[j] = true;
                for (k, pt) in line.iter().enumerate() {
                    values[(j * points + k) * 2..][..2].copy_from_slice(pt);
                }
            }
        }
        p
    }
}
