//! `parkdiffusion simulate`, and the one way commands get their samples: a cache file given with
//! `--samples`, or the data source of the data flags.

use parkdiffusion::Result;
use parkdiffusion::data::{Source, load_samples};
use parkdiffusion::sample::{SampleSet, SplitName};
use parkdiffusion::sim::{SimConfig, simulate as run_simulation};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// `parkdiffusion simulate`.
pub fn simulate(out: &Path, recordings: usize, minutes: Option<f64>, seed: u64, gzip: bool) -> Result<()> {
    let defaults = SimConfig::default();
    let cfg = SimConfig { recordings, minutes: minutes.unwrap_or(defaults.minutes), seed, ..defaults };
    let start = Instant::now();
    let stats = run_simulation(&cfg, out, gzip)?;
    let sum = |f: fn(&parkdiffusion::sim::SimStats) -> usize| stats.iter().map(f).sum::<usize>();
    println!(
        "wrote {recordings} recordings to {} in {:.1} s: {} arrivals, {} departures, {} pedestrians, {} turned away, {} hard stops, {} pedestrians gave up, {} arrivals still waiting at the gate at the end, {} agents stalled at the end, {} searches ({} given up), {} drivers out of patience, {} turned round at a dead end",
        out.display(),
        start.elapsed().as_secs_f64(),
        sum(|s| s.arrivals),
        sum(|s| s.departures),
        sum(|s| s.pedestrians),
        sum(|s| s.turned_away),
        sum(|s| s.hard_stops),
        sum(|s| s.gave_up),
        sum(|s| s.waiting_at_gate),
        sum(|s| s.stalled_at_end),
        sum(|s| s.searches),
        sum(|s| s.searches_given_up),
        sum(|s| s.impatient),
        sum(|s| s.turned_round)
    );
    Ok(())
}

/// The samples of split `keep` (with the content hash of what was loaded): from the cache file
/// `samples` when given, else from `source` with its sample settings.
pub fn samples_of(source: &Source, samples: Option<PathBuf>, keep: SplitName) -> Result<(SampleSet, String)> {
    match samples {
        Some(file) => parkdiffusion::sample::read_cache_split(&file, keep),
        None => load_samples(source, &source.sample_config()?, keep),
    }
}
