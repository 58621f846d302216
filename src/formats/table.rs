//! Plain trajectory tables: whitespace- or tab-separated lines
//! `frame agent x y [more columns]`, x and y in metres, one file per recording, no map. What the
//! file does not say comes from [`TableOptions`]: the frame step (inferred when not given: the
//! smallest step between an agent's consecutive rows), the seconds per step, the agent type
//! (or a column holding it). Headings follow the direction of motion; speeds are the distance
//! per step (a table cannot tell reversing); sizes are zero. An agent missing from some frames
//! becomes one track per unbroken run.

use crate::scene::{AgentType, Map, Recording, Track};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TableOptions {
    /// Frame ids per step (10 in many pedestrian sets); `None`: inferred.
    pub frame_step: Option<u64>,
    /// Seconds per step.
    pub time_step: f64,
    /// The type of every agent, unless `type_column` is given.
    pub agent_type: AgentType,
    /// A 0-based column holding DLP type names (`Car`, `Pedestrian`, …).
    pub type_column: Option<usize>,
}

impl Default for TableOptions {
    fn default() -> TableOptions {
        TableOptions { frame_step: None, time_step: 0.4, agent_type: AgentType::Pedestrian, type_column: None }
    }
}

/// What reading a table found besides its tracks.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TableReport {
    pub rows: usize,
    pub frame_step: u64,
    /// Tracks that start again after a gap in their agent's frames.
    pub tracks_split_at_gaps: usize,
}

/// Steps a table may span from its first frame to its last: at 0.4 s, over four days (a drone
/// recording lasts minutes); more would only allocate frame times for nothing.
const MAX_STEPS: u64 = 1_000_000;

struct Row {
    line: usize,
    frame: u64,
    x: f64,
    y: f64,
    agent_type: AgentType,
}

/// A table's recordings are named after its file (without the extension).
pub fn read_table(file: &Path, opts: &TableOptions) -> Result<(Recording, TableReport)> {
    if opts.time_step.is_nan() || opts.time_step <= 0.0 {
        return Err(Error::Invalid(format!("time step: {} is not a positive number of seconds", opts.time_step)));
    }
    let text = std::fs::read_to_string(file).map_err(|e| Error::io(file, e))?;
    let mut agents: BTreeMap<String, Vec<Row>> = BTreeMap::new();
    let mut report = TableReport::default();
    for (i, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split_whitespace().collect();
        if fields.is_empty() || fields[0].starts_with('#') {
            continue;
        }
        let at = || format!("line {}", i + 1);
        let needed = opts.type_column.map_or(4, |c| (c + 1).max(4));
        if fields.len() < needed {
            return Err(Error::format(
                file,
                at(),
                format!("{} columns, expected frame, agent, x, y (at least {needed})", fields.len()),
            ));
        }
        let number = |k: usize, name: &str| -> Result<f64> {
            fields[k].parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| {
                Error::format(file, at(), format!("column {} ({name}): `{}` is not a finite number", k + 1, fields[k]))
            })
        };
        let frame = number(0, "frame")?;
        // Beyond 2^53 an f64 no longer holds every whole number.
        if frame < 0.0 || frame.fract() != 0.0 || frame > 9.007_199_254_740_992e15 {
            return Err(Error::format(file, at(), format!("column 1 (frame): `{}` is not a frame number", fields[0])));
        }
        let agent_type = match opts.type_column {
            None => opts.agent_type,
            Some(c) => AgentType::from_name(fields[c])
                .ok_or_else(|| Error::format(file, at(), format!("column {}: unknown agent type `{}`", c + 1, fields[c])))?,
        };
        let row = Row { line: i + 1, frame: frame as u64, x: number(2, "x")?, y: number(3, "y")?, agent_type };
        agents.entry(fields[1].to_string()).or_default().push(row);
        report.rows += 1;
    }
    if agents.is_empty() {
        return Err(Error::format(file, "line 1", "no rows"));
    }
    for rows in agents.values_mut() {
        rows.sort_by_key(|r| r.frame);
        if let Some(w) = rows.windows(2).find(|w| w[0].frame == w[1].frame) {
            return Err(Error::format(
                file,
                format!("line {}", w[1].line),
                format!("frame {} of this agent appears twice", w[1].frame),
            ));
        }
    }
    let step = match opts.frame_step {
        Some(0) => return Err(Error::Invalid("frame step: must be at least 1".into())),
        Some(s) => s,
        None => agents.values().flat_map(|r| r.windows(2).map(|w| w[1].frame - w[0].frame)).min().unwrap_or(1),
    };
    report.frame_step = step;
    let first = agents.values().map(|r| r[0].frame).min().expect("agents is not empty");
    let mut tracks = Vec::new();
    let mut last = 0;
    for rows in agents.values() {
        if let Some(r) = rows.iter().find(|r| (r.frame - first) / step >= MAX_STEPS) {
            return Err(Error::format(
                file,
                format!("line {}", r.line),
                format!(
                    "frame {} is {} steps after the first frame {first}; a table spans at most {MAX_STEPS}",
                    r.frame,
                    (r.frame - first) / step
                ),
            ));
        }
        if let Some(r) = rows.iter().find(|r| (r.frame - first) % step != 0) {
            return Err(Error::format(
                file,
                format!("line {}", r.line),
                format!("frame {} is off the grid of step {step} from {first}", r.frame),
            ));
        }
        // Unbroken runs of steps, each its own track.
        let mut start = 0;
        for end in 1..=rows.len() {
            if end == rows.len() || rows[end].frame != rows[end - 1].frame + step {
                let run = &rows[start..end];
                report.tracks_split_at_gaps += (start > 0) as usize;
                let index = ((run[0].frame - first) / step) as usize;
                last = last.max(index + run.len() - 1);
                tracks.push(track(run, index, opts.time_step));
                start = end;
            }
        }
    }
    let name = file.file_stem().map_or("table".into(), |s| s.to_string_lossy().to_string());
    let frame_times = (0..=last).map(|k| k as f64 * opts.time_step).collect();
    Ok((Recording { name, start_time: String::new(), frame_times, tracks, obstacles: Vec::new(), map: Map::default() }, report))
}

/// A track from consecutive rows, headings and speeds from the motion
/// ([`crate::scene::states_from_positions`]).
fn track(run: &[Row], first_frame: usize, dt: f64) -> Track {
    let points: Vec<[f64; 2]> = run.iter().map(|r| [r.x, r.y]).collect();
    let states = crate::scene::states_from_positions(&points, &[], dt);
    Track { agent_type: run[0].agent_type, size: [0.0; 2], first_frame, states }
}
