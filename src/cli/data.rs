//! Loading samples: the embedded default data set (the simulated Dragon Lake recordings in
//! `data/dlp-sim`, made on first use, with its sample cache beside them) or any [`Source`].

use super::source::{Format, Source};
use parkdiffusion::sample::{SampleConfig, SampleSet, SplitName, read_cache_split, write_cache};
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
        "wrote {recordings} recordings to {} in {:.1} s: {} arrivals, {} departures, {} pedestrians, {} turned away, {} hard stops, {} pedestrians gave up, {} arrivals still waiting at the gate at the end, {} agents stalled at the end",
        out.display(),
        start.elapsed().as_secs_f64(),
        sum(|s| s.arrivals),
        sum(|s| s.departures),
        sum(|s| s.pedestrians),
        sum(|s| s.turned_away),
        sum(|s| s.hard_stops),
        sum(|s| s.gave_up),
        sum(|s| s.waiting_at_gate),
        sum(|s| s.stalled_at_end)
    );
    Ok(())
}

/// The sample set to use: a given cache (`samples`), else one built from `source`. The built-in
/// simulated set (made if missing) and any DLP directory read with the paper's settings keep a
/// cache beside their recordings; other data is built in memory each time.
pub fn load_samples(source: &Source, samples: Option<PathBuf>) -> Result<(SampleSet, String)> {
    load_split(source, samples, SplitName::All)
}

/// [`load_samples`], keeping the samples of one split only.
pub fn load_split(source: &Source, samples: Option<PathBuf>, keep: SplitName) -> Result<(SampleSet, String)> {
    if let Some(file) = samples {
        return read_cache_split(&file, keep);
    }
    load_with(source, source.sample_config()?, keep)
}

/// The samples of `source` built with `cfg` (a served model's settings), one split kept.
pub fn load_with(source: &Source, cfg: SampleConfig, keep: SplitName) -> Result<(SampleSet, String)> {
    let dir = match (&source.data, source.format) {
        (Some(dir), _) => dir.clone(),
        (None, Format::Dlp) => {
            let dir = PathBuf::from(DEFAULT_DATA);
            if !dir.join("DJI_0001_scene.json").exists() {
                eprintln!("simulating the built-in Dragon Lake set into {} (first use) …", dir.display());
                simulate(&dir, SimConfig::default().recordings, None, SimConfig::default().seed)?;
            }
            dir
        }
        (None, f) => return Err(Error::Invalid(format!("--format {f:?} needs --data"))),
    };
    let cache =
        (source.format == Format::Dlp && cfg == SampleConfig::default() && source.val.is_empty()).then(|| dir.join(CACHE_NAME));
    if let Some(cache) = cache.as_ref().filter(|c| c.exists()) {
        let (set, hash) = read_cache_split(cache, keep)?;
        // A cache made with other settings (by `samples --sample-config`) is not this set.
        if set.config == cfg {
            eprintln!("read samples from {} (delete it to rebuild)", cache.display());
            return Ok((set, hash));
        }
    }
    eprintln!("building samples from {} …", dir.display());
    let recordings: Vec<_> = source.read(&dir)?.into_iter().map(|r| r.recording).collect();
    let names: Vec<String> = recordings.iter().map(|r| r.name.clone()).collect();
    let (set, _) = parkdiffusion::sample::build_set(&recordings, &cfg, source.split(&names)?)?;
    let Some(cache) = cache else {
        let hash = parkdiffusion::sample::content_hash_of(&set);
        return Ok((set.keep(keep), hash));
    };
    let hash = write_cache(&cache, &set)?;
    eprintln!("cached them in {}", cache.display());
    if keep == SplitName::All {
        return Ok((set, hash));
    }
    drop(set);
    read_cache_split(&cache, keep)
}
