//! A data source: a directory (or table file) in one format with that format's options, the sample
//! settings, and the split. Every format implements one reader contract ([`Reader`]: list the
//! recordings, read one with a report of what the reader met); a new format is its reader and
//! one arm of [`Source::reader`]. Where the data comes in `train/`, `val/` and `test/` folders,
//! the folders are the split and recordings are named `folder/name`.

use crate::formats::{dlp, ind, table};
use crate::sample::{SampleConfig, Split};
use crate::scene::{AgentType, Recording};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, clap::ValueEnum, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// Dragon Lake Parking JSON: five files per recording.
    #[default]
    Dlp,
    /// inD CSV (tracks, tracksMeta, recordingMeta) with Lanelet2 maps.
    Ind,
    /// Plain `frame agent x y` tables, one file per recording.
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

/// The folders that define a split when the data comes in them.
const SPLIT_FOLDERS: [&str; 3] = ["train", "val", "test"];

/// The data options, as command-line flags and as the same fields in JSON (several datasets
/// served at once).
#[derive(clap::Args, Clone, Debug, Default, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Source {
    /// The data: a DLP or inD directory, or a table file or directory of tables (with train/,
    /// val/ and test/ folders, those are the split). Default: the built-in simulated DLP set in
    /// data/dlp-sim, made on first use.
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
    /// Recordings for validation, comma-separated; default: every tenth by name.
    #[arg(long, value_delimiter = ',')]
    pub val: Vec<String>,
    /// Recordings for test, comma-separated, reserved for published figures; default: the fifth
    /// of every ten by name.
    #[arg(long, value_delimiter = ',')]
    pub test: Vec<String>,
}

/// One recording as read, with what the reader met besides it, for people and as JSON.
pub struct Read {
    pub recording: Recording,
    pub notes: String,
    pub report: serde_json::Value,
}

/// The contract of every format's reader.
pub trait Reader: Sync {
    /// The names of the recordings in `dir`, sorted.
    fn list(&self, dir: &Path) -> Result<Vec<String>>;
    /// Recording `name` of `dir`.
    fn read(&self, dir: &Path, name: &str) -> Result<Read>;
}

impl Source {
    pub fn sample_config(&self) -> Result<SampleConfig> {
        let cfg: SampleConfig = self.sample_config.as_deref().map(crate::error::read_json).transpose()?.unwrap_or_default();
        cfg.validate()?;
        Ok(cfg)
    }

    /// This format's reader, with its options.
    pub fn reader(&self) -> Result<Box<dyn Reader>> {
        Ok(match self.format {
            Format::Dlp => Box::new(DlpReader),
            Format::Ind => Box::new(IndReader { locations: self.locations.clone(), map: self.map.clone() }),
            Format::Table => Box::new(TableReader { options: self.table_options()? }),
        })
    }

    /// The split of recordings `names`: by folders where the data comes in train/, val/ and
    /// test/ folders, else the chosen or default recordings.
    pub fn split(&self, names: &[String]) -> Result<Split> {
        match Split::by_folders(names) {
            Some(split) => Ok(split),
            None => Split::choose(names, &self.val, &self.test),
        }
    }

    /// The recordings of `dir`, as the reader names them (prefixed `folder/` where the split comes
    /// by folders); the recordings read carry their own names (a table's: its file stem).
    pub fn list(&self, dir: &Path) -> Result<Vec<String>> {
        let reader = self.reader()?;
        let folders: Vec<&str> = SPLIT_FOLDERS.into_iter().filter(|f| dir.join(f).is_dir()).collect();
        let names = if folders.is_empty() {
            reader.list(dir)?
        } else {
            let mut names = Vec::new();
            for f in folders {
                names.extend(reader.list(&dir.join(f))?.into_iter().map(|n| format!("{f}/{n}")));
            }
            names
        };
        if names.is_empty() {
            let what = match self.format {
                Format::Dlp => "no DLP recording found (no file named *_scene.json)".to_string(),
                Format::Ind if !self.locations.is_empty() => format!("no inD recording found at locations {:?}", self.locations),
                Format::Ind => "no inD recording found (no file named XX_tracks.csv)".to_string(),
                Format::Table => "no table found (no .txt, .csv, .tsv or .dat file)".to_string(),
            };
            return Err(Error::format(dir, "directory", what));
        }
        Ok(names)
    }

