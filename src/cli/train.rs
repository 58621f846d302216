//! `parkdiffusion train`: the two training stages into a checkpoint directory.

use super::data::samples_of;
use parkdiffusion::Result;
use parkdiffusion::data::Source;
use parkdiffusion::sample::SplitName;
use parkdiffusion::train::{TrainConfig, train};
use std::path::{Path, PathBuf};

pub fn run(
    source: &Source,
    samples: Option<PathBuf>,
    out: &Path,
    config: Option<&Path>,
    seed: Option<u64>,
    resume: bool,
) -> Result<()> {
    let mut cfg: TrainConfig = config.map(parkdiffusion::error::read_json).transpose()?.unwrap_or_default();
    cfg.seed = seed.unwrap_or(cfg.seed);
    // The test split stays out of memory: no training step, early stop or epoch count reads it.
    let (set, hash) = samples_of(source, samples, SplitName::All)?;
    let set = set.without(SplitName::Test);
    let checkpoint = train(&set, &hash, &cfg, out, resume)?;
    println!(
        "trained {} in {:.0} s; checkpoint in {} (config.json, model.safetensors)",
        out.display(),
        checkpoint.progress.seconds,
        out.display()
    );
    if let Some(last) = checkpoint.history.last() {
        let val = match (last.val_min_fde, last.val_miss_rate) {
            (Some(fde), Some(mr)) => format!(", validation minFDE {fde:.3} m, MR {mr:.1} %"),
            _ => String::new(),
        };
        println!("last epoch: loss {:.4}{val}", last.train_loss);
    }
    Ok(())
}
