//! Where a command's data comes from: `--data` in one format (`--format dlp|ind|table`) with that
//! format's options, the sample settings and the validation recordings. Every command that reads
//! data takes these flags, so all of them work the same way on each format.

use parkdiffusion::formats::{dlp, ind, table};
use parkdiffusion::sample::SampleConfig;
use parkdiffusion::scene::{AgentType, Recording};
use parkdiffusion::{Error, Result};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// Dragon Lake Parking JSON (FORMATS.md §1).
    #[default]
    Dlp,
    /// inD CSV with Lanelet2 maps (§2).
    Ind,
    /// Plain `frame agent x y` tables (§3).
    Table,
}

impl Format {
    pub fn name(self) -> &'static str {
        match self {
            Format::Dlp => "dlp",
            Format::Ind => "ind",
            Format::Table => "table",
        }
    }
}

/// The flags, and the same fields in JSON (`serve --datasets`).
#[derive(clap::Args, Clone, Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Source {
    /// The data: a DLP or inD directory, or a table file or directory of tables. Default: the
    /// built-in simulated DLP set in data/dlp-sim, made on first use.
    #[arg(long)]
    pub data: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = Format::Dlp)]
    pub format: Format,
    /// inD: the location ids to read, comma-separated (default: all); 1,2 merges Bendplatz and
    /// Frankenburg as the paper does.
    #[arg(long, value_delimiter = ',')]
    pub locations: Vec<u32>,
    /// inD: the Lanelet2 map (default: found beside the data).
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Tables: frame ids per step (default: inferred from the rows).
    #[arg(long)]
    pub frame_step: Option<u64>,
    /// Tables: seconds per step [default: 0.4].
    #[arg(long)]
    pub time_step: Option<f64>,
    /// Tables: the type of every agent, as DLP spells it [default: Pedestrian].
    #[arg(long)]
    pub agent_type: Option<String>,
    /// Tables: the 0-based column that holds each row's agent type instead.
    #[arg(long)]
    pub type_column: Option<usize>,
    /// Sample settings (JSON with fields of SampleConfig: history, future, dt, radius, limits,
    /// stride, centre = vehicles | agents …); default: the paper's.
    #[arg(long)]
    pub sample_config: Option<PathBuf>,
    /// Recordings for validation, comma-separated; default: every tenth by name (or the `val/`
    /// folder where the data has train/, val/ and test/ folders).
    #[arg(long, value_delimiter = ',')]
    pub val: Vec<String>,
    /// Recordings for test, comma-separated, reserved for published figures; default: the fifth
    /// of every ten by name (or the `test/` folder).
    #[arg(long, value_delimiter = ',')]
    pub test: Vec<String>,
}

/// One recording as read, with what the reader met besides it, for people and as JSON.
pub struct Read {
    pub recording: Recording,
    pub notes: String,
    pub report: serde_json::Value,
}

impl Source {
    pub fn sample_config(&self) -> Result<SampleConfig> {
        let cfg: SampleConfig =
            self.sample_config.as_deref().map(parkdiffusion::error::read_json).transpose()?.unwrap_or_default();
        cfg.validate()?;
        Ok(cfg)
    }

    /// The split of recordings `names`: by folders where the data comes in train/, val/ and
    /// test/ folders, else the chosen or default recordings.
    pub fn split(&self, names: &[String]) -> Result<parkdiffusion::sample::Split> {
        use parkdiffusion::sample::Split;
        match Split::by_folders(names) {
            Some(split) => Ok(split),
            None => Split::choose(names, &self.val, &self.test),
        }
    }

