//! The inD drone dataset (levelXdata): per recording `XX`, `XX_tracks.csv`,
//! `XX_tracksMeta.csv` and `XX_recordingMeta.csv`, 25 Hz, metres in a local frame whose UTM
//! origin the recording's meta data gives; headings in degrees; classes car, truck_bus,
//! pedestrian, bicycle (zero width and length for the last two). The map is the location's
//! Lanelet2 file, found beside the CSVs (`locationN.osm`), in the official
//! `maps/lanelets/NN_name/locationN.osm` layout next to the data folder, or given.
//!
//! Speeds are `lonVelocity` (signed along the heading, so reversing stays negative) and
//! accelerations [`latAcceleration`, `lonAcceleration`], as the scene types want them.

use super::csv::Csv;
use super::lanelet2::{MapReport, read_map};
use super::utm;
use crate::scene::{AgentType, Recording, State, Track};
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The scene type of an inD class.
fn agent_type(class: &str) -> Option<AgentType> {
    match class {
        "car" => Some(AgentType::Car),
        "truck_bus" | "truck" | "bus" => Some(AgentType::Bus),
        "pedestrian" => Some(AgentType::Pedestrian),
        "bicycle" => Some(AgentType::Bicycle),
        _ => None,
    }
}

/// One recording's `XX_recordingMeta.csv`.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RecordingMeta {
    pub id: String,
    pub location: u32,
    pub frame_rate: f64,
    pub duration: f64,
    pub lat_location: f64,
    pub lon_location: f64,
    pub utm_origin: [f64; 2],
}

fn file_of(dir: &Path, id: &str, kind: &str) -> PathBuf {
    dir.join(format!("{id}_{kind}.csv"))
}

/// The recording ids in `dir`: every `XX_tracks.csv`, sorted.
pub fn recording_ids(dir: &Path) -> Result<Vec<String>> {
    super::names_before(dir, "_tracks.csv")
}

pub fn read_meta(dir: &Path, id: &str) -> Result<RecordingMeta> {
    let mut csv = Csv::read(&file_of(dir, id, "recordingMeta"))?;
    let cols = ["locationId", "frameRate", "duration", "latLocation", "lonLocation", "xUtmOrigin", "yUtmOrigin"]
        .map(|c| csv.column(c))
        .into_iter()
        .collect::<Result<Vec<_>>>()?;
    let file = csv.file().to_path_buf();
    let row = csv.rows().next().ok_or_else(|| Error::format(&file, "line 2", "no data row"))??;
    let meta = RecordingMeta {
        id: id.to_string(),
        location: row.get::<u32>(cols[0])?,
        frame_rate: row.get(cols[1])?,
        duration: row.get(cols[2])?,
        lat_location: row.get(cols[3])?,
        lon_location: row.get(cols[4])?,
        utm_origin: [row.get(cols[5])?, row.get(cols[6])?],
    };
    if meta.frame_rate <= 0.0 {
        return Err(row.err(format!("column `frameRate`: {} is not a frame rate", meta.frame_rate)));
    }
    Ok(meta)
}

/// The Lanelet2 file of a location: `map` if given, else `locationN.osm` beside the CSVs or under
/// `maps/lanelets/*/` in the data folder or its parent (the official layout).
pub fn find_map(dir: &Path, location: u32, map: Option<&Path>) -> Result<PathBuf> {
    if let Some(m) = map {
        return Ok(m.to_path_buf());
    }
    let name = format!("location{location}.osm");
    let beside = dir.join(&name);
    if beside.exists() {
        return Ok(beside);
    }
    for root in [Some(dir), dir.parent()].into_iter().flatten() {
        let lanelets = root.join("maps").join("lanelets");
        let Ok(entries) = std::fs::read_dir(&lanelets) else { continue };
        let mut found: Vec<PathBuf> =
            entries.filter_map(|e| e.ok()).map(|e| e.path().join(&name)).filter(|p| p.exists()).collect();
        found.sort();
        if let Some(p) = found.into_iter().next() {
            return Ok(p);
        }
    }
    Err(Error::format(
        dir,
        format!("location {location}"),
        format!(
            "no Lanelet2 map: looked for {name} here and under maps/lanelets/*/ here and one folder up (give one with --map)"
        ),
    ))
}

/// What reading one recording found besides its tracks.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct IndReport {
    pub meta: RecordingMeta,
    pub map_file: PathBuf,
    pub map: MapReport,
}

/// One row of `XX_tracksMeta.csv`.
struct TrackMeta {
    agent_type: AgentType,
    /// [length, width], metres.
    size: [f64; 2],
    first: u32,
    last: u32,
    count: usize,
}

