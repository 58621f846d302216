//! Writes a [`Recording`] as the five DLP files. Tokens are SHA-1 digests of the recording name,
//! the record kind and its index, so the same recording always gets the same tokens.

use super::{AgentRec, FrameRec, InstanceRec, ObstacleRec, SceneRec, Text, file_of};
use crate::scene::Recording;
use crate::{Error, Result};
use serde::Serialize;
use std::io::Write;
use std::path::Path;

fn token(name: &str, kind: &str, index: &[usize]) -> String {
    let mut h = sha1_smol::Sha1::new();
    h.update(format!("{name}/{kind}/{index:?}").as_bytes());
    h.digest().to_string()
}

/// Writes file `path` (gzip-compressed, fast, when `gzip`) with `body`, atomically.
fn write_file(path: &Path, gzip: bool, body: impl FnOnce(&mut dyn Write) -> std::io::Result<()>) -> Result<()> {
    let mut out = crate::error::AtomicFile::create(path)?;
    let io = |e: std::io::Error| Error::io(path, e);
    if gzip {
        // The JSON comes in many small writes; the encoder works best on large ones.
        let packed = flate2::write::GzEncoder::new(&mut out, flate2::Compression::fast());
        let mut buffered = std::io::BufWriter::with_capacity(1 << 16, packed);
        body(&mut buffered).map_err(io)?;
        buffered.into_inner().map_err(|e| io(e.into_error()))?.finish().map_err(io)?;
    } else {
        body(&mut out).map_err(io)?;
    }
    out.commit()
}

/// Writes `records` as one JSON object keyed by token, without building it in memory.
fn write_keyed<'t, T: Serialize>(path: &Path, gzip: bool, records: impl Iterator<Item = (&'t String, T)>) -> Result<()> {
    write_file(path, gzip, |out| {
        out.write_all(b"{")?;
        for (i, (tok, rec)) in records.enumerate() {
            if i > 0 {
                out.write_all(b",")?;
            }
            write!(out, "\"{tok}\":")?;
            serde_json::to_writer(&mut *out, &rec)?;
        }
        out.write_all(b"}")
    })
}

fn link(tokens: &[String], i: usize, step: isize) -> Option<Text<'_>> {
    text(i.checked_add_signed(step).and_then(|j| tokens.get(j)).map_or("", String::as_str))
}

/// A record's string field, borrowed from the writer's own.
fn text(s: &str) -> Option<Text<'_>> {
    Some(s.into())
}

/// Writes `rec` into `dir` as `NAME_{scene,frames,agents,instances,obstacles}.json`.
pub fn write_recording(dir: &Path, rec: &Recording) -> Result<()> {
    write_as(dir, rec, false)
}

/// [`write_recording`] with every file gzip-compressed (`.json.gz`, about a third of the size).
pub fn write_recording_gzip(dir: &Path, rec: &Recording) -> Result<()> {
    write_as(dir, rec, true)
}

fn write_as(dir: &Path, rec: &Recording, gzip: bool) -> Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let name = rec.name.as_str();
    let scene_token = token(name, "scene", &[]);
    let frame_tokens: Vec<String> = (0..rec.frame_count()).map(|i| token(name, "frame", &[i])).collect();
    let agent_tokens: Vec<String> = (0..rec.tracks.len()).map(|i| token(name, "agent", &[i])).collect();
    let obstacle_tokens: Vec<String> = (0..rec.obstacles.len()).map(|i| token(name, "obstacle", &[i])).collect();
    let instance_tokens: Vec<Vec<String>> = rec
        .tracks
        .iter()
        .enumerate()
        .map(|(a, t)| (0..t.states.len()).map(|k| token(name, "instance", &[a, k])).collect())
        .collect();

    let scene = SceneRec {
        scene_token: Some(scene_token.clone()),
        filename: Some(name.to_string()),
        timestamp: Some(rec.start_time.clone()),
        first_frame: Some(frame_tokens.first().cloned().unwrap_or_default()),
        last_frame: Some(frame_tokens.last().cloned().unwrap_or_default()),
        agents: Some(agent_tokens.clone()),
        obstacles: Some(obstacle_tokens.clone()),
    };

    let mut per_frame: Vec<Vec<Text>> = vec![Vec::new(); rec.frame_count()];
    for (track, tokens) in rec.tracks.iter().zip(&instance_tokens) {
        for (k, tok) in tokens.iter().enumerate() {
            per_frame[track.first_frame + k].push(tok.as_str().into());
        }
    }
    let frames = per_frame.into_iter().enumerate().map(|(i, instances)| {
        let rec = FrameRec {
            frame_token: text(&frame_tokens[i]),
            scene_token: text(&scene_token),
            timestamp: Some(rec.frame_times[i]),
            prev: link(&frame_tokens, i, -1),
            next: link(&frame_tokens, i, 1),
            instances: Some(instances),
        };
        (&frame_tokens[i], rec)
    });
    write_keyed(&file_of(dir, name, "frames", gzip), gzip, frames)?;

    let agents = rec.tracks.iter().enumerate().map(|(a, t)| {
        let rec = AgentRec {
            agent_token: text(&agent_tokens[a]),
            scene_token: text(&scene_token),
            agent_type: text(t.agent_type.name()),
            size: Some(t.size.to_vec()),
            first_instance: text(instance_tokens[a].first().map_or("", String::as_str)),
            last_instance: text(instance_tokens[a].last().map_or("", String::as_str)),
        };
        (&agent_tokens[a], rec)
    });
    write_keyed(&file_of(dir, name, "agents", gzip), gzip, agents)?;

    let instances = rec.tracks.iter().enumerate().flat_map(|(a, t)| {
        let (tokens, agent, frames) = (&instance_tokens[a], &agent_tokens[a], &frame_tokens);
        t.states.iter().enumerate().map(move |(k, s)| {
            let rec = InstanceRec {
                instance_token: text(&tokens[k]),
                agent_token: text(agent),
                frame_token: text(&frames[t.first_frame + k]),
                coords: Some(vec![s.x, s.y]),
                heading: Some(s.heading),
                // The DLP files store the absolute speed; the reader recovers the sign.
                speed: Some(s.speed.abs()),
                acceleration: Some(s.accel.to_vec()),
                mode: text(""),
                prev: link(tokens, k, -1),
                next: link(tokens, k, 1),
            };
            (&tokens[k], rec)
        })
    });
    write_keyed(&file_of(dir, name, "instances", gzip), gzip, instances)?;

    let obstacles = rec.obstacles.iter().enumerate().map(|(i, o)| {
        let rec = ObstacleRec {
            obstacle_token: text(&obstacle_tokens[i]),
            scene_token: text(&scene_token),
            obstacle_type: text(o.agent_type.name()),
            size: Some(o.size.to_vec()),
            coords: Some(vec![o.x, o.y]),
            heading: Some(o.heading),
        };
        (&obstacle_tokens[i], rec)
    });
    write_keyed(&file_of(dir, name, "obstacles", gzip), gzip, obstacles)?;
    // The scene file last: recordings are listed by it, so one cut short is never listed.
    write_file(&file_of(dir, name, "scene", gzip), gzip, |out| Ok(serde_json::to_writer(out, &scene)?))
}