    fn table_options(&self) -> Result<table::TableOptions> {
        let defaults = table::TableOptions::default();
        let agent_type = match &self.agent_type {
            None => defaults.agent_type,
            Some(name) => AgentType::from_name(name).ok_or_else(|| {
                let known: Vec<&str> = AgentType::ALL.iter().map(|t| t.name()).collect();
                Error::Invalid(format!("--agent-type: unknown type `{name}` (known: {})", known.join(", ")))
            })?,
        };
        Ok(table::TableOptions {
            frame_step: self.frame_step,
            time_step: self.time_step.unwrap_or(defaults.time_step),
            agent_type,
            type_column: self.type_column,
        })
    }

    /// Reads every recording of `dir` in this format (in parallel, with a progress bar).
    pub fn read(&self, dir: &Path) -> Result<Vec<Read>> {
        use rayon::prelude::*;
        let none = |what: &str| Err(Error::format(dir, "directory", format!("no {what} found")));
        let jobs: Vec<PathBuf> = match self.format {
            Format::Dlp => dlp::recording_names(dir)?.into_iter().map(PathBuf::from).collect(),
            Format::Ind => {
                let mut ids = Vec::new();
                for id in ind::recording_ids(dir)? {
                    let meta = ind::read_meta(dir, &id)?;
                    if self.locations.is_empty() || self.locations.contains(&meta.location) {
                        ids.push(PathBuf::from(id));
                    }
                }
                ids
            }
            Format::Table if dir.is_file() => vec![dir.to_path_buf()],
            Format::Table => table_files(dir)?,
        };
        if jobs.is_empty() {
            return match self.format {
                Format::Dlp => none("DLP recording (no file named *_scene.json)"),
                Format::Ind if !self.locations.is_empty() => none(&format!("inD recording at locations {:?}", self.locations)),
                Format::Ind => none("inD recording (no file named XX_tracks.csv)"),
                Format::Table => none("table (no .txt, .csv, .tsv or .dat file)"),
            };
        }
        let options = self.table_options()?;
        let bar = parkdiffusion::eval::progress(jobs.len() as u64, "reading");
        let read = jobs
            .par_iter()
            .map(|job| {
                let name = job.to_string_lossy();
                let r = match self.format {
                    Format::Dlp => dlp::read_recording(dir, &name).map(|r| noted(r, dlp_notes)),
                    Format::Ind => ind::read_recording(dir, &name, self.map.as_deref()).map(|r| {
                        noted(r, |m| {
                            format!("location {}, map {}: not drawn {:?}", m.meta.location, m.map_file.display(), m.map.not_drawn)
                        })
                    }),
                    Format::Table => table::read_table(job, &options).map(|r| {
                        noted(r, |t| format!("frame step {}, {} tracks split at gaps", t.frame_step, t.tracks_split_at_gaps))
                    }),
                };
                bar.inc(1);
                r
            })
            .collect::<Result<Vec<_>>>();
        bar.finish_and_clear();
        read
    }
}

fn noted<R: serde::Serialize>((recording, report): (Recording, R), notes: impl Fn(&R) -> String) -> Read {
    Read { notes: notes(&report), report: serde_json::to_value(&report).expect("reports serialise"), recording }
}

/// The tables of a directory: its .txt, .csv, .tsv and .dat files, sorted.
fn table_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| ["txt", "csv", "tsv", "dat"].iter().any(|k| x == *k)))
        .collect();
    files.sort();
    Ok(files)
}

fn dlp_notes(r: &dlp::ReadReport) -> String {
    let mut parts = Vec::new();
    for (name, n) in &r.unknown_types {
        parts.push(format!("{n} of unknown type \"{name}\" read as Undefined"));
    }
    if r.unlinked_frames > 0 {
        parts.push(format!("{} frames outside the frame chain", r.unlinked_frames));
    }
    if r.unlinked_instances > 0 {
        parts.push(format!("{} instances no agent links to", r.unlinked_instances));
    }
    if r.missing_acceleration > 0 {
        parts.push(format!("{} instances without acceleration (read as 0)", r.missing_acceleration));
    }
    if parts.is_empty() { "none".into() } else { parts.join("; ") }
}
