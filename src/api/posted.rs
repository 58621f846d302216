//! A scene in the caller's coordinates made a [`Recording`] of T_p frames `dt` apart (the last
//! at the current time), checked against the documented limits: the one way from posted agents
//! and polylines to the model's input, shared by `POST /predict`, the batch and the stream.
//! Headings and speeds left out are taken from the motion, as the readers do.

use super::dto::{PolylineKind, PostedAgent, PostedPolyline, PostedScene};
use super::error::{ApiError, ApiResult, ErrorKind};
use super::{MAX_AGENTS, MAX_EXTENT, MAX_PIECES, MAX_POINTS, MAX_POLYLINES};
use crate::scene::{AgentType, Class, Constraint, Map, Polyline, Recording, Track};

fn default_size(t: AgentType) -> [f64; 2] {
    match t {
        AgentType::Car => [4.6, 1.9],
        AgentType::MediumVehicle => [5.5, 2.1],
        AgentType::Bus => [12.0, 2.6],
        AgentType::Pedestrian => [0.5, 0.5],
        AgentType::Bicycle => [1.8, 0.6],
        AgentType::Motorcycle | AgentType::Undefined => [2.2, 0.8],
    }
}

/// m/s²: far above what any road user does (μg is about 9), far below what would upset the model.
const MAX_ACCELERATION: f64 = 100.0;

fn bounded(v: f64, limit: f64, field: &str) -> ApiResult<f64> {
    if v.is_finite() && v.abs() <= limit {
        Ok(v)
    } else {
        Err(ApiError::invalid(format!("{field}: {v} is not within ±{limit}")))
    }
}

fn finite(v: f64, field: &str) -> ApiResult<f64> {
    if v.is_finite() && v.abs() <= 1e7 {
        Ok(v)
    } else {
        Err(ApiError::invalid(format!("{field}: {v} is not a finite coordinate")))
    }
}

/// Whether `p` lies within [`MAX_EXTENT`] of `centre`.
fn within(p: [f64; 2], centre: [f64; 2], field: &str) -> ApiResult<()> {
    let d = (p[0] - centre[0]).hypot(p[1] - centre[1]);
    if d <= MAX_EXTENT {
        Ok(())
    } else {
        Err(ApiError::new(ErrorKind::TooLarge, format!("{field}: {d:.0} m from the ego, the limit is {MAX_EXTENT} m")))
    }
}

fn too_large(message: String) -> ApiError {
    ApiError::new(ErrorKind::TooLarge, message)
}

/// The type named by `name`, or an error listing the known ones.
pub fn agent_type(name: &str, field: &str) -> ApiResult<AgentType> {
    AgentType::from_name(name).ok_or_else(|| {
        let known: Vec<&str> = AgentType::ALL.iter().map(|t| t.name()).collect();
        ApiError::invalid(format!("{field}: `{name}` is not one of {}", known.join(", ")))
    })
}

/// The posted scene as a recording, with its ids and the ego's index.
pub fn recording_of(
    scene: &PostedScene,
    history: usize,
    dt: f64,
    piece_length: f64,
) -> ApiResult<(Recording, Vec<String>, usize)> {
    if scene.agents.is_empty() {
        return Err(ApiError::invalid("agents: at least one agent is needed"));
    }
    let ego = scene.ego.unwrap_or(0);
    let Some(ego_agent) = scene.agents.get(ego) else {
        return Err(ApiError::invalid(format!("ego: {ego} is not an agent index (0..{})", scene.agents.len())));
    };
    if AgentType::from_name(&ego_agent.agent_type).is_some_and(|t| t.class() == Class::Other) {
        return Err(ApiError::invalid(format!("ego: agents[{ego}] is of type Undefined, which the model does not predict")));
    }
    let centre = ego_agent.history.last().map(|s| [s.x, s.y]).unwrap_or_default();
    if scene.agents.len() > MAX_AGENTS {
        return Err(too_large(format!("agents: {} agents, the limit is {MAX_AGENTS}", scene.agents.len())));
    }
    let tracks = tracks_of(&scene.agents, centre, history, dt)?;
    let map = map_of(&scene.polylines, centre, piece_length)?;
    let ids = scene.agents.iter().enumerate().map(|(i, a)| a.id.clone().unwrap_or_else(|| i.to_string())).collect();
    Ok((recording(tracks, map, history, dt), ids, ego))
}

