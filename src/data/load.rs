//! Samples from a data source, with the cache policy: the built-in set (simulated as far as the
//! split asked for needs) and any DLP directory read with the paper's sample settings and the
//! default split keep a binary cache beside their recordings — `samples.bin` for the whole set,
//! `samples-val.bin` and `samples-test.bin` for one held-out split — so later runs never parse
//! JSON again; other data is built in memory each time. Beside each cache, `NAME.sources.json`
//! lists the files it was made from (sizes and modification times): when they change, or the
//! cache cannot be read, it is built again.

use super::builtin::{self, DEFAULT_DATA};
use super::source::{Format, Source};
use crate::sample::{SampleConfig, SampleSet, SplitName, build_set, read_cache_split, write_cache};
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
    let to_read = if builtin { wanted } else { names };
    let made_from = sources(&dir, &to_read);
    if let Some(cache) = cache.as_ref().filter(|c| c.exists()) {
        // A cache made with other settings, another split or other files is not this set; one
        // that cannot be read (cut short, say) is built again.
        match read_cache_split(cache, keep) {
            Ok((set, hash)) if set.config == *cfg && set.split == split && read_sources(cache) == Some(made_from.clone()) => {
                eprintln!("read samples from {} (delete it to rebuild)", cache.display());
                return Ok((set, hash));
            }
            Ok(_) => eprintln!("{} was made from other recordings or settings: building it again", cache.display()),
            Err(e) => eprintln!("{e}: building the cache again"),
        }
    }
    eprintln!("building samples from {} …", dir.display());
    let recordings: Vec<_> = source.read_some(&dir, &to_read)?.into_iter().map(|r| r.recording).collect();
    // Other data is split by the names its recordings carry (a table's: its file stem).
    let split = if builtin { split } else { source.split(&recordings.iter().map(|r| r.name.clone()).collect::<Vec<_>>())? };
    let (set, _) = build_set(&recordings, cfg, split)?;
    let set = if whole { set } else { set.keep(keep) };
    let hash = match &cache {
        Some(cache) => {
            let hash = write_cache(cache, &set)?;
            let text = serde_json::to_string_pretty(&made_from).expect("file lists serialise");
            crate::error::write_atomic(&sources_file(cache), text.as_bytes())?;
            eprintln!("cached them in {}", cache.display());
            hash
        }
        None => crate::sample::content_hash_of(&set),
    };
    Ok((set.keep(keep), hash))
}

/// The files a cache is made from, with their sizes and modification times (seconds): every file
/// of `dir` (or of its split folder) whose name starts with one of the recordings' names.
fn sources(dir: &Path, names: &[String]) -> BTreeMap<String, (u64, u64)> {
    let mut out = BTreeMap::new();
    for name in names {
        let (folder, stem) = name.rsplit_once('/').map_or((dir.to_path_buf(), name.as_str()), |(f, n)| (dir.join(f), n));
        let Ok(entries) = std::fs::read_dir(&folder) else { continue };
        for e in entries.filter_map(|e| e.ok()) {
            let file = e.file_name().to_string_lossy().to_string();
            let Ok(meta) = e.metadata() else { continue };
            if file.starts_with(stem) && !file.ends_with(".partial") && meta.is_file() {
                let modified = meta.modified().ok().and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok());
                out.insert(folder.join(&file).display().to_string(), (meta.len(), modified.map_or(0, |d| d.as_secs())));
            }
        }
    }
    out
}

fn sources_file(cache: &Path) -> PathBuf {
    let mut name = cache.as_os_str().to_owned();
    name.push(".sources.json");
    PathBuf::from(name)
}

fn read_sources(cache: &Path) -> Option<BTreeMap<String, (u64, u64)>> {
    crate::error::read_json(&sources_file(cache)).ok()
}

fn cache_name(keep: SplitName) -> String {
    match keep {
        SplitName::All | SplitName::Train => "samples.bin".into(),
        part => format!("samples-{}.bin", part.name()),
    }
}
