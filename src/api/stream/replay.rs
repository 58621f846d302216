//! A stored recording played into a stream session as a tracker would send it: every agent
//! present at the time with its pose and size, ten frames a second of recording time, at real
//! time or a chosen speed.

use super::messages::{ReplayRequest, StreamAgent, StreamFrame};
use crate::api::AppState;
use crate::api::error::{ApiError, ApiResult};
use crate::scene::{Map, Recording};
use std::time::Duration;

/// Seconds of recording between replayed frames.
pub const FRAME_S: f64 = 0.1;
const MAX_SPEED: f64 = 10.0;

pub struct Replay {
    recording: Recording,
    /// The next frame's recording time, the last one's, and the frames played.
    at: f64,
    end: f64,
    played: u64,
    clock: tokio::time::Interval,
}

impl Replay {
    /// Reads the recording (off the async threads) and sets the clock.
    pub async fn load(state: &AppState, r: &ReplayRequest) -> ApiResult<Replay> {
        let d = state.dataset(&r.dataset)?;
        if !d.set.recordings.iter().any(|m| m.name == r.recording) {
            let served: Vec<&str> = d.set.recordings.iter().map(|m| m.name.as_str()).collect();
            return Err(ApiError::not_found(format!(
                "recording `{}` of `{}` (served: {})",
                r.recording,
                d.name,
                served.join(", ")
            )));
        }
        let speed = r.speed.unwrap_or(1.0);
        if !(speed > 0.0 && speed <= MAX_SPEED) {
            return Err(ApiError::invalid(format!("speed: {speed} is not in (0, {MAX_SPEED}]")));
        }
        let (source, name) = (d.source.clone(), r.recording.clone());
        let read = tokio::task::spawn_blocking(move || {
            let dir = source.data.clone().unwrap_or_else(|| crate::data::builtin::DEFAULT_DATA.into());
            source.read_some(&dir, &[name])
        })
        .await
        .map_err(ApiError::internal)?
        .map_err(ApiError::internal)?;
        let recording = read.into_iter().next().ok_or_else(|| ApiError::internal("the reader returned no recording"))?.recording;
        let duration = recording.duration();
        if !(r.start.is_finite() && (0.0..duration).contains(&r.start)) {
            return Err(ApiError::invalid(format!("start: {} is not within the recording's {duration:.1} s", r.start)));
        }
        let end = r.seconds.map_or(duration, |s| (r.start + s.max(0.0)).min(duration));
        let mut clock = tokio::time::interval(Duration::from_secs_f64(FRAME_S / speed));
        clock.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        Ok(Replay { recording, at: r.start, end, played: 0, clock })
    }

    pub fn map(&self) -> &Map {
        &self.recording.map
    }

    /// The next frame, when its time comes; `None` past the end.
    pub async fn next(&mut self) -> Option<StreamFrame> {
        if self.at > self.end {
            return None;
        }
        self.clock.tick().await;
        let f = ((self.at * self.recording.frame_rate()).round() as usize).min(self.recording.frame_count().saturating_sub(1));
        let agents = self
            .recording
            .tracks
            .iter()
            .enumerate()
            .filter_map(|(i, t)| {
                let s = t.state_at(f)?;
                Some(StreamAgent {
                    id: i.to_string(),
                    agent_type: t.agent_type.name().to_string(),
                    x: s.x,
                    y: s.y,
                    heading: Some(s.heading),
                    speed: Some(s.speed),
                    size: Some(t.size),
                })
            })
            .collect();
        let frame = StreamFrame { id: self.played, time: self.at, agents };
        self.played += 1;
        self.at += FRAME_S;
        Some(frame)
    }
}
