//! `parkdiffusion train`: the two training stages into a checkpoint directory.

use super::data::load_samples;
use super::source::Source;
use parkdiffusion::Result;
use parkdiffusion::train::{TrainConfig, train};
use std::path::{Path, PathBuf};

pub fn run(source: &Source, samples: Option<PathBuf>, out: &Path, config: Option<&Path>, resume: bool) -> Result<()> {
    let cfg: TrainConfig = config.map(parkdiffusion::error::read_json).transpose()?.unwrap_or_default();
    let (set, hash) = load_samples(source, samples)?;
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
