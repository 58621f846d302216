//! `parkdiffusion report`: scores a trained model against the baselines, under context masking,
//! and beside its ablation models, and writes `report.json` and `report.md` into its directory.

use super::data::samples_of;
use parkdiffusion::model_report::{Trained, build, find_config, report_markdown};
use parkdiffusion::train::checkpoint::load_model;
use parkdiffusion::{Error, Result};
use std::path::{Path, PathBuf};

fn trained(dir: &Path) -> Result<Trained> {
    let (model, checkpoint) = load_model(dir)?;
    Ok(Trained { dir: dir.to_path_buf(), model, checkpoint })
}

/// The command that trains `t` again: with the matching file under `configs`, or with the
/// settings recorded in its checkpoint.
fn train_command(t: &Trained, configs: &Path, samples_arg: &str) -> String {
    let config = find_config(configs, &t.checkpoint.training).map_or_else(
        || format!("<the \"training\" object of {}/config.json>", t.dir.display()),
        |(path, seed)| format!("{}{}", path.display(), seed.map_or(String::new(), |s| format!(" --seed {s}"))),
    );
    format!("cargo run --release -- train --config {config} --out {}{samples_arg}", t.dir.display())
}

pub fn run(model: &Path, ablations: &[PathBuf], configs: &Path, samples: Option<PathBuf>) -> Result<()> {
    let main = trained(model)?;
    let ablations = ablations.iter().map(|d| trained(d)).collect::<Result<Vec<_>>>()?;
    let (set, hash) = samples_of(&Default::default(), samples.clone(), parkdiffusion::sample::SplitName::All)?;
    let samples_arg = samples.as_ref().map_or(String::new(), |s| format!(" --samples {}", s.display()));
    let mut reproduce: Vec<String> =
        std::iter::once(&main).chain(&ablations).map(|t| train_command(t, configs, &samples_arg)).collect();
    reproduce.insert(1, format!("cargo run --release -- calibrate --model {}{samples_arg}", model.display()));
    let listed: Vec<String> = ablations.iter().map(|t| t.dir.display().to_string()).collect();
    reproduce.push(format!(
        "cargo run --release -- report --model {}{}{samples_arg}",
        model.display(),
        if listed.is_empty() { String::new() } else { format!(" --ablations {}", listed.join(",")) }
    ));
    let report = build(&set, &hash, &main, &ablations, reproduce)?;
    let text = report_markdown(&report);
    print!("{text}");
    let md = model.join("report.md");
    std::fs::write(&md, text).map_err(|e| Error::io(&md, e))?;
    let json = model.join("report.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report).expect("reports serialise")).map_err(|e| Error::io(&json, e))?;
    eprintln!("wrote {} and {}", md.display(), json.display());
    Ok(())
}
