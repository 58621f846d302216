//! The generator of every seeded random stream — the simulator, tracker noise, agents' styles,
//! weight initialisation, batch order: ChaCha with 12 rounds, named here rather than taken as
//! rand's `StdRng`, whose algorithm rand documents as free to change between versions. The
//! content hashes and figures we publish depend on these streams.

pub type SeededRng = rand_chacha::ChaCha12Rng;

#[cfg(test)]
mod tests {
    use super::SeededRng;
    use rand::{Rng, SeedableRng};

    #[test]
    fn it_draws_what_the_published_data_was_made_with() {
        // The published sets were made with rand 0.9's StdRng, which is ChaCha12 seeded the same
        // way: the streams agree, so the content hashes stand.
        for seed in [0u64, 7, 2026, u64::MAX] {
            let mut ours = SeededRng::seed_from_u64(seed);
            let mut theirs = rand::rngs::StdRng::seed_from_u64(seed);
            for _ in 0..1000 {
                assert_eq!(ours.random::<u64>(), theirs.random::<u64>());
            }
        }
        // And it is pinned: the first draw for seed 2026 does not change with a dependency.
        let first = SeededRng::seed_from_u64(2026).random::<u64>();
        assert_eq!(first, FIRST_2026, "{first}");
    }

    const FIRST_2026: u64 = 7_277_142_902_859_610_732;
}
