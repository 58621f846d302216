//! Checkpoints: a directory with `config.json` (the model configuration, the training settings,
//! where the weights came from, how far training got, and the SHA-1 of the files it belongs with),
//! `model.safetensors` (the weights, keyed by the model's `vb.pp` names) and
//! `optimizer.safetensors` (the optimizer's moments, for resuming). One struct serves training and
//! inference.
//!
//! A save is three steps that a kill may interrupt anywhere: [`stage`] writes the two weight files
//! as `NAME.partial`, synced; [`commit`] replaces `config.json`, naming their SHA-1s, in one
//! atomic rename — the commit point; [`settle`] renames the partial files into place. [`recover`]
//! finishes the last step after a kill between the second and the third, and drops the partial
//! files of a save that never committed, so that the checkpoint is always the last committed one.

use super::TrainConfig;
use super::optimizer::AdamW;
use crate::model::{Config, ParkDiffusion};
use crate::{Error, Result};
use candle_core::{DType, Device};
use candle_nn::{VarBuilder, VarMap};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub const CONFIG: &str = "config.json";
pub const WEIGHTS: &str = "model.safetensors";
/// The optimizer's moments after the last epoch, for resuming (not needed to serve).
pub const OPTIMIZER: &str = "optimizer.safetensors";

/// Where a model's weights came from, so that every number names its model and data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub seed: u64,
    pub git_commit: String,
    pub data_hash: String,
    pub train_recordings: Vec<String>,
    pub val_recordings: Vec<String>,
    /// Reserved: never read by training. Absent in models made before there was a test split.
    #[serde(default)]
    pub test_recordings: Vec<String>,
}

/// How far training got: the stage (1 denoiser, 2 initializer) and the epochs done in it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    pub stage: u8,
    pub epochs_done: usize,
    pub seconds: f64,
}

/// The SHA-1 (hex) of the files a `config.json` belongs with.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Files {
    pub weights_sha1: String,
    pub optimizer_sha1: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    pub model: Config,
    pub training: TrainConfig,
    pub provenance: Provenance,
    pub progress: Progress,
    /// Validation figures after each epoch of stage 2.
    pub history: Vec<EpochLog>,
    /// Absent in checkpoints made before they named their files.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub files: Option<Files>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    pub stage: u8,
    pub epoch: usize,
    pub train_loss: f64,
    pub val_min_ade: Option<f64>,
    pub val_min_fde: Option<f64>,
    pub val_miss_rate: Option<f64>,
}

pub fn read_checkpoint(dir: &Path) -> Result<Checkpoint> {
    let path = dir.join(CONFIG);
    let checkpoint: Checkpoint = crate::error::read_json(&path)?;
    checkpoint.model.architecture.check().map_err(|e| Error::format(&path, "model.architecture", e.to_string()))?;
    Ok(checkpoint)
}

fn partial(path: &Path) -> PathBuf {
    let name = path.file_name().map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    path.with_file_name(format!("{name}.partial"))
}

fn sha1_of(path: &Path) -> Result<String> {
    Ok(sha1_smol::Sha1::from(crate::error::read_file(path)?).digest().to_string())
}

/// Syncs `path` to the disk and returns its SHA-1.
fn synced(path: &Path) -> Result<String> {
    std::fs::File::open(path).and_then(|f| f.sync_all()).map_err(|e| Error::io(path, e))?;
    sha1_of(path)
}

/// Saves weights, optimizer state and `state` into `dir` (all three steps; see the module).
pub fn save(dir: &Path, varmap: &VarMap, optimizer: &AdamW, state: &mut Checkpoint) -> Result<()> {
    state.files = Some(stage(dir, varmap, optimizer)?);
    commit(dir, state)?;
    settle(dir)
}

/// Step 1: the weights and the optimizer state as `NAME.partial` files, synced; their SHA-1s.
pub fn stage(dir: &Path, varmap: &VarMap, optimizer: &AdamW) -> Result<Files> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let (weights, moments) = (partial(&dir.join(WEIGHTS)), partial(&dir.join(OPTIMIZER)));
    varmap.save(&weights).map_err(|e| Error::Invalid(format!("writing {}: {e}", weights.display())))?;
    optimizer.save(&moments)?;
    Ok(Files { weights_sha1: synced(&weights)?, optimizer_sha1: synced(&moments)? })
}

/// Step 2, the commit point: `config.json`, naming the staged files, replaces the old one.
pub fn commit(dir: &Path, state: &Checkpoint) -> Result<()> {
    let text = serde_json::to_string_pretty(state).expect("checkpoints serialise");
    crate::error::write_atomic(&dir.join(CONFIG), text.as_bytes())
}

/// Step 3: the staged files renamed into place.
pub fn settle(dir: &Path) -> Result<()> {
    for name in [WEIGHTS, OPTIMIZER] {
        let (path, staged) = (dir.join(name), partial(&dir.join(name)));
        if staged.exists() {
            std::fs::rename(&staged, &path).map_err(|e| Error::io(&path, e))?;
        }
    }
    Ok(())
}

/// Brings `dir` to its last committed checkpoint (see the module), checks that the files in
/// `names` are the ones its `config.json` names, and returns it.
pub fn recover(dir: &Path, names: &[&str]) -> Result<Checkpoint> {
    let checkpoint = read_checkpoint(dir)?;
    let Some(files) = &checkpoint.files else {
        return Ok(checkpoint);
    };
    for (name, sha1) in [(WEIGHTS, &files.weights_sha1), (OPTIMIZER, &files.optimizer_sha1)] {
        let (path, staged) = (dir.join(name), partial(&dir.join(name)));
        let matches = |p: &Path| -> Result<bool> { Ok(p.exists() && sha1_of(p)? == *sha1) };
        if matches(&staged)? {
            // Committed, not yet settled.
            std::fs::rename(&staged, &path).map_err(|e| Error::io(&path, e))?;
        } else if staged.exists() {
            // Staged by a save that never committed.
            std::fs::remove_file(&staged).map_err(|e| Error::io(&staged, e))?;
        }
        if names.contains(&name) && !matches(&path)? {
            let found = if path.exists() { "another file" } else { "missing" };
            return Err(Error::format(
                &path,
                "file",
                format!("{found}: config.json names SHA-1 {sha1}; the checkpoint is damaged"),
            ));
        }
    }
    Ok(checkpoint)
}

/// Loads a trained model from `dir` for inference.
pub fn load_model(dir: &Path) -> Result<(ParkDiffusion, Checkpoint)> {
    let checkpoint = recover(dir, &[WEIGHTS])?;
    let weights = dir.join(WEIGHTS);
    if !weights.exists() {
        return Err(Error::format(&weights, "file", "missing: the checkpoint has no weights"));
    }
    let model_err = |e: candle_core::Error| Error::format(&weights, "weights", e.to_string());
    // Safety: the file is memory-mapped read-only and not modified while the model lives.
    let vb = unsafe { VarBuilder::from_mmaped_safetensors(&[&weights], DType::F32, &Device::Cpu) }.map_err(model_err)?;
    let model = ParkDiffusion::new(checkpoint.model.clone(), vb).map_err(model_err)?;
    Ok((model, checkpoint))
}

/// The number of weights in `dir`'s safetensors file.
pub fn parameter_count(dir: &Path) -> Result<usize> {
    let weights = dir.join(WEIGHTS);
    let tensors =
        candle_core::safetensors::load(&weights, &Device::Cpu).map_err(|e| Error::format(&weights, "weights", e.to_string()))?;
    Ok(tensors.values().map(|v| v.elem_count()).sum())
}