/// A recording of `history` frames `dt` apart holding `tracks` and `map`.
pub fn recording(tracks: Vec<Track>, map: Map, history: usize, dt: f64) -> Recording {
    Recording {
        name: "posted".into(),
        start_time: String::new(),
        frame_times: (0..history).map(|k| k as f64 * dt).collect(),
        tracks,
        obstacles: Vec::new(),
        map,
    }
}

/// The agents' tracks, each ending at the last of `history` frames; every point within
/// [`MAX_EXTENT`] of `centre`.
pub fn tracks_of(agents: &[PostedAgent], centre: [f64; 2], history: usize, dt: f64) -> ApiResult<Vec<Track>> {
    agents.iter().enumerate().map(|(i, a)| track_of(a, &format!("agents[{i}]"), centre, history, dt)).collect()
}

fn track_of(a: &PostedAgent, field: &str, centre: [f64; 2], history: usize, dt: f64) -> ApiResult<Track> {
    let agent_type = agent_type(&a.agent_type, &format!("{field}.agent_type"))?;
    if a.history.is_empty() || a.history.len() > history {
        return Err(ApiError::new(
            if a.history.is_empty() { ErrorKind::InvalidField } else { ErrorKind::TooLarge },
            format!("{field}.history: {} states, 1 to {history} are taken", a.history.len()),
        ));
    }
    let size = a.size.unwrap_or(default_size(agent_type));
    for (k, v) in size.iter().enumerate() {
        if !(v.is_finite() && *v > 0.0 && *v < 100.0) {
            return Err(ApiError::invalid(format!("{field}.size[{k}]: {v} is not a length in metres")));
        }
    }
    let mut points = Vec::with_capacity(a.history.len());
    let mut given = Vec::with_capacity(a.history.len());
    for (k, s) in a.history.iter().enumerate() {
        let at = format!("{field}.history[{k}]");
        let p = [finite(s.x, &format!("{at}.x"))?, finite(s.y, &format!("{at}.y"))?];
        within(p, centre, &at)?;
        points.push(p);
        let heading = s.heading.map(|h| finite(h, &format!("{at}.heading"))).transpose()?;
        let speed = s.speed.map(|v| finite(v, &format!("{at}.speed"))).transpose()?;
        given.push((heading, speed));
    }
    let mut states = crate::scene::states_from_positions(&points, &given, dt);
    for (k, (state, posted)) in states.iter_mut().zip(&a.history).enumerate() {
        if let Some([lat, lon]) = posted.acceleration {
            let at = format!("{field}.history[{k}].acceleration");
            state.accel = [bounded(lat, MAX_ACCELERATION, &at)?, bounded(lon, MAX_ACCELERATION, &at)?];
        }
    }
    Ok(Track { agent_type, size, first_frame: history - states.len(), states })
}

/// The polylines as a map; every point within [`MAX_EXTENT`] of `centre`, and the map cut into
/// at most [`MAX_PIECES`] pieces of `piece_length`.
pub fn map_of(polylines: &[PostedPolyline], centre: [f64; 2], piece_length: f64) -> ApiResult<Map> {
    if polylines.len() > MAX_POLYLINES {
        return Err(too_large(format!("polylines: {} polylines, the limit is {MAX_POLYLINES}", polylines.len())));
    }
    let mut map = Map::default();
    let mut pieces = 0usize;
    for (i, p) in polylines.iter().enumerate() {
        if p.points.len() < 2 || p.points.len() > MAX_POINTS {
            return Err(ApiError::new(
                if p.points.len() < 2 { ErrorKind::InvalidField } else { ErrorKind::TooLarge },
                format!("polylines[{i}].points: {} points, 2 to {MAX_POINTS} are taken", p.points.len()),
            ));
        }
        let points = p
            .points
            .iter()
            .enumerate()
            .map(|(k, q)| {
                let at = format!("polylines[{i}].points[{k}]");
                let point = [finite(q[0], &format!("{at}[0]"))?, finite(q[1], &format!("{at}[1]"))?];
                within(point, centre, &at)?;
                Ok(point)
            })
            .collect::<ApiResult<Vec<_>>>()?;
        pieces +=
            if p.closed { 1 } else { (crate::scene::geometry::polyline_length(&points, false) / piece_length).ceil() as usize };
        if pieces > MAX_PIECES {
            return Err(too_large(format!("polylines: the map cuts into more than {MAX_PIECES} pieces of {piece_length} m")));
        }
        let constraint = if p.kind == PolylineKind::Soft { Constraint::Soft } else { Constraint::Hard };
        map.polylines.push(Polyline { constraint, closed: p.closed, points });
    }
    Ok(map)
}