    /// Reads recordings `names` of `dir` in parallel, with a progress bar.
    pub fn read_some(&self, dir: &Path, names: &[String]) -> Result<Vec<Read>> {
        use rayon::prelude::*;
        let reader = self.reader()?;
        let bar = crate::progress::bar(names.len() as u64, "reading");
        let read = names
            .par_iter()
            .map(|name| {
                let r = match name.split_once('/') {
                    Some((folder, inner)) if SPLIT_FOLDERS.contains(&folder) => {
                        reader.read(&dir.join(folder), inner).map(|mut r| {
                            r.recording.name = format!("{folder}/{}", r.recording.name);
                            r
                        })
                    }
                    _ => reader.read(dir, name),
                };
                bar.inc(1);
                r
            })
            .collect::<Result<Vec<_>>>();
        bar.finish_and_clear();
        read
    }

    /// Reads every recording of `dir`.
    pub fn read(&self, dir: &Path) -> Result<Vec<Read>> {
        self.read_some(dir, &self.list(dir)?)
    }

    fn table_options(&self) -> Result<table::TableOptions> {
        let defaults = table::TableOptions::default();
        let agent_type = match &self.agent_type {
            None => defaults.agent_type,
            Some(name) => AgentType::from_name(name).ok_or_else(|| {
                let known: Vec<&str> = AgentType::ALL.iter().map(|t| t.name()).collect();
                Error::Invalid(format!("agent type: unknown type `{name}` (known: {})", known.join(", ")))
            })?,
        };
        Ok(table::TableOptions {
            frame_step: self.frame_step,
            time_step: self.time_step.unwrap_or(defaults.time_step),
            agent_type,
            type_column: self.type_column,
        })
    }
}

fn noted<R: serde::Serialize>((recording, report): (Recording, R), notes: impl Fn(&R) -> String) -> Read {
    Read { notes: notes(&report), report: serde_json::to_value(&report).expect("reports serialise"), recording }
}

struct DlpReader;

impl Reader for DlpReader {
    fn list(&self, dir: &Path) -> Result<Vec<String>> {
        dlp::recording_names(dir)
    }

    fn read(&self, dir: &Path, name: &str) -> Result<Read> {
        dlp::read_recording(dir, name).map(|r| noted(r, dlp_notes))
    }
}

struct IndReader {
    locations: Vec<u32>,
    map: Option<PathBuf>,
}

impl Reader for IndReader {
    fn list(&self, dir: &Path) -> Result<Vec<String>> {
        let mut ids = Vec::new();
        for id in ind::recording_ids(dir)? {
            if self.locations.is_empty() || self.locations.contains(&ind::read_meta(dir, &id)?.location) {
                ids.push(id);
            }
        }
        Ok(ids)
    }

    fn read(&self, dir: &Path, name: &str) -> Result<Read> {
        ind::read_recording(dir, name, self.map.as_deref()).map(|r| {
            noted(r, |m| format!("location {}, map {}: not drawn {:?}", m.meta.location, m.map_file.display(), m.map.not_drawn))
        })
    }
}

struct TableReader {
    options: table::TableOptions,
}

impl Reader for TableReader {
    /// A table file is one recording; a directory holds one per .txt, .csv, .tsv or .dat file.
    fn list(&self, dir: &Path) -> Result<Vec<String>> {
        if dir.is_file() {
            return Ok(vec![String::new()]);
        }
        let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
        let mut files: Vec<String> = entries
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.is_file() && p.extension().is_some_and(|x| ["txt", "csv", "tsv", "dat"].iter().any(|k| x == *k)))
            .filter_map(|p| Some(p.file_name()?.to_string_lossy().to_string()))
            .collect();
        files.sort();
        Ok(files)
    }

    fn read(&self, dir: &Path, name: &str) -> Result<Read> {
        let file = if name.is_empty() { dir.to_path_buf() } else { dir.join(name) };
        table::read_table(&file, &self.options)
            .map(|r| noted(r, |t| format!("frame step {}, {} tracks split at gaps", t.frame_step, t.tracks_split_at_gaps)))
    }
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