/// The tracks of `XX_tracksMeta.csv` by track id.
fn read_tracks_meta(dir: &Path, id: &str) -> Result<BTreeMap<u32, TrackMeta>> {
    let mut csv = Csv::read(&file_of(dir, id, "tracksMeta"))?;
    let [track, first, last, count, width, length, class] =
        ["trackId", "initialFrame", "finalFrame", "numFrames", "width", "length", "class"].map(|c| csv.column(c));
    let (track, first, last, count, width, length, class) = (track?, first?, last?, count?, width?, length?, class?);
    let mut out = BTreeMap::new();
    for row in csv.rows() {
        let row = row?;
        let name = row.text(class);
        let t = agent_type(name).ok_or_else(|| {
            row.err(format!("column `class`: unknown class `{name}` (inD has car, truck_bus, pedestrian, bicycle)"))
        })?;
        let key = row.get::<u32>(track)?;
        let entry = TrackMeta {
            agent_type: t,
            size: [row.get(length)?, row.get(width)?],
            first: row.get(first)?,
            last: row.get(last)?,
            count: row.get::<u32>(count)? as usize,
        };
        if out.insert(key, entry).is_some() {
            return Err(row.err(format!("track {key} is listed twice")));
        }
    }
    Ok(out)
}

/// Reads recording `id` of `dir` with its location's map (`map` overrides the search).
pub fn read_recording(dir: &Path, id: &str, map: Option<&Path>) -> Result<(Recording, IndReport)> {
    let meta = read_meta(dir, id)?;
    let tracks_meta = read_tracks_meta(dir, id)?;
    let mut csv = Csv::read(&file_of(dir, id, "tracks"))?;
    let names = ["trackId", "frame", "xCenter", "yCenter", "heading", "lonVelocity", "latAcceleration", "lonAcceleration"];
    let c = names.map(|n| csv.column(n)).into_iter().collect::<Result<Vec<_>>>()?;
    let mut states: BTreeMap<u32, Vec<(u32, State)>> = BTreeMap::new();
    for row in csv.rows() {
        let row = row?;
        let key = row.get::<u32>(c[0])?;
        if !tracks_meta.contains_key(&key) {
            return Err(row.err(format!("track {key} is not in {id}_tracksMeta.csv")));
        }
        let frame = row.get::<u32>(c[1])?;
        let heading = row.get::<f64>(c[4])?.to_radians();
        let state = State {
            x: row.get(c[2])?,
            y: row.get(c[3])?,
            heading,
            speed: row.get(c[5])?,
            accel: [row.get(c[6])?, row.get(c[7])?],
        };
        let list = states.entry(key).or_default();
        if let Some(&(prev, _)) = list.last()
            && frame != prev + 1
        {
            return Err(row.err(format!("track {key}: frame {frame} follows frame {prev} (frames must be consecutive)")));
        }
        list.push((frame, state));
    }
    let mut tracks = Vec::with_capacity(tracks_meta.len());
    let mut last_frame = 0u32;
    for (key, TrackMeta { agent_type, size, first, last, count }) in &tracks_meta {
        let list = states.remove(key).unwrap_or_default();
        let span = list.first().map(|f| f.0).zip(list.last().map(|f| f.0));
        if list.len() != *count || span != Some((*first, *last)) {
            return Err(Error::format(
                &file_of(dir, id, "tracks"),
                format!("track {key}"),
                format!("{} rows over frames {span:?}, but the meta data says {count} from {first} to {last}", list.len()),
            ));
        }
        last_frame = last_frame.max(*last);
        let states = list.into_iter().map(|(_, s)| s).collect();
        tracks.push(Track { agent_type: *agent_type, size: *size, first_frame: *first as usize, states });
    }
    let recorded = last_frame as f64 / meta.frame_rate;
    if recorded > meta.duration + 1.0 + 0.01 * meta.duration {
        return Err(Error::format(
            &file_of(dir, id, "recordingMeta"),
            "line 2",
            format!(
                "frame {last_frame} at {} frames/s is {recorded:.1} s, past the duration of {} s",
                meta.frame_rate, meta.duration
            ),
        ));
    }
    let map_file = find_map(dir, meta.location, map)?;
    let zone = utm::zone(meta.lon_location);
    let origin = meta.utm_origin;
    let (map, map_report) = read_map(&map_file, |lat, lon| {
        let [e, n] = utm::project(lat, lon, zone);
        [e - origin[0], n - origin[1]]
    })?;
    let frame_times = (0..=last_frame).map(|f| f as f64 / meta.frame_rate).collect();
    let rec = Recording { name: id.to_string(), start_time: String::new(), frame_times, tracks, obstacles: Vec::new(), map };
    Ok((rec, IndReport { meta, map_file, map: map_report }))
}
