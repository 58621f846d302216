//! The built-in data set: the simulated Dragon Lake recordings in `data/dlp-sim` (DLP files,
//! gzip-compressed), made on demand.
//! A command simulates only the recordings it needs (a server showing the validation split needs
//! three of the thirty), and a manifest beside them lists the recordings that were written whole,
//! with the size of each of their files, the simulator's version and its configuration (seed
//! included). A run killed half-way, a file cut short or removed since, or data from an older
//! simulator is never taken for the set: the recordings concerned are simulated again.

use crate::sim::{SimConfig, recording_name, simulate_some};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const DEFAULT_DATA: &str = "data/dlp-sim";
const MANIFEST: &str = "simulated.json";
/// Raised whenever the simulator's behaviour changes, so that older data is simulated again.
pub const SIM_VERSION: u32 = 8;

#[derive(Serialize, Deserialize, PartialEq)]
struct Manifest {
    version: u32,
    config: SimConfig,
    /// The recordings written whole, by name.
    recordings: Vec<String>,
    /// Bytes of each of their files, by file name.
    #[serde(default)]
    files: BTreeMap<String, u64>,
}

/// Whether `file` is named as one of a recording's DLP files, plain or compressed.
fn dlp_file(file: &str) -> bool {
    file.ends_with(".json") || file.ends_with(".json.gz")
}

/// The files of recording `name` in `dir` with their sizes.
fn files_of(dir: &Path, name: &str) -> BTreeMap<String, u64> {
    let prefix = format!("{name}_");
    let Ok(entries) = std::fs::read_dir(dir) else {
        return BTreeMap::new();
    };
    entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let file = e.file_name().to_string_lossy().to_string();
            let ours = file.starts_with(&prefix) && dlp_file(&file);
            Some((file, e.metadata().ok()?.len())).filter(|_| ours)
        })
        .collect()
}

/// Keeps the recordings of `m` whose files are all there at their recorded sizes (a manifest of
/// an older version without sizes has them recorded now); drops the others and says so.
fn verify(m: &mut Manifest, dir: &Path) {
    let mut kept = Vec::new();
    for name in std::mem::take(&mut m.recordings) {
        let found = files_of(dir, &name);
        let recorded: BTreeMap<String, u64> =
            m.files.iter().filter(|(f, _)| f.starts_with(&format!("{name}_"))).map(|(f, n)| (f.clone(), *n)).collect();
        let whole = found.len() == DLP_FILES && (recorded.is_empty() || recorded == found);
        if whole {
            m.files.extend(found);
            kept.push(name);
        } else {
            eprintln!("{}: recording {name} is incomplete or changed since it was simulated: simulating it again", dir.display());
            m.files.retain(|f, _| !f.starts_with(&format!("{name}_")));
        }
    }
    m.recordings = kept;
}

/// The files of one DLP recording.
const DLP_FILES: usize = 5;

/// The names of every recording of the built-in set.
pub fn names() -> Vec<String> {
    (0..SimConfig::default().recordings).map(recording_name).collect()
}

/// Makes sure recordings `wanted` of the built-in set are in `dir`, simulating the missing ones
/// (with a progress bar). Recordings of another simulator version or configuration are removed.
pub fn ensure(dir: &Path, wanted: &[String]) -> Result<()> {
    ensure_with(dir, wanted, &SimConfig::default())
}

/// [`ensure`] for a set simulated with `config`.
pub fn ensure_with(dir: &Path, wanted: &[String], config: &SimConfig) -> Result<()> {
    let config = config.clone();
    let path = dir.join(MANIFEST);
    let fresh = Manifest { version: SIM_VERSION, config: config.clone(), recordings: Vec::new(), files: BTreeMap::new() };
    let mut manifest = match path.exists().then(|| crate::error::read_json::<Manifest>(&path)) {
        Some(Ok(m)) if m.version == SIM_VERSION && m.config == config => m,
        found => {
            if found.is_some() || dir.exists() {
                eprintln!("{} holds no data of this simulator version: simulating it again", dir.display());
                clear(dir)?;
            }
            fresh
        }
    };
    let before = serde_json::to_string(&manifest).expect("the manifest serialises");
    verify(&mut manifest, dir);
    let text = serde_json::to_string_pretty(&manifest).expect("the manifest serialises");
    if dir.exists() && serde_json::to_string(&manifest).expect("the manifest serialises") != before {
        crate::error::write_atomic(&path, text.as_bytes())?;
    }
    let all: Vec<String> = (0..config.recordings).map(recording_name).collect();
    let missing: Vec<usize> =
        (0..all.len()).filter(|&i| wanted.contains(&all[i]) && !manifest.recordings.contains(&all[i])).collect();
    if missing.is_empty() {
        return Ok(());
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    eprintln!("simulating {} recordings of the built-in Dragon Lake set into {} …", missing.len(), dir.display());
    let manifest = std::sync::Mutex::new(manifest);
    // Kept compressed: a third of the disk, and the samples cached beside them are what
    // commands read again.
    simulate_some(&config, &missing, dir, true, |index| {
        let mut manifest = manifest.lock().unwrap_or_else(|e| e.into_inner());
        let name = recording_name(index);
        manifest.files.extend(files_of(dir, &name));
        manifest.recordings.push(name);
        manifest.recordings.sort();
        let text = serde_json::to_string_pretty(&*manifest).expect("the manifest serialises");
        crate::error::write_atomic(&path, text.as_bytes())
    })
    .map(|_| ())
}

/// Removes the built-in set's files (recordings, caches, the manifest) from `dir`.
fn clear(dir: &Path) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Ok(());
    };
    for entry in entries.filter_map(|e| e.ok()) {
        let name = entry.file_name().to_string_lossy().to_string();
        let ours = name.starts_with("DJI_") && dlp_file(&name) || name.starts_with("samples") || name == MANIFEST;
        if ours {
            std::fs::remove_file(entry.path()).map_err(|e| Error::io(&entry.path(), e))?;
        }
    }
    Ok(())
}
