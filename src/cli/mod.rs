//! Subcommands. Each parses its arguments, calls the library and prints a table for people (and
//! writes JSON where asked); all errors come back as [`parkdiffusion::Error`].

mod bench;
mod calibrate;
mod data;
mod eval;
mod fold;
mod inspect;
mod load;
mod report;
mod samples;
mod serve;
mod train;

use clap::{Parser, Subcommand};
use parkdiffusion::Result;
use std::path::{Path, PathBuf};

/// Where a command's figures go: `--json FILE` writes them to FILE as well as printing the table
/// for people; `--json -` prints only the JSON, on standard output, for tools.
pub struct Output<'a>(Option<&'a Path>);

impl Output<'_> {
    /// Whether the table for people is printed.
    pub fn table(&self) -> bool {
        self.0 != Some(Path::new("-"))
    }

    pub fn json(&self, value: &impl serde::Serialize) -> Result<()> {
        let text = serde_json::to_string_pretty(value).expect("figures serialise") + "\n";
        match self.0 {
            None => Ok(()),
            Some(p) if p == Path::new("-") => {
                print!("{text}");
                Ok(())
            }
            Some(p) => parkdiffusion::error::write_atomic(p, text.as_bytes()),
        }
    }
}

#[derive(Parser)]
#[command(
    name = "parkdiffusion",
    version,
    about = "ParkDiffusion: multi-agent, multi-modal trajectory prediction for parking lots"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate recordings of the Dragon Lake lot and write them as DLP files.
    Simulate {
        #[arg(long)]
        out: PathBuf,
        #[arg(long, default_value_t = 30)]
        recordings: usize,
        /// Minutes per recording (default: 10,596 frames, as the real set's 317,873 over 30).
        #[arg(long)]
        minutes: Option<f64>,
        #[arg(long, default_value_t = 2026)]
        seed: u64,
        /// Write the files gzip-compressed (`.json.gz`, about a third of the size; every command
        /// reads them as they are).
        #[arg(long)]
        gzip: bool,
    },
    /// Summarise what a reader finds in a data directory (or table file).
    Inspect {
        /// The data (or give it with --data).
        dir: Option<PathBuf>,
        #[command(flatten)]
        source: parkdiffusion::data::Source,
        /// Also write the summary as JSON to this file (`-`: only the JSON, on standard output).
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Build the paper's ego-centric samples and cache them in a binary file.
    Samples {
        #[command(flatten)]
        source: parkdiffusion::data::Source,
        #[arg(long)]
        out: PathBuf,
        /// Also write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Train ParkDiffusion (two stages) and write a checkpoint directory.
    Train {
        #[command(flatten)]
        source: parkdiffusion::data::Source,
        /// A sample cache written by `samples` (instead of --data).
        #[arg(long, conflicts_with = "data")]
        samples: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
        /// A JSON file with training settings (see `TrainConfig`).
        #[arg(long)]
        config: Option<PathBuf>,
        /// The seed of every random draw, instead of the configuration's (to repeat one
        /// configuration with other seeds).
        #[arg(long)]
        seed: Option<u64>,
        /// Continue the run in --out where it stopped, exactly as if it had not (weights, optimizer
        /// state, learning rate, random draws); the epoch counts may be raised to train longer.
        #[arg(long)]
        resume: bool,
    },
    /// Choose a trained model's inference steps (the fewest within 3 % of the trained count's
    /// minFDE) and one temperature per class for its mode probabilities, on the validation split,
    /// and write them into its config.json.
    Calibrate {
        #[arg(long, default_value = "models/parkdiffusion-sim")]
        model: PathBuf,
        #[command(flatten)]
        source: parkdiffusion::data::Source,
        /// A sample cache written by `samples` (instead of --data).
        #[arg(long, conflicts_with = "data")]
        samples: Option<PathBuf>,
        /// Also write the figures as JSON to this file (`-`: only the JSON, on standard output).
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Latency and throughput of the model (prints figures, asserts nothing).
    Bench {
        /// A trained model directory; default: the untrained default configuration.
        #[arg(long)]
        model: Option<PathBuf>,
        #[command(flatten)]
        source: parkdiffusion::data::Source,
        #[arg(long, conflicts_with = "data")]
        samples: Option<PathBuf>,
        /// Milliseconds between the single-scene predictions, as a planner's stream leaves them
        /// (0: back to back); scenes that come apart are predicted slower than back to back.
        #[arg(long, default_value_t = 0)]
        pause_ms: u64,
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Score a trained model against the baselines, under context masking and beside its
    /// ablations; write report.json and report.md into its directory.
    Report {
        #[arg(long, default_value = "models/parkdiffusion-sim")]
        model: PathBuf,
        /// Ablation model directories, comma-separated, in Table III order.
        #[arg(long, value_delimiter = ',')]
        ablations: Vec<PathBuf>,
        /// Where the training configuration files live (to name them in the reproducing commands).
        #[arg(long, default_value = "models/configs")]
        configs: PathBuf,
        #[arg(long)]
        samples: Option<PathBuf>,
    },
    /// Serve the HTTP API, Swagger UI at /docs and the demo page.
    Serve {
        #[arg(long, default_value = "127.0.0.1:8080")]
        addr: String,
        #[arg(long, default_value = "models/parkdiffusion-sim")]
        model: PathBuf,
        #[command(flatten)]
        source: parkdiffusion::data::Source,
        /// A JSON file naming several models and datasets to serve at once (instead of --model
        /// and the data flags): {"models": [{"name", "dir"}], "datasets": [{"name", "model", "source": {…}}]}.
        #[arg(long)]
        datasets: Option<PathBuf>,
        /// The split whose scenes are browsed and scored (all of them take ~0.8 GB for the default set).
        #[arg(long, value_enum, default_value_t = parkdiffusion::sample::SplitName::Val)]
        split: parkdiffusion::sample::SplitName,
        #[command(flatten)]
        server: serve::ServerFlags,
    },
    /// Load-test the server on loopback: predictions in closed and open loops, stream sessions, a hostile mix (prints figures, asserts nothing).
    Loadtest {
        #[arg(long, default_value = "models/parkdiffusion-sim")]
        model: PathBuf,
        /// Agents in the posted scene.
        #[arg(long, default_value_t = 25)]
        agents: usize,
        /// Seconds at each level.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Requests a second of the open-loop level.
        #[arg(long, default_value_t = 100.0)]
        rate: f64,
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Write the API's OpenAPI document (openapi/openapi.json is this output).
    Openapi {
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// One leave-one-out fold of a pedestrian benchmark (DIR/{train,val,test}/*.txt) under the
    /// standard protocol: trains with a stated budget, scores the model and constant velocity on
    /// the test tables, prints the standard table.
    Fold {
        /// The fold's folder.
        #[arg(long)]
        data: PathBuf,
        /// The training configuration [default: K = 20, 6,000 samples per epoch, 2 + 3 epochs].
        #[arg(long)]
        config: Option<PathBuf>,
        /// Where the trained model goes.
        #[arg(long)]
        out: PathBuf,
        /// Writes the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Score predictors with the paper's metrics (Table I and Table V layouts, mode probabilities,
    /// feasibility, scene figures).
    Eval {
        /// Predictors, comma-separated: cv, ekf, model (with --model).
        #[arg(long, value_delimiter = ',', default_value = "cv,ekf")]
        predictor: Vec<String>,
        /// A trained model directory, for `--predictor model`.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Hide this percentage of each sample's polylines from the model (context masking).
        #[arg(long, default_value_t = 0.0)]
        hide_polylines: f64,
        /// K: modes predicted, up to the trained K (default: the trained K).
        #[arg(long)]
        modes: Option<usize>,
        /// Denoising steps (default: the model's inference steps).
        #[arg(long)]
        steps: Option<usize>,
        /// Score every predictor a second time with its vehicles' and cyclists' modes held to
        /// ||a|| <= 0.7 g after the fact, the bound of the model's kinematic layers.
        #[arg(long)]
        held: bool,
        #[command(flatten)]
        source: parkdiffusion::data::Source,
        /// A sample cache written by `samples` (instead of --data).
        #[arg(long, conflicts_with = "data")]
        samples: Option<PathBuf>,
        #[arg(long, value_enum, default_value_t = parkdiffusion::sample::SplitName::Val)]
        split: parkdiffusion::sample::SplitName,
        /// samples: every agent of every sample (the paper's); once: every agent once per window start.
        #[arg(long, value_enum, default_value_t = parkdiffusion::eval::Protocol::Samples)]
        protocol: parkdiffusion::eval::Protocol,
        #[arg(long)]
        json: Option<PathBuf>,
        /// One JSON line per scored agent (world frame) for other tools.
        #[arg(long)]
        dump: Option<PathBuf>,
    },
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Simulate { out, recordings, minutes, seed, gzip } => data::simulate(&out, recordings, minutes, seed, gzip),
        Command::Inspect { dir, source, json } => inspect::run(dir, &source, Output(json.as_deref())),
        Command::Samples { source, out, json } => samples::run(&source, &out, Output(json.as_deref())),
        Command::Report { model, ablations, configs, samples } => report::run(&model, &ablations, &configs, samples),
        Command::Serve { addr, model, source, datasets, split, server } => {
            serve::serve(serve::ServeArgs { addr, model, source, datasets, split, server })
        }
        Command::Loadtest { model, agents, seconds, rate, json } => {
            load::run(load::LoadArgs { model, agents, seconds, rate, json })
        }
        Command::Calibrate { model, source, samples, json } => calibrate::run(&model, &source, samples, Output(json.as_deref())),
        Command::Openapi { out } => serve::openapi(out.as_deref()),
        Command::Bench { model, source, samples, pause_ms, json } => {
            bench::run(model, &source, samples, pause_ms, Output(json.as_deref()))
        }
        Command::Train { source, samples, out, config, seed, resume } => {
            train::run(&source, samples, &out, config.as_deref(), seed, resume)
        }
        Command::Fold { data, config, out, json } => fold::run(&data, config.as_deref(), &out, Output(json.as_deref())),
        Command::Eval { predictor, model, hide_polylines, modes, steps, held, source, samples, split, protocol, json, dump } => {
            let scope = parkdiffusion::eval::Scope { split, limit: None, protocol };
            let how = eval::Inference { modes, steps, hide_percent: hide_polylines, held };
            eval::run(&predictor, model, how, &source, samples, scope, json, dump)
        }
    }
}
