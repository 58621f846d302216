//! Samples from a data source, with the cache policy: the built-in set (simulated as far as the
//! split asked for needs) and any DLP directory read with the paper's sample settings and the
//! default split keep a binary cache beside their recordings — `samples.bin` for the whole set,
//! `samples-val.bin` and `samples-test.bin` for one held-out split — so later runs never parse
//! JSON again; other data is built in memory each time.

use super::builtin::{self, DEFAULT_DATA};
use super::source::{Format, Source};
use crate::sample::{SampleConfig, SampleSet, SplitName, build_set, read_cache_split, write_cache};
use crate::{Error, Result};
use std::path::PathBuf;

/// The samples of `source` built with `cfg` (the paper's, or a served model's settings), with
/// the samples of split `keep` only, and the content hash that names them.
pub fn load_samples(source: &Source, cfg: &SampleConfig, keep: SplitName) -> Result<(SampleSet, String)> {
    let builtin = source.data.is_none();
    if builtin && source.format != Format::Dlp {
        return Err(Error::Invalid(format!(
            "{} data needs a directory: there is no built-in set in that format",
            source.format.name()
        )));
    }
    let dir = source.data.clone().unwrap_or_else(|| PathBuf::from(DEFAULT_DATA));
    // The built-in set's split is that of all its recordings, whichever of them exist yet.
    let names = if builtin { builtin::names() } else { source.list(&dir)? };
    let split = source.split(&names)?;
    // A held-out split is built (and cached) alone; the whole set otherwise.
    let whole = matches!(keep, SplitName::All | SplitName::Train);
    let wanted = if whole { names.clone() } else { split.names(keep) };
    if builtin {
        builtin::ensure(&dir, &wanted)?;
    }
    let cacheable =
        source.format == Format::Dlp && *cfg == SampleConfig::default() && source.val.is_empty() && source.test.is_empty();
    let cache = cacheable.then(|| dir.join(cache_name(keep)));
    if let Some(cache) = cache.as_ref().filter(|c| c.exists()) {
        let (set, hash) = read_cache_split(cache, keep)?;
        // A cache made with other settings or another split is not this set.
        if set.config == *cfg && set.split == split {
            eprintln!("read samples from {} (delete it to rebuild)", cache.display());
            return Ok((set, hash));
        }
    }
    eprintln!("building samples from {} …", dir.display());
    let to_read = if builtin { wanted } else { names };
    let recordings: Vec<_> = source.read_some(&dir, &to_read)?.into_iter().map(|r| r.recording).collect();
    // Other data is split by the names its recordings carry (a table's: its file stem).
    let split = if builtin { split } else { source.split(&recordings.iter().map(|r| r.name.clone()).collect::<Vec<_>>())? };
    let (set, _) = build_set(&recordings, cfg, split)?;
    let set = if whole { set } else { set.keep(keep) };
    let hash = match &cache {
        Some(cache) => {
            let hash = write_cache(cache, &set)?;
            eprintln!("cached them in {}", cache.display());
            hash
        }
        None => crate::sample::content_hash_of(&set),
    };
    Ok((set.keep(keep), hash))
}

fn cache_name(keep: SplitName) -> String {
    match keep {
        SplitName::All | SplitName::Train => "samples.bin".into(),
        part => format!("samples-{}.bin", part.name()),
    }
}
