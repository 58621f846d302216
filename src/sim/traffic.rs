//! How much traffic a recording has: some recordings are much busier than others, as at
//! different times of day, and arrivals come as a Poisson process at the recording's rates.

use rand::Rng;
use rand_distr::{Distribution, Exp};

/// Which tenth of the traffic range each position of a block of ten recordings gets, in three
/// blocks that repeat: every ten consecutive recordings hold every level once, and the two
/// held-out positions of each ten (the fifth, the tenth) get one quiet, one middling and one
/// busy recording each over the three blocks, so that the default test and validation splits
/// are alike.
const TENTHS: [[usize; 10]; 3] = [[0, 3, 5, 7, 2, 4, 6, 8, 1, 9], [6, 1, 9, 2, 4, 8, 0, 3, 7, 5], [3, 7, 0, 5, 9, 6, 2, 8, 4, 1]];

/// Where in [−1, 1] recording `index`'s traffic level lies (see [`TENTHS`]).
pub fn busy_level(index: usize, rng: &mut impl Rng) -> f64 {
    let tenth = TENTHS[(index / 10) % 3][index % 10];
    (tenth as f64 + rng.random::<f64>()) / 10.0 * 2.0 - 1.0
}

/// Event times of a Poisson process at `per_min` a minute over `horizon` seconds.
pub fn poisson_times(per_min: f64, horizon: f64, rng: &mut impl Rng) -> Vec<f64> {
    let Ok(gap) = Exp::new(per_min / 60.0) else {
        return Vec::new();
    };
    let mut t = gap.sample(rng);
    let mut out = Vec::new();
    while t < horizon {
        out.push(t);
        t += gap.sample(rng);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_block_of_ten_holds_every_level_and_the_held_out_splits_match() {
        for block in TENTHS {
            let mut sorted = block;
            sorted.sort();
            assert_eq!(sorted, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]);
        }
        let held_out = |position: usize| -> Vec<usize> { TENTHS.iter().map(|b| b[position]).collect() };
        let (test, val) = (held_out(4), held_out(9));
        assert_eq!(test.iter().sum::<usize>(), val.iter().sum::<usize>());
        for split in [test, val] {
            assert!(split.iter().any(|&t| t <= 2) && split.iter().any(|&t| t >= 8), "{split:?}");
        }
    }
}
