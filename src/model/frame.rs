//! Where each agent is now and the frame its future is predicted in. Trajectories inside the
//! model are relative to each agent's current position, in the ego's axes or (with
//! `agent_frame`) in the agent's own, x along its heading, so that "straight on at the current
//! speed" is the same sequence whichever way an agent faces. A pedestrian's box is nearly
//! square, so the tracker's heading of it is its noisiest state: with [`PedestrianAxis::Motion`]
//! a pedestrian's x axis points the way it moved instead.

use super::batch::Batch;
use crate::scene::{AgentType, Class};
use candle_core::{Result, Tensor};
use serde::{Deserialize, Serialize};

/// Which way the x axis of a pedestrian's own frame points (with `agent_frame`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PedestrianAxis {
    /// Its heading, as for every other agent.
    #[default]
    Heading,
    /// The way it moved over the last [`MOTION_STEPS`] steps where that was at least
    /// [`MOTION_MIN`] metres, its heading otherwise (a standing pedestrian's way is noise).
    Motion,
}

/// Steps back, and metres moved, for a pedestrian's [`PedestrianAxis::Motion`].
pub const MOTION_STEPS: usize = 3;
pub const MOTION_MIN: f64 = 0.5;

/// Every agent's current state as the model uses it, worked out once per batch.
pub struct Present {
    /// [b, a, 2], ego frame.
    pub position: Tensor,
    /// [b, a, 2], in the model's frame.
    pub velocity: Tensor,
    /// The cosine and sine [b, a, 1] of the way each agent's own x axis points in the ego
    /// frame; `None` when the model works in the ego frame.
    axes: Option<(Tensor, Tensor)>,
    /// The rows of the flattened [b·a] agents that move as pedestrians (a first-order ODE); the
    /// others are point masses.
    pub walking: Vec<u32>,
}

impl Present {
    /// The present of the agents of `b` (histories of `history` steps, the current one last).
    pub fn new(b: &Batch, history: usize, agent_frame: bool, axis: PedestrianAxis) -> Result<Present> {
        let last = b.features.narrow(2, history - 1, 1)?.squeeze(2)?;
        let (position, h, v) = (last.narrow(2, 0, 2)?, last.narrow(2, 2, 1)?, last.narrow(2, 3, 1)?);
        let types = b.types.flatten_all()?.to_vec1::<u32>()?;
        let walking: Vec<u32> = (0..types.len() as u32).filter(|&i| walks(types[i as usize])).collect();
        let (c, s) = (h.cos()?, h.sin()?);
        let (velocity, axes) = match (agent_frame, axis) {
            (false, _) => (Tensor::cat(&[&(&c * &v)?, &(&s * &v)?], 2)?, None),
            (true, PedestrianAxis::Heading) => (Tensor::cat(&[&v, &v.zeros_like()?], 2)?, Some((c, s))),
            (true, PedestrianAxis::Motion) => {
                let (ac, as_) = motion_axes(b, &position, history, &types, (&c, &s))?;
                // The tracker's velocity, v along the heading, seen from the axes.
                let along = ((&c * &ac)? + (&s * &as_)?)?;
                let across = ((&s * &ac)? - (&c * &as_)?)?;
                (Tensor::cat(&[&(along * &v)?, &(across * &v)?], 2)?, Some((ac, as_)))
            }
        };
        Ok(Present { position, velocity, axes, walking })
    }

    /// Relative trajectories `y` [b, a, .., 2] turned by each agent's own axes: `back` from the
    /// model's frame into the ego's, otherwise from the ego's into the model's. The identity when
    /// the model works in the ego frame.
    pub fn turn(&self, y: &Tensor, back: bool) -> Result<Tensor> {
        let Some((c, s)) = &self.axes else { return Ok(y.clone()) };
        let mut shape = c.dims().to_vec();
        shape.splice(2..2, std::iter::repeat_n(1, y.rank() - 3));
        let (c, s) = (c.reshape(shape.as_slice())?, s.reshape(shape.as_slice())?);
        let s = if back { s } else { s.neg()? };
        let last = y.rank() - 1;
        let (x, z) = (y.narrow(last, 0, 1)?, y.narrow(last, 1, 1)?);
        let turned_x = (x.broadcast_mul(&c)? - z.broadcast_mul(&s)?)?;
        let turned_z = (x.broadcast_mul(&s)? + z.broadcast_mul(&c)?)?;
        Tensor::cat(&[&turned_x, &turned_z], last)
    }
}

fn walks(t: u32) -> bool {
    AgentType::ALL.get(t as usize).is_some_and(|t| t.class() == Class::Pedestrian)
}

