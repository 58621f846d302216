//! `parkdiffusion serve`: the HTTP API and the demo page with trained models and datasets (by
//! default the shipped model and the built-in simulated set, made on first start; or several of
//! each from a `--datasets` file), and
//! `parkdiffusion openapi`: the API's OpenAPI document.

use parkdiffusion::data::builtin::DEFAULT_DATA;
use parkdiffusion::data::{Source, load_samples};
use parkdiffusion::api::{AppState, Dataset, Loaded, ServedModel, ServerConfig};
use parkdiffusion::sample::SplitName;
use parkdiffusion::train::checkpoint::{load_model, parameter_count};
use parkdiffusion::{Error, Result};
use std::path::{Path, PathBuf};
use std::sync::Arc;

pub struct ServeArgs {
    pub addr: String,
    pub model: PathBuf,
    pub source: Source,
    /// A file naming several models and datasets (replaces `model` and `source`).
    pub datasets: Option<PathBuf>,
    /// The split whose scenes are served.
    pub split: SplitName,
    pub config: ServerConfig,
}

/// `serve --datasets FILE`: the models (the first is the default for posted scenes) and the
/// datasets, each naming the model that serves it; a dataset's samples are built with its
/// model's sample settings.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Served {
    models: Vec<ModelEntry>,
    datasets: Vec<DatasetEntry>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct ModelEntry {
    name: String,
    dir: PathBuf,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct DatasetEntry {
    name: String,
    model: String,
    #[serde(default)]
    source: Source,
}

fn served_model(name: String, dir: &Path) -> Result<ServedModel> {
    let (model, checkpoint) = load_model(dir)?;
    let report_path = dir.join("report.json");
    let report = report_path.exists().then(|| parkdiffusion::error::read_json(&report_path)).transpose()?;
    Ok(ServedModel { name, parameters: parameter_count(dir)?, model, checkpoint, report })
}

/// What to serve: from `--datasets`, or the one model and the one dataset of the flags.
fn plan(args: &ServeArgs) -> Result<(Vec<Arc<ServedModel>>, Vec<DatasetEntry>)> {
    let file = match &args.datasets {
        Some(path) => parkdiffusion::error::read_json::<Served>(path)?,
        None => {
            let name = |p: &Path, default: &str| p.file_name().map_or(default.into(), |n| n.to_string_lossy().to_string());
            let model = name(&args.model, "model");
            let data = name(args.source.data.as_deref().unwrap_or(Path::new(DEFAULT_DATA)), "data");
            Served {
                models: vec![ModelEntry { name: model.clone(), dir: args.model.clone() }],
                datasets: vec![DatasetEntry { name: data, model, source: args.source.clone() }],
            }
        }
    };
    let at = || args.datasets.as_deref().map_or("--model".to_string(), |p| p.display().to_string());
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

pub fn serve(args: ServeArgs) -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,tower_http=info".into()))
        .init();
    // Bad models or a bad datasets file fail now, before anything listens.
    let (models, datasets) = plan(&args)?;
    let runtime = tokio::runtime::Runtime::new().map_err(|e| Error::Invalid(format!("starting the runtime: {e}")))?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(&args.addr)
            .await
            .map_err(|e| Error::Invalid(format!("--addr {}: cannot listen there: {e}", args.addr)))?;
        let addr = listener.local_addr().map_err(|e| Error::Invalid(format!("--addr: {e}")))?;
        let state = AppState::new(args.config);
        let loading = state.clone();
        let split = args.split;
        // Alive at once, ready once the data is loaded (the first start simulates it).
        tokio::task::spawn_blocking(move || {
            let load = |d: DatasetEntry| -> Result<Arc<Dataset>> {
                let model = models.iter().find(|m| m.name == d.model).expect("checked by plan");
                let (set, hash) = load_samples(&d.source, &model.checkpoint.model.sample, split)?;
                let format = d.source.format.name().to_string();
                Ok(Arc::new(Dataset { name: d.name, format, model: d.model, set: Arc::new(set), hash }))
            };
            match datasets.into_iter().map(load).collect::<Result<Vec<_>>>() {
                Ok(datasets) => {
                    loading.set_loaded(Loaded { models, datasets });
                    tracing::info!("ready: models and datasets loaded");
                }
                Err(e) => {
                    eprintln!("error: {e}");
                    std::process::exit(1);
                }
            }
        });
        println!("ParkDiffusion is serving on http://{addr}/ (the demo) — API docs at http://{addr}/docs");
        parkdiffusion::api::serve(state, listener).await.map_err(|e| Error::Invalid(format!("serving: {e}")))
    })
}

/// Writes the OpenAPI document to `out` (or prints it).
pub fn openapi(out: Option<&Path>) -> Result<()> {
    let text = parkdiffusion::api::openapi().to_pretty_json().map_err(|e| Error::Invalid(format!("openapi: {e}")))? + "\n";
    match out {
        Some(path) => std::fs::write(path, text).map_err(|e| Error::io(path, e)),
        None => {
            print!("{text}");
            Ok(())
        }
    }
}
