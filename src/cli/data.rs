//! The embedded default data set: the simulated Dragon Lake recordings in `data/dlp-sim`, made on
//! first use, and its sample cache beside them.

use parkdiffusion::sample::{SampleConfig, SampleSet, Split, SplitName, read_cache_split, write_cache};
use parkdiffusion::sim::{SimConfig, simulate as run_simulation};
use parkdiffusion::{Error, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;

pub const DEFAULT_DATA: &str = "data/dlp-sim";
pub const CACHE_NAME: &str = "samples.bin";

/// `parkdiffusion simulate`.
pub fn simulate(out: &Path, recordings: usize, minutes: Option<f64>, seed: u64) -> Result<()> {
    let defaults = SimConfig::default();
    let cfg = SimConfig { recordings, minutes: minutes.unwrap_or(defaults.minutes), seed, ..defaults };
    let start = Instant::now();
    let stats = run_simulation(&cfg, out)?;
    let sum = |f: fn(&parkdiffusion::sim::SimStats) -> usize| stats.iter().map(f).sum::<usize>();
    println!(
        "wrote {recordings} recordings to {} in {:.1} s: {} arrivals, {} departures, {} pedestrians, {} turned away, {} hard stops, {} pedestrians gave up",
        out.display(),
        start.elapsed().as_secs_f64(),
        sum(|s| s.arrivals),
        sum(|s| s.departures),
        sum(|s| s.pedestrians),
        sum(|s| s.turned_away),
        sum(|s| s.hard_stops),
        sum(|s| s.gave_up)
    );
    Ok(())
}

/// Reads the recordings of a DLP directory (in parallel, with a progress bar).
pub fn read_recordings(dir: &Path) -> Result<Vec<parkdiffusion::scene::Recording>> {
    use rayon::prelude::*;
    let names = parkdiffusion::formats::dlp::recording_names(dir)?;
    if names.is_empty() {
        return Err(Error::format(dir, "directory", "no DLP recording found (no file named *_scene.json)"));
    }
    let bar = parkdiffusion::eval::progress(names.len() as u64, "reading");
    let recs = names
        .par_iter()
        .map(|n| {
            let r = parkdiffusion::formats::dlp::read_recording(dir, n).map(|(rec, _)| rec);
            bar.inc(1);
            r
        })
        .collect::<Result<Vec<_>>>();
    bar.finish_and_clear();
    recs
}

/// The sample set to evaluate: a given cache, the cache inside a data directory, or one built
/// from it (and cached there). Without either, the built-in simulated set, made if missing.
pub fn load_samples(data: Option<PathBuf>, samples: Option<PathBuf>) -> Result<(SampleSet, String)> {
    load_split(data, samples, SplitName::All)
}

/// [`load_samples`], keeping the samples of one split only.
pub fn load_split(data: Option<PathBuf>, samples: Option<PathBuf>, keep: SplitName) -> Result<(SampleSet, String)> {
    if let Some(file) = samples {
        return read_cache_split(&file, keep);
    }
    let dir = match data {
        Some(dir) => dir,
        None => {
            let dir = PathBuf::from(DEFAULT_DATA);
            if !dir.join("DJI_0001_scene.json").exists() {
                eprintln!("simulating the built-in Dragon Lake set into {} (first use) …", dir.display());
                simulate(&dir, SimConfig::default().recordings, None, SimConfig::default().seed)?;
            }
            dir
        }
    };
    let cache = dir.join(CACHE_NAME);
    if cache.exists() {
        let (set, hash) = read_cache_split(&cache, keep)?;
        // A cache made with other settings (by `samples --config`) is not the default set.
        if set.config == SampleConfig::default() {
            eprintln!("read samples from {} (delete it to rebuild)", cache.display());
            return Ok((set, hash));
        }
    }
    eprintln!("building samples from {} …", dir.display());
    let recordings = read_recordings(&dir)?;
    let names: Vec<String> = recordings.iter().map(|r| r.name.clone()).collect();
    let (set, _) = parkdiffusion::sample::build_set(&recordings, &SampleConfig::default(), Split::by_tenths(&names))?;
    let hash = write_cache(&cache, &set)?;
    eprintln!("cached them in {}", cache.display());
    if keep == SplitName::All {
        return Ok((set, hash));
    }
    drop(set);
    read_cache_split(&cache, keep)
}
