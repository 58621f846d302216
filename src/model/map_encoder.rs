//! The dual map encoder (paper Sec. III-C, Eq. (3)–(4)): soft polylines (painted lines that may be
//! crossed) and hard polylines (obstacles that may not) are encoded by separate two-layer MLPs;
//! the agent features then attend to the soft polylines and, with the result, to the hard ones,
//! each step with a residual. Padded polylines are masked; with none at all a step adds zero.
//!
//! The paper's agents attend to every polyline of the scene in the ego frame
//! ([`MapView::Scene`]). Dot-product attention over absolute coordinates has no easy way to say
//! "near me", which matters at a pedestrian's scale of a few metres; [`MapView::Local`] gives each
//! agent its nearest polylines of each kind instead, seen from where it stands (x along its
//! heading), with the same layers.

use super::attention::Attention;
use super::batch::Batch;
use super::blocks::{Linear, Mlp, apply};
use candle_core::{Result, Tensor};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};

/// Metres to unit size.
const SCALE: f64 = 0.1;

/// Which polylines each agent attends to, and in whose coordinates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapView {
    /// Every polyline of the scene, in the ego frame (the paper's).
    #[default]
    Scene,
    /// Its n nearest polylines of each kind, relative to its current position, x along its
    /// heading.
    Local(usize),
}

pub struct MapEncoder {
    soft: Polylines,
    hard: Polylines,
}

/// One kind of polyline: its MLP (Eq. (3)) and the agents' attention to it (Eq. (4)). The MLP's
/// output is read only as keys and values, both linear in it, so a loaded checkpoint folds its
/// second layer into their projection: the polylines (with the local view, n per agent) pass
/// one matmul fewer.
struct Polylines {
    mlp: Mlp,
    attention: Attention,
    folded: Option<Linear>,
}

impl Polylines {
    fn new(points: usize, dim: usize, heads: usize, vb: &VarBuilder, kind: &str) -> Result<Polylines> {
        let mlp = Mlp::new(points * 2, dim, dim, vb.pp(format!("{kind}_mlp")))?;
        let attention = Attention::new(dim, heads, vb.pp(format!("{kind}_attention")))?;
        let folded = attention.keys_values_after(mlp.second())?;
        Ok(Polylines { mlp, attention, folded })
    }

    /// Keys and values [b, s, 2·dim] of `polylines` [b, s, p·2].
    fn keys_values(&self, polylines: &Tensor) -> Result<Tensor> {
        match &self.folded {
            Some(layer) => apply(layer, &self.mlp.hidden(polylines)?),
            None => self.attention.keys_values(&self.mlp.forward(polylines)?),
        }
    }
}

/// The polylines as the map encoder reads them (scaled to unit size), [b, s, p·2] with masks
/// [b, s]: the scene's, or (`per_agent`) each agent's own, [b·a, n, p·2]. Made once per batch,
/// for both context encoders.
pub struct MapInput {
    soft: Tensor,
    soft_mask: Tensor,
    hard: Tensor,
    hard_mask: Tensor,
    per_agent: bool,
}

impl MapInput {
    pub fn new(batch: &Batch, view: MapView) -> Result<MapInput> {
        let ((soft, soft_mask), (hard, hard_mask), per_agent) = match view {
            MapView::Scene => {
                ((batch.soft.clone(), batch.soft_mask.clone()), (batch.hard.clone(), batch.hard_mask.clone()), false)
            }
            MapView::Local(n) => {
                let pose = Pose::current(batch)?;
                (pose.nearest(&batch.soft, &batch.soft_mask, n)?, pose.nearest(&batch.hard, &batch.hard_mask, n)?, true)
            }
        };
        Ok(MapInput { soft: (soft * SCALE)?, soft_mask, hard: (hard * SCALE)?, hard_mask, per_agent })
    }
}

impl MapEncoder {
    pub fn new(points: usize, dim: usize, heads: usize, vb: VarBuilder) -> Result<MapEncoder> {
        Ok(MapEncoder {
            soft: Polylines::new(points, dim, heads, &vb, "soft")?,
            hard: Polylines::new(points, dim, heads, &vb, "hard")?,
        })
    }

