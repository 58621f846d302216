//! Lanelet2 maps (OSM XML): `<node id lat lon>` points, `<way>`s of node
//! references with `type` / `subtype` tags, and `<relation type=lanelet>` with `left` / `right`
//! member ways. Every way with a mapped `type` becomes a polyline in the recording's metric frame;
//! [`constraint_of`] is the one table from tag to soft or hard.

use crate::scene::{Constraint, Map, Polyline};
use crate::{Error, Result};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::Path;

/// Soft or hard for a way's `type` tag; `None` for ways that constrain nothing (virtual lines,
/// signs, lights …), which are counted, not drawn.
pub fn constraint_of(kind: &str) -> Option<Constraint> {
    match kind {
        // Painted: may be crossed.
        "line_thin" | "line_thick" | "stop_line" | "zebra_marking" | "pedestrian_marking" | "bike_marking" => {
            Some(Constraint::Soft)
        }
        // Built: may not.
        "curbstone" | "fence" | "wall" | "guard_rail" | "road_border" | "building" | "barrier" => Some(Constraint::Hard),
        _ => None,
    }
}

/// What the map held besides its polylines: nothing is dropped without being counted here.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct MapReport {
    pub nodes: usize,
    pub lanelets: usize,
    /// Ways drawn, per `type[:subtype]`.
    pub drawn: BTreeMap<String, usize>,
    /// Ways not drawn (no constraint), per `type`; `(untagged)` for ways without one.
    pub not_drawn: BTreeMap<String, usize>,
}

fn attr<'a>(file: &Path, e: &roxmltree::Node<'a, '_>, name: &str) -> Result<&'a str> {
    let id = e.attribute("id").unwrap_or("?");
    e.attribute(name)
        .ok_or_else(|| Error::format(file, format!("{} {id}", e.tag_name().name()), format!("missing attribute `{name}`")))
}

fn tag<'a>(e: &roxmltree::Node<'a, '_>, key: &str) -> Option<&'a str> {
    e.children().filter(|c| c.has_tag_name("tag")).find(|c| c.attribute("k") == Some(key)).and_then(|c| c.attribute("v"))
}

/// Reads `file`, placing each node with `project(lat, lon)` (metres in the recording's frame).
pub fn read_map(file: &Path, project: impl Fn(f64, f64) -> [f64; 2]) -> Result<(Map, MapReport)> {
    let text = std::fs::read_to_string(file).map_err(|e| Error::io(file, e))?;
    let doc = roxmltree::Document::parse(&text).map_err(|e| {
        let p = e.pos();
        Error::format(file, format!("line {} column {}", p.row, p.col), format!("invalid XML: {e}"))
    })?;
    let mut report = MapReport::default();
    let mut nodes: HashMap<&str, [f64; 2]> = HashMap::new();
    for n in doc.descendants().filter(|n| n.has_tag_name("node")) {
        let id = attr(file, &n, "id")?;
        let degrees = |name: &str| -> Result<f64> {
            let raw = attr(file, &n, name)?;
            raw.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| Error::format(file, format!("node {id}"), format!("`{name}` is not a number: `{raw}`")))
        };
        nodes.insert(id, project(degrees("lat")?, degrees("lon")?));
    }
    report.nodes = nodes.len();

    let mut ways: HashSet<&str> = HashSet::new();
    let mut polylines = Vec::new();
    for w in doc.descendants().filter(|n| n.has_tag_name("way")) {
        let id = attr(file, &w, "id")?;
        ways.insert(id);
        let mut points = Vec::new();
        for nd in w.children().filter(|c| c.has_tag_name("nd")) {
            let r = attr(file, &nd, "ref")?;
            let p = nodes.get(r).ok_or_else(|| Error::format(file, format!("way {id}"), format!("node {r} does not exist")))?;
            points.push(*p);
        }
        let kind = tag(&w, "type").unwrap_or("(untagged)");
        let Some(constraint) = constraint_of(kind) else {
            *report.not_drawn.entry(kind.to_string()).or_default() += 1;
            continue;
        };
        let closed = points.len() > 2 && points.first() == points.last();
        if closed {
            points.pop();
        }
        if points.len() < 2 {
            return Err(Error::format(file, format!("way {id}"), format!("a `{kind}` way needs two nodes or more")));
        }
        let name = tag(&w, "subtype").map_or(kind.to_string(), |s| format!("{kind}:{s}"));
        *report.drawn.entry(name).or_default() += 1;
        polylines.push(Polyline { constraint, closed, points });
    }

    for r in doc.descendants().filter(|n| n.has_tag_name("relation")) {
        let id = attr(file, &r, "id")?;
        if tag(&r, "type") != Some("lanelet") {
            continue;
        }
        for m in r.children().filter(|c| c.has_tag_name("member") && c.attribute("type") == Some("way")) {
            let w = attr(file, &m, "ref")?;
            if !ways.contains(w) {
                return Err(Error::format(file, format!("relation {id}"), format!("member way {w} does not exist")));
            }
        }
        report.lanelets += 1;
    }
    Ok((Map { polylines }, report))
}
