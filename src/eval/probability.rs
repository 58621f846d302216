//! How good the mode probabilities are, with the conventions of Argoverse 2:
//! - brier-minFDE = minFDE + (1 − p)², p the probability given to the mode with the lowest FDE;
//! - reliability of the top-1 probability: [`BINS`] bins of equal width over [0, 1]; in each, the
//!   mean top-1 probability against the share of agents whose most probable mode is the best-FDE
//!   mode; the expected calibration error (ECE) is the agent-weighted mean of |probability − share|.
//!
//! A predictor with one mode (CV, EKF) gives it probability 1: brier-minFDE = minFDE, and its
//! single bin is perfectly reliable.

use super::metrics::AgentScore;
use serde::Serialize;

pub const BINS: usize = 10;

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct BinSums {
    agents: usize,
    probability: f64,
    hits: usize,
}

/// Running sums for one group of agents.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Calibration {
    agents: usize,
    brier_min_fde: f64,
    bins: [BinSums; BINS],
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReliabilityBin {
    /// The bin's range of top-1 probability.
    pub from: f64,
    pub to: f64,
    pub agents: usize,
    pub mean_probability: f64,
    /// Share of its agents whose most probable mode has the lowest FDE.
    pub hit_rate: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CalibrationSummary {
    pub agents: usize,
    pub brier_min_fde: f64,
    /// Expected calibration error of the top-1 probability (0 … 1).
    pub ece: f64,
    /// The non-empty bins.
    pub reliability: Vec<ReliabilityBin>,
}

impl Calibration {
    /// Adds an agent whose modes have `probabilities` and scored `score`.
    pub fn add(&mut self, probabilities: &[f32], score: &AgentScore) {
        let Some((top, &p_top)) = probabilities.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else {
            return;
        };
        let p_best = probabilities.get(score.best).copied().unwrap_or(0.0) as f64;
        self.agents += 1;
        self.brier_min_fde += score.min_fde + (1.0 - p_best).powi(2);
        let p_top = (p_top as f64).clamp(0.0, 1.0);
        let bin = &mut self.bins[((p_top * BINS as f64) as usize).min(BINS - 1)];
        bin.agents += 1;
        bin.probability += p_top;
        bin.hits += (top == score.best) as usize;
    }

    pub fn merge(&mut self, o: &Calibration) {
        self.agents += o.agents;
        self.brier_min_fde += o.brier_min_fde;
        for (mine, theirs) in self.bins.iter_mut().zip(&o.bins) {
            mine.agents += theirs.agents;
            mine.probability += theirs.probability;
            mine.hits += theirs.hits;
        }
    }

    /// Means; `None` for an empty group.
    pub fn summary(&self) -> Option<CalibrationSummary> {
        if self.agents == 0 {
            return None;
        }
        let reliability: Vec<ReliabilityBin> = (0..BINS)
            .filter(|&b| self.bins[b].agents > 0)
            .map(|b| {
                let s = &self.bins[b];
                ReliabilityBin {
                    from: b as f64 / BINS as f64,
                    to: (b + 1) as f64 / BINS as f64,
                    agents: s.agents,
                    mean_probability: s.probability / s.agents as f64,
                    hit_rate: s.hits as f64 / s.agents as f64,
                }
            })
            .collect();
        let ece = reliability.iter().map(|b| b.agents as f64 * (b.mean_probability - b.hit_rate).abs()).sum::<f64>()
            / self.agents as f64;
        Some(CalibrationSummary { agents: self.agents, brier_min_fde: self.brier_min_fde / self.agents as f64, ece, reliability })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scored(min_fde: f64, best: usize) -> AgentScore {
        AgentScore { ade_of_best_fde: min_fde, min_ade_independent: min_fde, min_fde, best }
    }

    #[test]
    fn hand_computed_brier_and_ece() {
        let mut c = Calibration::default();
        // Top-1 0.72 and right: brier 1.0 + 0.28² = 1.0784. Top-1 0.75 and wrong (best has 0.25):
        // brier 2.0 + 0.75² = 2.5625. Top-1 0.35 and right: brier 0.5 + 0.65² = 0.9225.
        c.add(&[0.72, 0.18, 0.1], &scored(1.0, 0));
        c.add(&[0.25, 0.75], &scored(2.0, 0));
        c.add(&[0.35, 0.33, 0.32], &scored(0.5, 0));
        let s = c.summary().unwrap();
        assert!((s.brier_min_fde - (1.0784 + 2.5625 + 0.9225) / 3.0).abs() < 1e-6);
        // Bin 0.7–0.8: mean probability 0.735, hit rate 0.5 (gap 0.235, two agents); bin 0.3–0.4:
        // 0.35 against 1 (gap 0.65, one agent). ECE = (2 · 0.235 + 0.65) / 3.
        assert_eq!(s.reliability.len(), 2);
        assert!((s.ece - (2.0 * 0.235 + 0.65) / 3.0).abs() < 1e-6, "{}", s.ece);
        // A single mode of probability 1 is perfectly reliable when it is (by definition) best.
        let mut one = Calibration::default();
        one.add(&[1.0], &scored(3.0, 0));
        let s = one.summary().unwrap();
        assert_eq!((s.brier_min_fde, s.ece), (3.0, 0.0));
        assert!(Calibration::default().summary().is_none());
    }
}
