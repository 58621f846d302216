//! Scene-level figures (as ParkDiffusion++ reports them): the modes of a scene's agents are ranked
//! jointly — mode k of every agent is the scene's k-th future (predictors give modes most probable
//! first) — and
//! - minJADE / minJFDE: the smallest over k of the mean ADE / FDE over the scene's scored agents,
//!   k up to the fewest modes any of them has;
//! - overlap rate: the share of scenes (with two or more scored agents) in which the boxes of a
//!   vehicle and another agent, carried along their most probable modes, overlap at the same step
//!   (pedestrians brush past one another; that is no collision); the same for the ground truth is
//!   the floor that tracking noise sets.

use super::feasibility::footprints;
use crate::scene::geometry::{Point, rectangles_overlap};
use serde::Serialize;

/// One scored agent of a scene: its modes (most probable first), truth, size, current pose.
pub struct SceneAgent<'a> {
    pub modes: &'a [Vec<[f32; 2]>],
    pub truth: &'a [[f32; 2]],
    pub size: [f32; 2],
    pub position: Point,
    pub heading: f64,
    pub vehicle: bool,
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Joint {
    scenes: usize,
    min_jade: f64,
    min_jfde: f64,
    pairs_scenes: usize,
    overlapping: usize,
    truth_overlapping: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct JointSummary {
    pub scenes: usize,
    pub min_jade: f64,
    pub min_jfde: f64,
    /// Scenes with two or more scored agents.
    pub multi_agent_scenes: usize,
    /// Share of those whose agents' most probable modes overlap, percent; and of their truths.
    pub overlap_rate: f64,
    pub truth_overlap_rate: f64,
}

/// An error between a mode and the truth (ADE or FDE).
type Error = fn(&[[f32; 2]], &[[f32; 2]]) -> f64;

fn err(a: [f32; 2], b: [f32; 2]) -> f64 {
    ((a[0] - b[0]) as f64).hypot((a[1] - b[1]) as f64)
}

/// Whether two agents' boxes along `a` and `b` meet at the same step.
fn collide(x: &SceneAgent, a: &[[f32; 2]], y: &SceneAgent, b: &[[f32; 2]]) -> bool {
    let (fa, fb) = (footprints(a, x.size, x.heading, x.position), footprints(b, y.size, y.heading, y.position));
    fa.iter().zip(&fb).any(|(p, q)| rectangles_overlap(p, q))
}

fn any_pair<'a>(agents: &'a [SceneAgent<'a>], path: impl Fn(&'a SceneAgent<'a>) -> &'a [[f32; 2]]) -> bool {
    let pair = |i: usize, j: usize| {
        let (x, y) = (&agents[i], &agents[j]);
        (x.vehicle || y.vehicle) && collide(x, path(x), y, path(y))
    };
    (0..agents.len()).any(|i| (i + 1..agents.len()).any(|j| pair(i, j)))
}

impl Joint {
    /// Adds a scene; one without scored agents, or whose agents have no modes, adds nothing.
    pub fn add(&mut self, agents: &[SceneAgent]) {
        let k = agents.iter().map(|a| a.modes.len()).min().unwrap_or(0);
        if k == 0 || agents.iter().any(|a| a.truth.is_empty() || a.modes.iter().any(|m| m.len() != a.truth.len())) {
            return;
        }
        let n = agents.len() as f64;
        let mean = |k: usize, f: Error| agents.iter().map(|a| f(&a.modes[k], a.truth)).sum::<f64>() / n;
        let ade: Error = |m, t| m.iter().zip(t).map(|(p, q)| err(*p, *q)).sum::<f64>() / t.len() as f64;
        let fde: Error = |m, t| err(m[m.len() - 1], t[t.len() - 1]);
        self.scenes += 1;
        self.min_jade += (0..k).map(|k| mean(k, ade)).fold(f64::INFINITY, f64::min);
        self.min_jfde += (0..k).map(|k| mean(k, fde)).fold(f64::INFINITY, f64::min);
        if agents.len() >= 2 {
            self.pairs_scenes += 1;
            self.overlapping += any_pair(agents, |a| &a.modes[0]) as usize;
            self.truth_overlapping += any_pair(agents, |a| a.truth) as usize;
        }
    }

    pub fn merge(&mut self, o: &Joint) {
        self.scenes += o.scenes;
        self.min_jade += o.min_jade;
        self.min_jfde += o.min_jfde;
        self.pairs_scenes += o.pairs_scenes;
        self.overlapping += o.overlapping;
        self.truth_overlapping += o.truth_overlapping;
    }

    pub fn summary(&self) -> Option<JointSummary> {
        let pct = |n: usize| 100.0 * n as f64 / self.pairs_scenes.max(1) as f64;
        (self.scenes > 0).then(|| JointSummary {
            scenes: self.scenes,
            min_jade: self.min_jade / self.scenes as f64,
            min_jfde: self.min_jfde / self.scenes as f64,
            multi_agent_scenes: self.pairs_scenes,
            overlap_rate: pct(self.overlapping),
            truth_overlap_rate: pct(self.truth_overlapping),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_made_scene() {
        // Two agents 10 m apart on x, driving towards each other along y = 0 (truth: each stops).
        // Mode 0 drives both into the middle (they meet); mode 1 is the truth exactly.
        let (left_truth, right_truth) = (vec![[-5.0f32, 0.0], [-5.0, 0.0]], vec![[5.0f32, 0.0], [5.0, 0.0]]);
        let left = vec![vec![[-2.0f32, 0.0], [0.0, 0.0]], left_truth.clone()];
        let right = vec![vec![[2.0f32, 0.0], [0.0, 0.0]], right_truth.clone()];
        let agent = |modes, truth, x: f64, heading| SceneAgent {
            modes,
            truth,
            size: [4.0, 2.0],
            position: [x, 0.0],
            heading,
            vehicle: true,
        };
        let scene = [agent(&left, &left_truth, -5.0, 0.0), agent(&right, &right_truth, 5.0, std::f64::consts::PI)];
        let mut j = Joint::default();
        j.add(&scene);
        let s = j.summary().unwrap();
        // Mode 1 is exact for both: minJADE = minJFDE = 0; mode 0 overlaps; the truth does not.
        assert_eq!((s.min_jade, s.min_jfde, s.overlap_rate, s.truth_overlap_rate), (0.0, 0.0, 100.0, 0.0));
        // The joint minimum is not the per-agent minimum: swap the right agent's modes and no
        // single k fits both (k = 0: left ADE 4 / FDE 5, right 0; k = 1: left 0, right 4 / 5).
        let swapped = vec![right[1].clone(), right[0].clone()];
        let mut j = Joint::default();
        j.add(&[agent(&left, &left_truth, -5.0, 0.0), agent(&swapped, &right_truth, 5.0, std::f64::consts::PI)]);
        let s = j.summary().unwrap();
        assert!((s.min_jade - 2.0).abs() < 1e-6 && (s.min_jfde - 2.5).abs() < 1e-6, "{s:?}");
        assert!(Joint::default().summary().is_none());
    }
}
