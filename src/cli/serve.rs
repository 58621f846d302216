//! `parkdiffusion serve`: the HTTP API and the demo page with trained models and datasets (by
//! default the shipped model and the built-in simulated set, its served split made on first
//! start; or several of each from a `--datasets` file), and
//! `parkdiffusion openapi`: the API's OpenAPI document.

use parkdiffusion::api::catalog::{load_dataset, plan};
use parkdiffusion::api::{AppState, Loaded, ServerConfig};
use parkdiffusion::data::Source;
use parkdiffusion::sample::SplitName;
use parkdiffusion::{Error, Result};
use std::path::{Path, PathBuf};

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

pub fn serve(args: ServeArgs) -> Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,tower_http=info".into()))
        .init();
    // Bad models or a bad datasets file fail now, before anything listens.
    let (models, datasets) = plan(args.datasets.as_deref(), &args.model, &args.source)?;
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
            let loaded = datasets
                .into_iter()
                .map(|d| load_dataset(d, &models, split).map(std::sync::Arc::new))
                .collect::<Result<Vec<_>>>();
            match loaded {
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
