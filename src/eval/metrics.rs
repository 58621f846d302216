//! Displacement metrics for K modes (paper Sec. IV-B), with their conventions written down:
//! - positions in metres, errors Euclidean, over the T_f future steps of an agent whose whole
//!   future is known (agents whose future leaves the recording are counted, not scored);
//! - minFDE: the smallest final-step error over the K modes; a miss is minFDE > 2.0 m;
//! - minADE is reported both ways: `min_ade` is the ADE of the mode with the lowest FDE (the
//!   Argoverse / QCNet convention), `min_ade_independent` the smallest ADE over the modes taken
//!   independently (the LED convention); the latter is never larger.

use serde::Serialize;

pub const MISS_THRESHOLD: f64 = 2.0;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AgentScore {
    pub ade_of_best_fde: f64,
    /// The smallest ADE over the modes taken independently.
    pub min_ade_independent: f64,
    pub min_fde: f64,
    /// Which mode has the lowest FDE (the first of equals).
    pub best: usize,
}

impl AgentScore {
    pub fn miss(&self) -> bool {
        self.min_fde > MISS_THRESHOLD
    }
}

/// Scores K `modes` against the ground truth; `None` without modes or steps.
pub fn score(modes: &[Vec<[f32; 2]>], truth: &[[f32; 2]]) -> Option<AgentScore> {
    if modes.is_empty() || truth.is_empty() || modes.iter().any(|m| m.len() != truth.len()) {
        return None;
    }
    let err = |a: [f32; 2], b: [f32; 2]| ((a[0] - b[0]) as f64).hypot((a[1] - b[1]) as f64);
    let per_mode: Vec<(f64, f64)> = modes
        .iter()
        .map(|m| {
            let ade = m.iter().zip(truth).map(|(p, t)| err(*p, *t)).sum::<f64>() / truth.len() as f64;
            (ade, err(m[m.len() - 1], truth[truth.len() - 1]))
        })
        .collect();
    let (best, &(ade, fde)) = per_mode.iter().enumerate().min_by(|a, b| a.1.1.total_cmp(&b.1.1))?;
    Some(AgentScore {
        ade_of_best_fde: ade,
        min_ade_independent: per_mode.iter().map(|m| m.0).fold(f64::INFINITY, f64::min),
        min_fde: fde,
        best,
    })
}

/// Running sums for one group of agents.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Accumulator {
    count: usize,
    ade_of_best_fde: f64,
    min_ade_independent: f64,
    min_fde: f64,
    misses: usize,
}

/// An accumulator's means.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Summary {
    pub agents: usize,
    /// ADE of the best-FDE mode (Argoverse convention), metres.
    pub min_ade: f64,
    /// Smallest ADE over modes taken independently (LED convention), metres.
    pub min_ade_independent: f64,
    pub min_fde: f64,
    /// Share of agents with minFDE > 2 m, percent.
    pub miss_rate: f64,
}

impl Accumulator {
    pub fn add(&mut self, s: &AgentScore) {
        self.count += 1;
        self.ade_of_best_fde += s.ade_of_best_fde;
        self.min_ade_independent += s.min_ade_independent;
        self.min_fde += s.min_fde;
        self.misses += s.miss() as usize;
    }

    pub fn merge(&mut self, o: &Accumulator) {
        self.count += o.count;
        self.ade_of_best_fde += o.ade_of_best_fde;
        self.min_ade_independent += o.min_ade_independent;
        self.min_fde += o.min_fde;
        self.misses += o.misses;
    }

    /// Means; `None` for an empty group.
    pub fn summary(&self) -> Option<Summary> {
        let n = self.count as f64;
        (self.count > 0).then(|| Summary {
            agents: self.count,
            min_ade: self.ade_of_best_fde / n,
            min_ade_independent: self.min_ade_independent / n,
            min_fde: self.min_fde / n,
            miss_rate: 100.0 * self.misses as f64 / n,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_scores() {
        let truth = [[1.0, 0.0], [2.0, 0.0]];
        // Mode A: errors 0 and 3 (ADE 1.5, FDE 3); mode B: errors 1 and 1 (ADE 1, FDE 1).
        let a = vec![[1.0, 0.0], [2.0, 3.0]];
        let b = vec![[1.0, 1.0], [2.0, 1.0]];
        let s = score(&[a.clone(), b], &truth).unwrap();
        assert_eq!((s.ade_of_best_fde, s.min_ade_independent, s.min_fde, s.miss(), s.best), (1.0, 1.0, 1.0, false, 1));
        // Modes A, D (errors 0.2 and 2.2: ADE 1.2, FDE 2.2) and E (errors 2 and 2.1: ADE 2.05,
        // FDE 2.1): the best-FDE mode is E, the best-ADE mode D — the two conventions part.
        let d = vec![[1.2, 0.0], [2.0, 2.2]];
        let e = vec![[1.0, 2.0], [2.0, 2.1]];
        let s = score(&[a, d, e], &truth).unwrap();
        assert!(
            (s.ade_of_best_fde - 2.05).abs() < 1e-6
                && (s.min_ade_independent - 1.2).abs() < 1e-6
                && (s.min_fde - 2.1).abs() < 1e-6
        );
        assert_eq!(s.best, 2);
        assert!(s.miss());
        let mut acc = Accumulator::default();
        acc.add(&s);
        acc.add(&AgentScore { ade_of_best_fde: 0.0, min_ade_independent: 0.0, min_fde: 0.0, best: 0 });
        let sum = acc.summary().unwrap();
        assert_eq!((sum.agents, sum.miss_rate), (2, 50.0));
        assert!((sum.min_fde - 1.05).abs() < 1e-6 && (sum.min_ade - 1.025).abs() < 1e-6);
        assert!(Accumulator::default().summary().is_none());
        assert!(score(&[], &truth).is_none());
    }
}
