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
    pub server: ServerFlags,
}

#[derive(Clone, Copy, Debug, clap::ValueEnum)]
pub enum LogFormat {
    Text,
    Json,
}

fn d() -> ServerConfig {
    ServerConfig::default()
}

fn ms(d: std::time::Duration) -> u64 {
    d.as_millis() as u64
}

/// The server's limits and timeouts (defaults: [`ServerConfig::default`]).
#[derive(clap::Args, Debug)]
pub struct ServerFlags {
    /// Largest request body, bytes.
    #[arg(long, default_value_t = d().body_limit)]
    body_limit: usize,
    /// Origins allowed to call the API from a browser (CORS); repeat or comma-separate.
    #[arg(long, value_delimiter = ',')]
    cors_origin: Vec<String>,
    /// Agents in inference at once; beyond, requests wait briefly, then get 429.
    #[arg(long, default_value_t = d().inference_agents)]
    inference_agents: u32,
    /// Server-side limit on one prediction, milliseconds.
    #[arg(long, default_value_t = ms(d().timeout))]
    timeout_ms: u64,
    /// A connection whose request headers take longer is closed, milliseconds.
    #[arg(long, default_value_t = ms(d().header_timeout))]
    header_timeout_ms: u64,
    /// A request whose body takes longer is answered 408, milliseconds.
    #[arg(long, default_value_t = ms(d().body_timeout))]
    body_timeout_ms: u64,
    /// Connections served at once.
    #[arg(long, default_value_t = d().max_connections)]
    max_connections: usize,
    /// After SIGINT / SIGTERM, how long requests in flight may finish, milliseconds.
    #[arg(long, default_value_t = ms(d().shutdown_grace))]
    shutdown_grace_ms: u64,
    /// Stream sessions open at once.
    #[arg(long, default_value_t = d().max_streams)]
    max_streams: usize,
    /// A stream session silent this long is closed, milliseconds.
    #[arg(long, default_value_t = ms(d().stream_idle))]
    stream_idle_ms: u64,
    /// Log lines on standard error as text or as one JSON object each.
    #[arg(long, value_enum, default_value_t = LogFormat::Text)]
    log_format: LogFormat,
}

impl ServerFlags {
    fn config(&self) -> ServerConfig {
        let ms = std::time::Duration::from_millis;
        ServerConfig {
            body_limit: self.body_limit,
            cors_origins: self.cors_origin.clone(),
            inference_agents: self.inference_agents,
            timeout: ms(self.timeout_ms),
            header_timeout: ms(self.header_timeout_ms),
            body_timeout: ms(self.body_timeout_ms),
            max_connections: self.max_connections,
            shutdown_grace: ms(self.shutdown_grace_ms),
            max_streams: self.max_streams,
            stream_idle: ms(self.stream_idle_ms),
            ..ServerConfig::default()
        }
    }
}

fn init_logs(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info,tower_http=info".into());
    use std::io::IsTerminal;
    // Colours only for a person at a terminal, not in files or collectors.
    let logs =
        tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(std::io::stderr().is_terminal());
    match format {
        LogFormat::Text => logs.init(),
        LogFormat::Json => logs.json().init(),
    }
}

pub fn serve(args: ServeArgs) -> Result<()> {
    init_logs(args.server.log_format);
    // Bad models or a bad datasets file fail now, before anything listens.
    let (models, datasets) = plan(args.datasets.as_deref(), &args.model, &args.source)?;
    let runtime = tokio::runtime::Runtime::new().map_err(|e| Error::Invalid(format!("starting the runtime: {e}")))?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(&args.addr)
            .await
            .map_err(|e| Error::Invalid(format!("--addr {}: cannot listen there: {e}", args.addr)))?;
        let addr = listener.local_addr().map_err(|e| Error::Invalid(format!("--addr: {e}")))?;
        let state = AppState::new(args.server.config());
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
                    std::process::exit(e.exit_code());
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
