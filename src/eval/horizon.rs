//! Displacement error along the horizon: for each future step, the mean error of the mode with
//! the lowest final error (the mode that minFDE and Argoverse's minADE score; see [`super::metrics`]).
//! minADE is the mean of the profile over the steps and minFDE its last value; the profile shows
//! where between them the error grows, and a mode that starts away from its agent, or zig-zags,
//! shows in the first steps.

use serde::Serialize;

/// Running sums of one group's errors per future step.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Horizon {
    count: usize,
    sums: Vec<f64>,
}

impl Horizon {
    /// Adds the errors of `mode` against `truth` (the same length, as [`super::metrics::score`]
    /// requires). A sample set has one future length; a window of another is not mixed in.
    pub fn add(&mut self, mode: &[[f32; 2]], truth: &[[f32; 2]]) {
        if self.count > 0 && self.sums.len() != truth.len() || mode.len() != truth.len() {
            return;
        }
        self.sums.resize(truth.len(), 0.0);
        for ((sum, p), t) in self.sums.iter_mut().zip(mode).zip(truth) {
            *sum += ((p[0] - t[0]) as f64).hypot((p[1] - t[1]) as f64);
        }
        self.count += 1;
    }

    pub fn merge(&mut self, o: &Horizon) {
        if o.count == 0 {
            return;
        }
        if self.count == 0 {
            *self = o.clone();
        } else if self.sums.len() == o.sums.len() {
            self.count += o.count;
            self.sums.iter_mut().zip(&o.sums).for_each(|(a, b)| *a += b);
        }
    }

    /// The mean error at each step; `None` for an empty group.
    pub fn summary(&self) -> Option<HorizonSummary> {
        let n = self.count as f64;
        (self.count > 0).then(|| HorizonSummary { agents: self.count, error: self.sums.iter().map(|s| s / n).collect() })
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct HorizonSummary {
    pub agents: usize,
    /// Metres, one value per future step (the first is one step ahead).
    pub error: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_profile_is_the_mean_error_per_step_and_ends_at_the_final_error() {
        let truth = [[1.0, 0.0], [2.0, 0.0]];
        let mut a = Horizon::default();
        a.add(&[[1.0, 0.0], [2.0, 3.0]], &truth); // errors 0 and 3
        let mut b = Horizon::default();
        b.add(&[[1.0, 1.0], [2.0, 1.0]], &truth); // errors 1 and 1
        b.add(&[[1.0, -1.0], [2.0, -1.0]], &truth); // errors 1 and 1
        a.merge(&b);
        let s = a.summary().unwrap();
        assert_eq!(s.agents, 3);
        assert!((s.error[0] - 2.0 / 3.0).abs() < 1e-9 && (s.error[1] - 5.0 / 3.0).abs() < 1e-9, "{s:?}");
        // A window of another length is not mixed in.
        a.add(&[[0.0, 0.0]], &[[5.0, 0.0]]);
        assert_eq!(a.summary().unwrap().agents, 3);
        assert!(Horizon::default().summary().is_none());
    }
}
