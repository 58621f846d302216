//! What a server serves: trained models and datasets, either the one model and data source of the
//! command line or several of each from a catalogue file —
//! `{"models": [{"name", "dir"}], "datasets": [{"name", "model", "source"}]}` — where each
//! dataset names the model that predicts its scenes and is built with that model's sample
//! settings. Everything is checked before a server listens; datasets load later, off the runtime.

use super::{Dataset, ServedModel};
use crate::data::builtin::DEFAULT_DATA;
use crate::data::{Source, load_samples};
use crate::sample::SplitName;
use crate::train::checkpoint::{load_model, parameter_count};
use crate::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Catalogue {
    models: Vec<ModelEntry>,
    datasets: Vec<DatasetEntry>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelEntry {
    name: String,
    dir: PathBuf,
}

/// A dataset to serve: its name, the model that predicts it, and where its data comes from.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetEntry {
    pub name: String,
    pub model: String,
    #[serde(default)]
    pub source: Source,
}

/// A trained model directory, loaded for serving under `name`.
pub fn served_model(name: String, dir: &Path) -> Result<ServedModel> {
    let (model, checkpoint) = load_model(dir)?;
    let report_path = dir.join("report.json");
    let report = report_path.exists().then(|| crate::error::read_json(&report_path)).transpose()?;
    let weights = dir.join(crate::train::checkpoint::WEIGHTS);
    let bytes = crate::error::read_file(&weights)?;
    let checkpoint_hash = sha1_smol::Sha1::from(&bytes).digest().to_string()[..16].to_string();
    Ok(ServedModel { name, parameters: parameter_count(dir)?, model, checkpoint, checkpoint_hash, report })
}

/// The models (loaded) and datasets (not yet) to serve: from the catalogue file when given, else
/// the model in `model_dir` with the data of `source`.
pub fn plan(catalogue: Option<&Path>, model_dir: &Path, source: &Source) -> Result<(Vec<Arc<ServedModel>>, Vec<DatasetEntry>)> {
    let file = match catalogue {
        Some(path) => crate::error::read_json::<Catalogue>(path)?,
        None => {
            let name = |p: &Path, default: &str| p.file_name().map_or(default.into(), |n| n.to_string_lossy().to_string());
            let model = name(model_dir, "model");
            let data = name(source.data.as_deref().unwrap_or(Path::new(DEFAULT_DATA)), "data");
            Catalogue {
                models: vec![ModelEntry { name: model.clone(), dir: model_dir.to_path_buf() }],
                datasets: vec![DatasetEntry { name: data, model, source: source.clone() }],
            }
        }
    };
    let at = || catalogue.map_or(model_dir.display().to_string(), |p| p.display().to_string());
    if file.models.is_empty() || file.datasets.is_empty() {
        return Err(Error::Invalid(format!("{}: name at least one model and one dataset", at())));
    }
    let models = file.models.iter().map(|m| served_model(m.name.clone(), &m.dir).map(Arc::new)).collect::<Result<Vec<_>>>()?;
    for d in &file.datasets {
        let Some(m) = models.iter().find(|m| m.name == d.model) else {
            return Err(Error::Invalid(format!("{}: dataset `{}` names model `{}`, which is not listed", at(), d.name, d.model)));
        };
        if d.source.sample_config.is_some() && d.source.sample_config()? != m.checkpoint.model.sample {
            return Err(Error::Invalid(format!(
                "{}: dataset `{}` has other sample settings than model `{}`, which reads them as it was trained",
                at(),
                d.name,
                m.name
            )));
        }
    }
    Ok((models, file.datasets))
}

/// Loads the samples of `entry`'s split `split`, built with its model's sample settings.
pub fn load_dataset(entry: DatasetEntry, models: &[Arc<ServedModel>], split: SplitName) -> Result<Dataset> {
    let model = models
        .iter()
        .find(|m| m.name == entry.model)
        .ok_or_else(|| Error::Invalid(format!("dataset `{}` names model `{}`, which is not served", entry.name, entry.model)))?;
    let (set, hash) = load_samples(&entry.source, &model.checkpoint.model.sample, split)?;
    let format = entry.source.format.name().to_string();
    Ok(Dataset { name: entry.name, format, model: entry.model, set: Arc::new(set), hash, source: entry.source })
}
