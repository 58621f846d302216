//! The built-in data set: the simulated Dragon Lake recordings in `data/dlp-sim`, made on demand.
//! A command simulates only the recordings it needs (a server showing the validation split needs
//! three of the thirty), and a manifest beside them lists the recordings that were written whole
//! with the simulator's version and configuration, so a run killed half-way, or data from an
//! older simulator, is never taken for the set.

use crate::sim::{SimConfig, recording_name, simulate_some};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub const DEFAULT_DATA: &str = "data/dlp-sim";
const MANIFEST: &str = "simulated.json";
/// Raised whenever the simulator's behaviour changes, so that older data is simulated again.
pub const SIM_VERSION: u32 = 3;

#[derive(Serialize, Deserialize, PartialEq)]
struct Manifest {
    version: u32,
    config: SimConfig,
    /// The recordings written whole, by name.
    recordings: Vec<String>,
}

/// The names of every recording of the built-in set.
pub fn names() -> Vec<String> {
    (0..SimConfig::default().recordings).map(recording_name).collect()
}

/// Makes sure recordings `wanted` of the built-in set are in `dir`, simulating the missing ones
/// (with a progress bar). Recordings of another simulator version or configuration are removed.
pub fn ensure(dir: &Path, wanted: &[String]) -> Result<()> {
    let config = SimConfig::default();
    let path = dir.join(MANIFEST);
    let fresh = Manifest { version: SIM_VERSION, config: config.clone(), recordings: Vec::new() };
    let manifest = match path.exists().then(|| crate::error::read_json::<Manifest>(&path)) {
        Some(Ok(m)) if m.version == SIM_VERSION && m.config == config => m,
        found => {
            if found.is_some() || dir.exists() {
                eprintln!("{} holds no data of this simulator version: simulating it again", dir.display());
                clear(dir)?;
            }
            fresh
        }
    };
    let all = names();
    let missing: Vec<usize> =
        (0..all.len()).filter(|&i| wanted.contains(&all[i]) && !manifest.recordings.contains(&all[i])).collect();
    if missing.is_empty() {
        return Ok(());
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    eprintln!("simulating {} recordings of the built-in Dragon Lake set into {} …", missing.len(), dir.display());
    let manifest = std::sync::Mutex::new(manifest);
    simulate_some(&config, &missing, dir, |index| {
        let mut manifest = manifest.lock().unwrap_or_else(|e| e.into_inner());
        manifest.recordings.push(recording_name(index));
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
        let ours = name.starts_with("DJI_") && name.ends_with(".json") || name.starts_with("samples") || name == MANIFEST;
        if ours {
            std::fs::remove_file(entry.path()).map_err(|e| Error::io(&entry.path(), e))?;
        }
    }
    Ok(())
}