    /// `agents` [b, a, dim] with the polylines of `map` → [b, a, dim].
    pub fn forward(&self, agents: &Tensor, map: &MapInput) -> Result<Tensor> {
        let soft = self.soft.keys_values(&map.soft)?;
        let hard = self.hard.keys_values(&map.hard)?;
        if !map.per_agent {
            let with_soft = (agents + self.soft.attention.attend(agents, &soft, &map.soft_mask)?)?;
            return &with_soft + self.hard.attention.attend(&with_soft, &hard, &map.hard_mask)?;
        }
        // One query per agent over its own polylines.
        let (b, a, dim) = agents.dims3()?;
        let agents = agents.reshape((b * a, dim))?;
        let with_soft = (&agents + self.soft.attention.attend_one(&agents, &soft, &map.soft_mask)?)?;
        (&with_soft + self.hard.attention.attend_one(&with_soft, &hard, &map.hard_mask)?)?.reshape((b, a, dim))
    }
}

/// Every agent's current position (x, y) and heading in the ego frame, [b][a].
struct Pose {
    agents: Vec<Vec<[f32; 3]>>,
}

impl Pose {
    fn current(batch: &Batch) -> Result<Pose> {
        let history = batch.features.dim(2)?;
        let last = batch.features.narrow(2, history - 1, 1)?.squeeze(2)?.narrow(2, 0, 3)?;
        let rows: Vec<Vec<Vec<f32>>> = last.to_vec3()?;
        Ok(Pose { agents: rows.into_iter().map(|r| r.into_iter().map(|s| [s[0], s[1], s[2]]).collect()).collect() })
    }

