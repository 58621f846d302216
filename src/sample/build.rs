//! Cutting a recording into samples: every ego (a moving vehicle, or any agent: [`super::Centre`]),
//! every current time on the stride grid with a full history and future, every agent within the
//! radius at that time.

use super::features::{agent_features, state_in_ego};
use super::polylines::{nearest, pieces};
use super::{AgentSample, EgoFrame, RecordingMap, Sample, SampleConfig, SampleSet, Split};
use crate::scene::{Class, Constraint, Recording, Track};
use crate::{Error, Result};
use rayon::prelude::*;
use serde::Serialize;

/// What building left out, so that nothing is dropped silently.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BuildStats {
    /// Ego windows skipped because the ego moved less than `min_ego_travel`.
    pub parked_egos: usize,
    /// Agents in range but beyond `max_agents`.
    pub agents_over_limit: usize,
    /// Agents in range of a class the paper does not predict (Undefined), per sample-agent.
    pub other_class_agents: usize,
    pub soft_over_limit: usize,
    pub hard_over_limit: usize,
}

impl BuildStats {
    fn add(&mut self, o: &BuildStats) {
        self.parked_egos += o.parked_egos;
        self.agents_over_limit += o.agents_over_limit;
        self.other_class_agents += o.other_class_agents;
        self.soft_over_limit += o.soft_over_limit;
        self.hard_over_limit += o.hard_over_limit;
    }
}

/// Frames per step: `dt` must be a whole number of the recording's frames.
pub fn frame_step(rec: &Recording, dt: f64) -> Result<usize> {
    let fps = rec.frame_rate();
    let step = (dt * fps).round();
    if fps <= 0.0 || step < 1.0 || (step / fps - dt).abs() > 1e-3 {
        return Err(Error::Invalid(format!(
            "recording {}: a step of {dt} s is not a whole number of frames at {fps:.3} frames/s",
            rec.name
        )));
    }
    Ok(step as usize)
}

/// Whether the track gets at least `distance` from where it was at `from`, up to `to`: by the
/// largest displacement, not the path length, which a tracker's jitter inflates for a vehicle
/// standing still. Squared distances, and the first far frame ends the search: this runs for
/// every track at every grid frame.
fn travels(track: &Track, from: usize, to: usize, distance: f64) -> bool {
    let Some(start) = track.state_at(from) else {
        return distance <= 0.0;
    };
    let far = distance * distance;
    (from..=to).filter_map(|f| track.state_at(f)).any(|s| (s.x - start.x).powi(2) + (s.y - start.y).powi(2) >= far)
}

/// The samples of one recording (its index in the set is `index`) and its map pieces.
pub fn build_recording(rec: &Recording, index: u32, cfg: &SampleConfig) -> Result<(RecordingMap, Vec<Sample>, BuildStats)> {
    cfg.validate()?;
    let step = frame_step(rec, cfg.dt)?;
    let map = RecordingMap { name: rec.name.clone(), pieces: pieces(&rec.map, cfg.piece_length, cfg.polyline_points) };
    let mut stats = BuildStats::default();
    let (past, ahead) = ((cfg.history - 1) * step, cfg.future * step);
    let grid = cfg.stride * step;
    let mut windows = Vec::new();
    for (ego_index, ego_track) in rec.tracks.iter().enumerate().filter(|(_, t)| cfg.centre.takes(t.agent_type.class())) {
        let first = ego_track.first_frame + past;
        let mut t0 = first.div_ceil(grid) * grid;
        while t0 + ahead <= ego_track.last_frame() {
            if !travels(ego_track, t0 - past, t0 + ahead, cfg.min_ego_travel) {
                stats.parked_egos += 1;
            } else {
                windows.push((ego_index, t0));
            }
            t0 += grid;
        }
    }
    // In parallel within the recording too: a busy recording holds most of a split's samples,
    // and a command that waits for one split (the server's first start) would wait for it alone.
    let built: Vec<(Sample, BuildStats)> = windows
        .par_iter()
        .map(|&(ego_index, t0)| {
            let mut st = BuildStats::default();
            (sample_at(rec, &map, index, ego_index, t0, step, cfg, &mut st), st)
        })
        .collect();
    let mut samples = Vec::with_capacity(built.len());
    for (sample, st) in built {
        stats.add(&st);
        samples.push(sample);
    }
    Ok((map, samples, stats))
}

/// The sample of one ego (track `ego`) at frame `t0` of `rec`, whatever its future: the API's
/// entry for scenes that clients post. The ego must be there over the whole history.
pub fn scene_sample(rec: &Recording, ego: usize, t0: usize, cfg: &SampleConfig) -> Result<(RecordingMap, Sample)> {
    cfg.validate()?;
    let map = RecordingMap { name: rec.name.clone(), pieces: pieces(&rec.map, cfg.piece_length, cfg.polyline_points) };
    let sample = scene_sample_with(rec, &map, ego, t0, cfg)?;
    Ok((map, sample))
}

