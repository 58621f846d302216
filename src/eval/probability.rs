//! How good the mode probabilities are, with the conventions of Argoverse 2:
//! - brier-minFDE = minFDE + (1 − p)², p the probability given to the mode with the lowest FDE;
//! - reliability of the top-1 probability: [`BINS`] bins of equal width over [0, 1]; in each, the
//!   mean top-1 probability against the share of agents whose most probable mode is the best-FDE
//!   mode; the expected calibration error (ECE) is the agent-weighted mean of |probability − share|.
//!
//! Temperature scaling (p_k ∝ p_k^{1/T}, renormalised over the modes) is scored at once over a
//! grid of temperatures ([`temperature`]): [`Calibration::fitted`] picks the one with the lowest
//! negative log-likelihood of the best mode on one split, [`Calibration::summary_at`] scores it
//! on another.
//!
//! A predictor with one mode (CV, EKF) gives it probability 1: brier-minFDE = minFDE, and its
//! single bin is perfectly reliable.

use super::metrics::AgentScore;
use serde::Serialize;

pub const BINS: usize = 10;
/// The temperature grid: T = 4^(i / 12 − 1) for i = 0 … 24, from 1/4 to 4; index [`UNTEMPERED`]
/// is T = 1, the probabilities as the predictor gives them.
pub const TEMPERATURES: usize = 25;
pub const UNTEMPERED: usize = 12;

pub fn temperature(index: usize) -> f64 {
    4f64.powf(index as f64 / 12.0 - 1.0)
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct BinSums {
    agents: usize,
    probability: f64,
    hits: usize,
}

/// Running sums at one temperature.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Sums {
    brier_min_fde: f64,
    /// −ln of the probability given to the best mode.
    nll: f64,
    bins: [BinSums; BINS],
}

/// Running sums for one group of agents, at every temperature of the grid.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Calibration {
    agents: usize,
    at: [Sums; TEMPERATURES],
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
        let Some(top) = probabilities.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)).map(|(k, _)| k) else {
            return;
        };
        let logs: Vec<f64> = probabilities.iter().map(|&p| (p as f64).max(0.0).ln()).collect();
        if !logs[top].is_finite() {
            return;
        }
        self.agents += 1;
        for (i, sums) in self.at.iter_mut().enumerate() {
            // Tempered and renormalised, relative to the top mode (it keeps the top-1 choice).
            let t = temperature(i);
            let total: f64 = logs.iter().map(|l| ((l - logs[top]) / t).exp()).sum();
            let tempered = |k: usize| logs.get(k).map_or(0.0, |l| ((l - logs[top]) / t).exp() / total);
            let (p_best, p_top) = (tempered(score.best), tempered(top));
            sums.brier_min_fde += score.min_fde + (1.0 - p_best).powi(2);
            sums.nll -= p_best.max(1e-12).ln();
            let bin = &mut sums.bins[((p_top * BINS as f64) as usize).min(BINS - 1)];
            bin.agents += 1;
            bin.probability += p_top;
            bin.hits += (top == score.best) as usize;
        }
    }

    pub fn merge(&mut self, o: &Calibration) {
        self.agents += o.agents;
        for (mine, theirs) in self.at.iter_mut().zip(&o.at) {
            mine.brier_min_fde += theirs.brier_min_fde;
            mine.nll += theirs.nll;
            for (a, b) in mine.bins.iter_mut().zip(&theirs.bins) {
                a.agents += b.agents;
                a.probability += b.probability;
                a.hits += b.hits;
            }
        }
    }

    /// Means of the probabilities as given; `None` for an empty group.
    pub fn summary(&self) -> Option<CalibrationSummary> {
        self.summary_at(UNTEMPERED)
    }

    /// The index of the grid temperature under which the best modes are most likely.
    pub fn fitted(&self) -> Option<usize> {
        if self.agents == 0 {
            return None;
        }
        (0..TEMPERATURES).min_by(|&a, &b| self.at[a].nll.total_cmp(&self.at[b].nll))
    }

    /// Means under grid temperature `index`; `None` for an empty group.
    pub fn summary_at(&self, index: usize) -> Option<CalibrationSummary> {
        let sums = self.at.get(index)?;
        if self.agents == 0 {
            return None;
        }
        let reliability: Vec<ReliabilityBin> = (0..BINS)
            .filter(|&b| sums.bins[b].agents > 0)
            .map(|b| {
                let s = &sums.bins[b];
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
        Some(CalibrationSummary { agents: self.agents, brier_min_fde: sums.brier_min_fde / self.agents as f64, ece, reliability })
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

    #[test]
    fn temperature_fitted_on_overconfident_modes_lowers_their_error() {
        // Top-1 probability 0.9 over two modes, right half the time: overconfident. The
        // likelihood of the best mode is highest where the tempered top-1 probability is 0.5,
        // i.e. at the largest temperature of the grid (T = 4: 0.9^¼ / (0.9^¼ + 0.1^¼) = 0.634).
        let mut c = Calibration::default();
        for k in 0..100 {
            c.add(&[0.9, 0.1], &scored(1.0, k % 2));
        }
        let t = c.fitted().unwrap();
        assert_eq!(t, TEMPERATURES - 1);
        assert!((temperature(t) - 4.0).abs() < 1e-12 && (temperature(UNTEMPERED) - 1.0).abs() < 1e-12);
        let (raw, tempered) = (c.summary().unwrap(), c.summary_at(t).unwrap());
        assert!((raw.ece - 0.4).abs() < 1e-6, "{}", raw.ece);
        let p = 0.9f64.powf(0.25) / (0.9f64.powf(0.25) + 0.1f64.powf(0.25));
        assert!((tempered.ece - (p - 0.5)).abs() < 1e-6, "{}", tempered.ece);
        // Well calibrated modes keep T = 1: top-1 0.5 of two, right half the time.
        let mut fair = Calibration::default();
        for k in 0..100 {
            fair.add(&[0.5, 0.5], &scored(1.0, k % 2));
        }
        assert_eq!(fair.summary().unwrap().ece, 0.0);
    }
}
