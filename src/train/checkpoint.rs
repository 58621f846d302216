//! Checkpoints: a directory with `config.json` (the model configuration, the training settings,
//! where the weights came from, and how far training got) and `model.safetensors` (the weights,
//! keyed by the model's `vb.pp` names). One struct serves training and inference.

use super::TrainConfig;
use crate::model::{Config, ParkDiffusion};
use crate::{Error, Result};
use candle_core::{DType, Device};
use candle_nn::VarBuilder;
use serde::{Deserialize, Serialize};
use std::path::Path;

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

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    pub model: Config,
    pub training: TrainConfig,
    pub provenance: Provenance,
    pub progress: Progress,
    /// Validation figures after each epoch of stage 2.
    pub history: Vec<EpochLog>,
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

pub fn write_checkpoint(dir: &Path, checkpoint: &Checkpoint) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let path = dir.join(CONFIG);
    let text = serde_json::to_string_pretty(checkpoint).expect("checkpoints serialise");
    crate::error::write_atomic(&path, text.as_bytes())
}

/// Saves the weights of `varmap` into `dir` through a temporary file renamed into place, so that
/// a kill mid-write leaves the previous weights whole.
pub fn save_weights(varmap: &candle_nn::VarMap, dir: &Path) -> Result<()> {
    let (tmp, path) = (dir.join(format!("{WEIGHTS}.partial")), dir.join(WEIGHTS));
    varmap.save(&tmp).map_err(|e| Error::Invalid(format!("writing {}: {e}", tmp.display())))?;
    std::fs::rename(&tmp, &path).map_err(|e| Error::io(&path, e))
}

/// Loads a trained model from `dir` for inference.
pub fn load_model(dir: &Path) -> Result<(ParkDiffusion, Checkpoint)> {
    let checkpoint = read_checkpoint(dir)?;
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
