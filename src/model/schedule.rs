//! The diffusion schedule (after LED, Mao et al. 2023): 100 steps, betas linear from 1e-4 to 5e-2,
//! computed in f64.

pub struct Schedule {
    pub betas: Vec<f64>,
    pub alphas: Vec<f64>,
    pub alpha_bars: Vec<f64>,
}

impl Schedule {
    pub fn linear(steps: usize, start: f64, end: f64) -> Schedule {
        let betas: Vec<f64> = (0..steps).map(|i| start + (end - start) * i as f64 / (steps - 1).max(1) as f64).collect();
        let alphas: Vec<f64> = betas.iter().map(|b| 1.0 - b).collect();
        let alpha_bars = alphas.iter().scan(1.0, |acc, a| {
            *acc *= a;
            Some(*acc)
        });
        Schedule { alpha_bars: alpha_bars.collect(), betas, alphas }
    }

    pub fn len(&self) -> usize {
        self.betas.len()
    }

    pub fn is_empty(&self) -> bool {
        self.betas.is_empty()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn leds_schedule() {
        let s = super::Schedule::linear(100, 1e-4, 5e-2);
        assert_eq!(s.len(), 100);
        assert!((s.betas[99] - 5e-2).abs() < 1e-12);
        // The leapfrog starts at step 5: ᾱ_4 ≈ 0.9945 (as in LED).
        assert!((s.alpha_bars[4] - 0.9945).abs() < 5e-4, "{}", s.alpha_bars[4]);
    }
}
