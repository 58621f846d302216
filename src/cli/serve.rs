//! `parkdiffusion serve`: the HTTP API and the demo page with a trained model and a DLP dataset
//! (by default the shipped model and the built-in simulated set, made on first start), and
//! `parkdiffusion openapi`: the API's OpenAPI document.

use super::data::{DEFAULT_DATA, load_split};
use super::source::Source;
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
    /// The split whose scenes are served.
    pub split: SplitName,
    pub config: ServerConfig,
}

fn served_model(dir: &Path) -> Result<ServedModel> {
    let (model, checkpoint) = load_model(dir)?;
    let report_path = dir.join("report.json");
    let report = report_path.exists().then(|| parkdiffusion::error::read_json(&report_path)).transpose()?;
    let name = dir.file_name().map_or("model".into(), |n| n.to_string_lossy().to_string());
    Ok(ServedModel { name, parameters: parameter_count(dir)?, model, checkpoint, report })
}

pub fn serve(args: ServeArgs) -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,tower_http=info".into()))
        .init();
    // A bad model fails now, before anything listens.
    let model = Arc::new(served_model(&args.model)?);
    let runtime = tokio::runtime::Runtime::new().map_err(|e| Error::Invalid(format!("starting the runtime: {e}")))?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(&args.addr)
            .await
            .map_err(|e| Error::Invalid(format!("--addr {}: cannot listen there: {e}", args.addr)))?;
        let addr = listener.local_addr().map_err(|e| Error::Invalid(format!("--addr: {e}")))?;
        let state = AppState::new(args.config);
        let loading = state.clone();
        let (source, split) = (args.source, args.split);
        // Alive at once, ready once the data is loaded (the first start simulates it).
        tokio::task::spawn_blocking(move || {
            let name = source
                .data
                .as_deref()
                .unwrap_or(Path::new(DEFAULT_DATA))
                .file_name()
                .map_or("data".into(), |n| n.to_string_lossy().to_string());
            match load_split(&source, None, split) {
                Ok((set, hash)) => {
                    loading.set_loaded(Loaded { model, datasets: vec![Arc::new(Dataset { name, set: Arc::new(set), hash })] });
                    tracing::info!("ready: model and dataset loaded");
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