/// [`scene_sample`] with the recording's map pieces cut beforehand (a stream cuts them once).
pub fn scene_sample_with(rec: &Recording, map: &RecordingMap, ego: usize, t0: usize, cfg: &SampleConfig) -> Result<Sample> {
    let step = frame_step(rec, cfg.dt)?;
    let track = rec.tracks.get(ego).ok_or_else(|| Error::Invalid(format!("ego: no agent {ego}")))?;
    let past = (cfg.history - 1) * step;
    if t0 < past || (0..=past).any(|k| track.state_at(t0 - k).is_none()) {
        return Err(Error::Invalid(format!("ego: the ego needs all {} history steps", cfg.history)));
    }
    Ok(sample_at(rec, map, 0, ego, t0, step, cfg, &mut BuildStats::default()))
}

#[allow(clippy::too_many_arguments)]
fn sample_at(
    rec: &Recording,
    map: &RecordingMap,
    index: u32,
    ego_index: usize,
    t0: usize,
    step: usize,
    cfg: &SampleConfig,
    stats: &mut BuildStats,
) -> Sample {
    let e = rec.tracks[ego_index].state_at(t0).expect("the ego is present at t0");
    let ego = EgoFrame { x: e.x, y: e.y, heading: e.heading };
    // Agents present at t0 within the radius, the ego first, then by distance.
    let mut near: Vec<(f64, usize)> = rec
        .tracks
        .iter()
        .enumerate()
        .filter_map(|(i, t)| t.state_at(t0).map(|s| ((s.x - e.x).hypot(s.y - e.y), i)))
        .filter(|(d, i)| *d <= cfg.radius || *i == ego_index)
        .filter(|(_, i)| {
            let other = rec.tracks[*i].agent_type.class() == Class::Other;
            stats.other_class_agents += other as usize;
            !other
        })
        .map(|(d, i)| (if i == ego_index { -1.0 } else { d }, i))
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    stats.agents_over_limit += near.len().saturating_sub(cfg.max_agents);
    near.truncate(cfg.max_agents);

    let frames: Vec<usize> = (0..cfg.history).map(|k| t0 - (cfg.history - 1 - k) * step).collect();
    let ego_states: Vec<[f64; 6]> = frames
        .iter()
        .map(|&f| state_in_ego(&rec.tracks[ego_index], f, step, cfg.dt, &ego).expect("the ego has a full history"))
        .collect();
    let agents = near
        .iter()
        .map(|&(_, i)| {
            let track = &rec.tracks[i];
            let states: Vec<Option<[f64; 6]>> = frames.iter().map(|&f| state_in_ego(track, f, step, cfg.dt, &ego)).collect();
            let future: Vec<Option<[f32; 2]>> = (1..=cfg.future)
                .map(|j| track.state_at(t0 + j * step).map(|s| ego.to_ego([s.x, s.y]).map(|v| v as f32)))
                .collect();
            AgentSample {
                track: i as u32,
                agent_type: track.agent_type,
                size: track.size.map(|v| v as f32),
                history: states.iter().zip(&ego_states).map(|(s, e)| s.map_or([0.0; 12], |s| agent_features(&s, e))).collect(),
                history_valid: states.iter().map(Option::is_some).collect(),
                future: future.iter().map(|p| p.unwrap_or([0.0; 2])).collect(),
                future_valid: future.iter().map(Option::is_some).collect(),
            }
        })
        .collect();
    let (soft, soft_dropped) = nearest(&map.pieces, Constraint::Soft, [e.x, e.y], cfg.radius, cfg.max_soft);
    let (hard, hard_dropped) = nearest(&map.pieces, Constraint::Hard, [e.x, e.y], cfg.radius, cfg.max_hard);
    stats.soft_over_limit += soft_dropped;
    stats.hard_over_limit += hard_dropped;
    Sample { recording: index, frame: t0 as u32, ego, agents, soft, hard }
}

/// Builds the samples of all `recordings` (in parallel, with a progress bar) under `split`.
pub fn build_set(recordings: &[Recording], cfg: &SampleConfig, split: Split) -> Result<(SampleSet, BuildStats)> {
    let bar = crate::progress::bar(recordings.len() as u64, "samples");
    let built: Vec<(RecordingMap, Vec<Sample>, BuildStats)> = recordings
        .par_iter()
        .enumerate()
        .map(|(i, r)| {
            let out = build_recording(r, i as u32, cfg);
            bar.inc(1);
            out
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let mut stats = BuildStats::default();
    let (mut maps, mut samples) = (Vec::new(), Vec::new());
    for (map, s, st) in built {
        stats.add(&st);
        maps.push(map);
        samples.extend(s);
    }
    Ok((SampleSet { config: cfg.clone(), recordings: maps, samples, split }, stats))
}
