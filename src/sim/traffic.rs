//! How much traffic a recording has: some recordings are much busier than others, as at
//! different times of day, and arrivals come as a Poisson process at the recording's rates.

use rand::Rng;
use rand_distr::{Distribution, Exp};

/// Which rank each position of a block of ten recordings gets, in three blocks that repeat: every
/// ten consecutive recordings hold every rank once, and the two held-out positions of each ten
/// (the fifth, the tenth) get one quiet, one middling and one busy recording each over the three
/// blocks, so that the default test and validation splits are alike.
const RANKS: [[usize; 10]; 3] = [[0, 3, 5, 7, 2, 4, 6, 8, 1, 9], [6, 1, 9, 2, 4, 8, 0, 3, 7, 5], [3, 7, 0, 5, 9, 6, 2, 8, 4, 1]];

/// Where in the traffic range (0 the quietest, 1 the busiest) each rank lies. A lot is not busy
/// by degrees: it is quiet for long stretches of a day and full at its peaks, so three ranks in
/// ten are quiet, three at the top, four in between. With every level equally likely, the
/// training split held one recording at the top of the range against one in each held-out
/// three, and its mix of agent counts was thinner in crowded scenes than the real lot's.
const LEVELS: [f64; 10] = [0.12, 0.15, 0.15, 0.37, 0.45, 0.45, 0.63, 0.95, 0.96, 0.96];

/// How far a recording's level may lie from its rank's, either way.
const JITTER: f64 = 0.03;

/// Where in [−1, 1] recording `index`'s traffic level lies (see [`RANKS`], [`LEVELS`]).
pub fn busy_level(index: usize, rng: &mut impl Rng) -> f64 {
    let level = LEVELS[RANKS[(index / 10) % 3][index % 10]];
    let jittered = (level + (rng.random::<f64>() * 2.0 - 1.0) * JITTER).clamp(0.0, 1.0);
    jittered * 2.0 - 1.0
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
    use rand::SeedableRng;

    #[test]
    fn every_block_of_ten_holds_every_rank_and_the_held_out_splits_match() {
        for block in RANKS {
            let mut sorted = block;
            sorted.sort();
            assert_eq!(sorted, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]);
        }
        assert!(LEVELS.windows(2).all(|w| w[0] <= w[1]), "levels rise with rank");
        let held_out = |position: usize| -> Vec<f64> { RANKS.iter().map(|b| LEVELS[b[position]]).collect() };
        let (test, val) = (held_out(4), held_out(9));
        let (mut sorted_test, mut sorted_val) = (test.clone(), val.clone());
        sorted_test.sort_by(f64::total_cmp);
        sorted_val.sort_by(f64::total_cmp);
        assert_eq!(sorted_test, sorted_val, "the held-out splits get the same levels");
        for split in [test, val] {
            assert!(split.iter().any(|&l| l < 0.2) && split.iter().any(|&l| l > 0.9), "{split:?}");
        }
    }

    #[test]
    fn a_recording_keeps_near_its_ranks_level() {
        let mut rng = crate::seeded::SeededRng::seed_from_u64(3);
        for index in 0..30 {
            let level = LEVELS[RANKS[(index / 10) % 3][index % 10]] * 2.0 - 1.0;
            let u = busy_level(index, &mut rng);
            assert!((u - level).abs() <= 2.0 * JITTER + 1e-12 && (-1.0..=1.0).contains(&u), "{index}: {u}");
        }
    }
}