    /// Of `polylines` [b, s, p·2] with `mask` [b, s]: each agent's `n` nearest real ones (by
    /// their closest point) relative to it, x along its heading, as [b·a, n, p·2] with their
    /// mask [b·a, n], where fewer than `n` are real the rest padding. Plain data, so this is
    /// worked out on the host: no gradient flows through it, and at these sizes a sort on the
    /// tensor library's thread pool costs more than the rest of the step.
    fn nearest(&self, polylines: &Tensor, mask: &Tensor, n: usize) -> Result<(Tensor, Tensor)> {
        let (b, s, width) = polylines.dims3()?;
        let a = self.agents.first().map_or(0, Vec::len);
        let n = n.min(s);
        let (lines, real): (Vec<Vec<Vec<f32>>>, Vec<Vec<f32>>) = (polylines.to_vec3()?, mask.to_vec2()?);
        let mut local = vec![0f32; b * a * n * width];
        let mut kept = vec![0f32; b * a * n];
        for (i, agents) in self.agents.iter().enumerate() {
            let candidates: Vec<usize> = (0..s).filter(|&j| real[i][j] > 0.0).collect();
            for (k, &[x, y, heading]) in agents.iter().enumerate() {
                let closest = |j: &usize| {
                    lines[i][*j].chunks_exact(2).map(|p| (p[0] - x).powi(2) + (p[1] - y).powi(2)).fold(f32::INFINITY, f32::min)
                };
                let mut order: Vec<(f32, usize)> = candidates.iter().map(|j| (closest(j), *j)).collect();
                order.sort_by(|l, r| l.0.total_cmp(&r.0).then(l.1.cmp(&r.1)));
                let (c, sn) = (heading.cos(), heading.sin());
                let row = (i * a + k) * n;
                for (slot, &(_, j)) in order.iter().take(n).enumerate() {
                    kept[row + slot] = 1.0;
                    let out = &mut local[(row + slot) * width..][..width];
                    for (o, p) in out.chunks_exact_mut(2).zip(lines[i][j].chunks_exact(2)) {
                        let (dx, dy) = (p[0] - x, p[1] - y);
                        o.copy_from_slice(&[c * dx + sn * dy, c * dy - sn * dx]);
                    }
                }
            }
        }
        let device = polylines.device();
        Ok((Tensor::from_vec(local, (b * a, n, width), device)?, Tensor::from_vec(kept, (b * a, n), device)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use candle_nn::VarMap;

    fn tensor(values: &[f32], shape: &[usize]) -> Tensor {
        Tensor::from_slice(values, shape, &Device::Cpu).unwrap()
    }

    #[test]
    fn nearest_takes_the_closest_polylines_first_padding_last_in_the_agents_frame() {
        // One agent at (10, 0) facing +y; polylines of two points: 5 m ahead of it, 3 m to its
        // right, padding on top of it, and 10 m away.
        let pose = Pose { agents: vec![vec![[10.0, 0.0, std::f32::consts::FRAC_PI_2]]] };
        let lines = tensor(&[10.0, 5.0, 10.0, 6.0, 13.0, 0.0, 14.0, 0.0, 10.0, 0.0, 10.0, 0.0, 0.0, 0.0, -1.0, 0.0], &[1, 4, 4]);
        let mask = tensor(&[1.0, 1.0, 0.0, 1.0], &[1, 4]);
        let (two, kept) = pose.nearest(&lines, &mask, 2).unwrap();
        let two: Vec<Vec<f32>> = two.squeeze(0).unwrap().to_vec2().unwrap();
        let expected = [[0.0, -3.0, 0.0, -4.0], [5.0, 0.0, 6.0, 0.0]];
        for (got, want) in two.iter().zip(expected) {
            assert!(got.iter().zip(want).all(|(g, w)| (g - w).abs() < 1e-5), "{got:?} against {want:?}");
        }
        assert_eq!(kept.to_vec2::<f32>().unwrap(), [[1.0, 1.0]]);
        let (all, kept) = pose.nearest(&lines, &mask, 9).unwrap();
        assert_eq!(all.dims(), &[1, 4, 4]);
        assert_eq!(kept.to_vec2::<f32>().unwrap(), [[1.0, 1.0, 1.0, 0.0]], "padding comes last, masked");
        let padding: Vec<f32> = all.narrow(1, 3, 1).unwrap().flatten_all().unwrap().to_vec1().unwrap();
        assert_eq!(padding, [0.0; 4], "padding is zeros, not the padded polyline");
        let (none, kept) = pose.nearest(&lines.narrow(1, 0, 0).unwrap(), &mask.narrow(1, 0, 0).unwrap(), 2).unwrap();
        assert_eq!((none.dims(), kept.dims()), (&[1, 0, 4][..], &[1, 0][..]));
    }

    /// A scene of `agents` at (x, y, heading) and polylines of two points, moved rigidly by
    /// `turn` radians about the origin and then by `shift`.
    fn scene(agents: &[[f32; 3]], lines: &[[f32; 4]], turn: f32, shift: [f32; 2]) -> Batch {
        let (c, s) = (turn.cos(), turn.sin());
        let moved = |x: f32, y: f32| [c * x - s * y + shift[0], s * x + c * y + shift[1]];
        let (a, t_p, features) = (agents.len(), 2, crate::sample::FEATURES);
        let mut f = vec![0f32; a * t_p * features];
        for (i, &[x, y, h]) in agents.iter().enumerate() {
            let row = &mut f[(i * t_p + t_p - 1) * features..][..3];
            let [mx, my] = moved(x, y);
            row.copy_from_slice(&[mx, my, h + turn]);
        }
        let points: Vec<f32> = lines.iter().flat_map(|l| [moved(l[0], l[1]), moved(l[2], l[3])]).flatten().collect();
        let polylines = tensor(&points, &[1, lines.len(), 4]);
        let ones = |shape: &[usize]| Tensor::ones(shape, DType::F32, &Device::Cpu).unwrap();
        Batch {
            features: tensor(&f, &[1, a, t_p, features]),
            step_mask: ones(&[1, a, t_p]),
            agent_mask: ones(&[1, a]),
            types: Tensor::zeros((1, a), DType::U32, &Device::Cpu).unwrap(),
            soft: polylines.clone(),
            soft_mask: ones(&[1, lines.len()]),
            hard: polylines,
            hard_mask: ones(&[1, lines.len()]),
            target: Tensor::zeros((1, a, 1, 2), DType::F32, &Device::Cpu).unwrap(),
            target_mask: ones(&[1, a, 1]),
        }
    }

    #[test]
    fn the_local_view_does_not_move_with_the_scene_and_the_scene_view_does() {
        let agents = [[1.0, 2.0, 0.3], [-4.0, 6.0, 2.0], [7.0, -3.0, -1.2]];
        let lines =
            [[0.0, 0.0, 3.0, 1.0], [5.0, 5.0, 5.0, 9.0], [-6.0, 2.0, -2.0, 2.0], [8.0, -8.0, 9.0, -4.0], [2.0, 7.0, -1.0, 9.0]];
        let features = Tensor::randn(0f32, 1.0, (1, agents.len(), 16), &Device::Cpu).unwrap();
        let change = |view: MapView| {
            let varmap = VarMap::new();
            let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
            let map = MapEncoder::new(2, 16, 2, vb).unwrap();
            let seen = |batch: &Batch| map.forward(&features, &MapInput::new(batch, view).unwrap()).unwrap();
            let before = seen(&scene(&agents, &lines, 0.0, [0.0, 0.0]));
            let after = seen(&scene(&agents, &lines, 0.9, [12.0, -30.0]));
            (before - after).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap()
        };
        let local = change(MapView::Local(3));
        assert!(local < 1e-4, "the local view moved by {local}");
        let scene_view = change(MapView::Scene);
        assert!(scene_view > 1e-2, "the scene view should see the move, not just {scene_view}");
    }
}
