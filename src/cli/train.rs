//! `parkdiffusion train`: the two training stages into a checkpoint directory.

use super::data::load_samples;
use parkdiffusion::train::{TrainConfig, train};
use parkdiffusion::{Error, Result};
use std::path::{Path, PathBuf};

pub fn run(samples: Option<PathBuf>, out: &Path, config: Option<&Path>, resume: bool) -> Result<()> {
    let cfg: TrainConfig = match config {
        Some(path) => {
            let text = parkdiffusion::error::read_file(path)?;
            serde_json::from_slice(&text)
                .map_err(|e| Error::format(path, format!("line {} column {}", e.line(), e.column()), e.to_string()))?
        }
        None => TrainConfig::default(),
    };
    let (set, hash) = load_samples(None, samples)?;
    let checkpoint = train(&set, &hash, &cfg, out, resume)?;
    println!(
        "trained {} in {:.0} s; checkpoint in {} (config.json, model.safetensors)",
        out.display(),
        checkpoint.progress.seconds,
        out.display()
    );
    if let Some(last) = checkpoint.history.last() {
        println!(
            "last epoch: loss {:.4}, validation minFDE {:?}, MR {:?}",
            last.train_loss, last.val_min_fde, last.val_miss_rate
        );
    }
    Ok(())
}