/// The axes of [`PedestrianAxis::Motion`]: for each pedestrian seen [`MOTION_STEPS`] steps ago
/// that has moved at least [`MOTION_MIN`] since, the unit vector of that move; `heading` (its
/// cosine and sine) for every other agent.
fn motion_axes(
    b: &Batch,
    position: &Tensor,
    history: usize,
    types: &[u32],
    heading: (&Tensor, &Tensor),
) -> Result<(Tensor, Tensor)> {
    let back = history - 1 - MOTION_STEPS.min(history - 1);
    let moved = (position - b.features.narrow(2, back, 1)?.squeeze(2)?.narrow(2, 0, 2)?)?;
    let distance = moved.sqr()?.sum_keepdim(2)?.sqrt()?;
    let walkers: Vec<f32> = types.iter().map(|&t| walks(t) as u8 as f32).collect();
    let walkers = Tensor::from_vec(walkers, distance.shape(), distance.device())?;
    let far = distance.ge(MOTION_MIN)?.to_dtype(distance.dtype())?;
    // Whatever a padded step holds is multiplied away here, never divided by.
    let taken = (walkers * far)?.mul(&b.step_mask.narrow(2, back, 1)?)?;
    let unit = moved.broadcast_div(&(distance + 1e-6)?)?;
    let blend = |motion: Tensor, heading: &Tensor| -> Result<Tensor> { motion.mul(&taken)? + heading.mul(&(1.0 - &taken)?)? };
    Ok((blend(unit.narrow(2, 0, 1)?, heading.0)?, blend(unit.narrow(2, 1, 1)?, heading.1)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::FEATURES;
    use candle_core::Device;
    use std::f32::consts::FRAC_PI_2;

    #[test]
    fn a_walking_pedestrians_axis_is_the_way_it_moved_and_every_other_agents_its_heading() {
        let (t, cpu) = (10, &Device::Cpu);
        // (type, heading, metres east per step, first seen step): a pedestrian walking east while
        // its box says north, one standing, a car driving east while its box says north, and a
        // pedestrian walking east seen only after the step the axis looks back to.
        let agents = [(3u32, FRAC_PI_2, 1.0, 0), (3, 0.3, 0.0, 0), (0, FRAC_PI_2, 1.0, 0), (3, FRAC_PI_2, 1.0, 7)];
        let (mut features, mut seen) = (vec![0f32; agents.len() * t * FEATURES], vec![0f32; agents.len() * t]);
        for (i, &(_, heading, east, first)) in agents.iter().enumerate() {
            for step in 0..t {
                let row = &mut features[(i * t + step) * FEATURES..][..FEATURES];
                row[..4].copy_from_slice(&[east * (step as f32 - 9.0), 0.0, heading, 2.5 * east]);
                seen[i * t + step] = (step >= first) as u8 as f32;
            }
        }
        let n = agents.len();
        let tensor = |v: Vec<f32>, shape: &[usize]| Tensor::from_vec(v, shape, cpu).unwrap();
        let b = Batch {
            features: tensor(features, &[1, n, t, FEATURES]),
            step_mask: tensor(seen, &[1, n, t]),
            agent_mask: tensor(vec![1.0; n], &[1, n]),
            types: Tensor::from_vec(agents.map(|a| a.0).to_vec(), (1, n), cpu).unwrap(),
            soft: tensor(vec![], &[1, 0, 16]),
            soft_mask: tensor(vec![], &[1, 0]),
            hard: tensor(vec![], &[1, 0, 16]),
            hard_mask: tensor(vec![], &[1, 0]),
            target: tensor(vec![0.0; n * 20], &[1, n, 10, 2]),
            target_mask: tensor(vec![1.0; n * 10], &[1, n, 10]),
        };
        // Per axis: the first walker's axis, and its velocity in its frame (the tracker's speed
        // along the tracker's heading, north).
        let cases = [(PedestrianAxis::Motion, [1.0, 0.0], [0.0, 2.5]), (PedestrianAxis::Heading, [0.0, 1.0], [2.5, 0.0])];
        for (axis, first, velocity) in cases {
            let present = Present::new(&b, t, true, axis).unwrap();
            let (c, s) = present.axes.as_ref().unwrap();
            let column = |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let got: Vec<[f32; 2]> = column(c).into_iter().zip(column(s)).map(|(c, s)| [c, s]).collect();
            assert_eq!(present.walking, [0, 1, 3]);
            let want = [first, [0.3f32.cos(), 0.3f32.sin()], [0.0, 1.0], [0.0, 1.0]];
            for (g, w) in got.iter().zip(want) {
                assert!((g[0] - w[0]).abs() < 1e-5 && (g[1] - w[1]).abs() < 1e-5, "{axis:?}: {got:?}, not {want:?}");
            }
            let v: Vec<f32> = present.velocity.get(0).unwrap().get(0).unwrap().to_vec1().unwrap();
            assert!((v[0] - velocity[0]).abs() < 1e-5 && (v[1] - velocity[1]).abs() < 1e-5, "{axis:?}: velocity {v:?}");
        }
    }
}
