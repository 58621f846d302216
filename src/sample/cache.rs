//! The sample cache: one little-endian binary file holding a [`SampleSet`], so that training and
//! evaluation never re-parse JSON. Layout: magic `PDSAMPLE`, format version (u32), the content
//! hash (16 ASCII hex digits) of the body, the body length (u64), then the body: the sample
//! configuration and the split as JSON, the recordings' map pieces, and the samples.

use super::{AgentSample, EgoFrame, Piece, RecordingMap, Sample, SampleConfig, SampleSet, Split, SplitName, content_hash};
use crate::scene::{AgentType, Constraint};
use crate::{Error, Result};
use std::path::Path;

const MAGIC: &[u8; 8] = b"PDSAMPLE";
/// 2: a piece's kind byte holds whether it is a closed outline (bit 1) beside hard (bit 0).
const VERSION: u32 = 2;

/// The body of a cache file for `set`, and its content hash.
pub fn encode(set: &SampleSet) -> (Vec<u8>, String) {
    let mut b = Vec::new();
    for json in [serde_json::to_string(&set.config), serde_json::to_string(&set.split)] {
        let json = json.expect("configuration and split serialise");
        put_u32(&mut b, json.len() as u32);
        b.extend_from_slice(json.as_bytes());
    }
    put_u32(&mut b, set.recordings.len() as u32);
    for r in &set.recordings {
        put_u32(&mut b, r.name.len() as u32);
        b.extend_from_slice(r.name.as_bytes());
        put_u32(&mut b, r.pieces.len() as u32);
        for p in &r.pieces {
            b.push((p.constraint == Constraint::Hard) as u8 | (p.closed as u8) << 1);
            put_u32(&mut b, p.points.len() as u32);
            p.points.iter().flatten().for_each(|v| b.extend_from_slice(&v.to_le_bytes()));
        }
    }
    put_u32(&mut b, set.samples.len() as u32);
    for s in &set.samples {
        put_u32(&mut b, s.recording);
        put_u32(&mut b, s.frame);
        [s.ego.x, s.ego.y, s.ego.heading].iter().for_each(|v| b.extend_from_slice(&v.to_le_bytes()));
        put_u32(&mut b, s.agents.len() as u32);
        for a in &s.agents {
            put_u32(&mut b, a.track);
            b.push(AgentType::ALL.iter().position(|t| *t == a.agent_type).unwrap_or(6) as u8);
            put_f32s(&mut b, &a.size);
            b.extend_from_slice(&bits(&a.history_valid).to_le_bytes());
            a.history.iter().for_each(|row| put_f32s(&mut b, row));
            b.extend_from_slice(&bits(&a.future_valid).to_le_bytes());
            a.future.iter().for_each(|p| put_f32s(&mut b, p));
        }
        for ids in [&s.soft, &s.hard] {
            put_u32(&mut b, ids.len() as u32);
            ids.iter().for_each(|i| put_u32(&mut b, *i));
        }
    }
    let hash = content_hash(&b);
    (b, hash)
}

fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}

fn put_f32s(b: &mut Vec<u8>, v: &[f32]) {
    v.iter().for_each(|x| b.extend_from_slice(&x.to_le_bytes()));
}

fn bits(valid: &[bool]) -> u64 {
    valid.iter().enumerate().fold(0, |acc, (i, v)| acc | ((*v as u64) << i))
}

/// The content hash `set` would have as a cache file.
pub fn content_hash_of(set: &SampleSet) -> String {
    encode(set).1
}

/// Writes `set` to `path`; returns the content hash.
pub fn write_cache(path: &Path, set: &SampleSet) -> Result<String> {
    if set.config.history > 64 || set.config.future > 64 {
        return Err(Error::Invalid("the sample cache holds at most 64 history and 64 future steps".into()));
    }
    let (body, hash) = encode(set);
    let mut out = Vec::with_capacity(body.len() + 36);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(hash.as_bytes());
    out.extend_from_slice(&(body.len() as u64).to_le_bytes());
    out.extend_from_slice(&body);
    crate::error::write_atomic(path, &out)?;
    Ok(hash)
}

/// Reads bytes in order, naming the file and offset of anything wrong.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
    path: &'a Path,
}

impl<'a> Reader<'a> {
    fn err(&self, message: impl Into<String>) -> Error {
        Error::format(self.path, format!("byte {}", self.at), message)
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self
            .at
            .checked_add(n)
            .filter(|e| *e <= self.bytes.len())
            .ok_or_else(|| self.err("the file ends early (truncated)"))?;
        let out = &self.bytes[self.at..end];
        self.at = end;
        Ok(out)
    }

    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }

    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }

    fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into().expect("4 bytes")))
    }

    fn f64(&mut self) -> Result<f64> {
        Ok(f64::from_le_bytes(self.take(8)?.try_into().expect("8 bytes")))
    }

    fn count(&mut self, limit: usize, what: &str) -> Result<usize> {
        let n = self.u32()? as usize;
        if n > limit {
            return Err(self.err(format!("{what}: count {n} is impossible here (corrupt file)")));
        }
        Ok(n)
    }

    fn string(&mut self) -> Result<String> {
        let n = self.count(self.bytes.len(), "text")?;
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| self.err("text is not UTF-8"))
    }

    fn json<T: serde::de::DeserializeOwned>(&mut self, what: &str) -> Result<T> {
        let s = self.string()?;
        serde_json::from_str(&s).map_err(|e| self.err(format!("{what}: {e}")))
    }
}

/// Reads a cache written by [`write_cache`]; returns the set and its content hash.
pub fn read_cache(path: &Path) -> Result<(SampleSet, String)> {
    read_cache_split(path, SplitName::All)
}

/// [`read_cache`] keeping only the samples of one split (a server that shows the validation
/// scenes need not hold the training ones); the hash is still that of the whole file.
pub fn read_cache_split(path: &Path, keep: SplitName) -> Result<(SampleSet, String)> {
    let bytes = crate::error::read_file(path)?;
    let mut r = Reader { bytes: &bytes, at: 0, path };
    if r.take(8).ok() != Some(MAGIC.as_slice()) {
        return Err(Error::format(path, "byte 0", "not a sample cache (written by `parkdiffusion samples`)"));
    }
    let version = r.u32()?;
    if version != VERSION {
        return Err(r.err(format!(
            "cache format version {version}; this build reads version {VERSION}: rebuild it with `parkdiffusion samples`"
        )));
    }
    let hash = String::from_utf8_lossy(r.take(16)?).to_string();
    let len = r.u64()? as usize;
    let body = r.take(len)?;
    if content_hash(body) != hash {
        return Err(r.err("the content hash does not match: the file is damaged"));
    }
    let mut r = Reader { bytes: body, at: 0, path };
    let config: SampleConfig = r.json("sample configuration")?;
    config.validate()?;
    let split: Split = r.json("split")?;
    let n = r.count(len, "recordings")?;
    let mut recordings = Vec::with_capacity(n);
    for _ in 0..n {
        let name = r.string()?;
        let pieces = (0..r.count(len, "pieces")?)
            .map(|_| {
                let kind = r.take(1)?[0];
                if kind > 3 {
                    return Err(r.err(format!("piece kind {kind} (0 to 3)")));
                }
                let constraint = if kind & 1 == 1 { Constraint::Hard } else { Constraint::Soft };
                let points = (0..r.count(len, "points")?).map(|_| Ok([r.f64()?, r.f64()?])).collect::<Result<_>>()?;
                Ok(Piece { constraint, closed: kind & 2 == 2, points })
            })
            .collect::<Result<_>>()?;
        recordings.push(RecordingMap { name, pieces });
    }
    let n = r.count(len, "samples")?;
    let mut samples = Vec::with_capacity(n);
    for _ in 0..n {
        let (recording, frame) = (r.u32()?, r.u32()?);
        if recording as usize >= recordings.len() {
            return Err(r.err(format!("sample names recording {recording} of {}", recordings.len())));
        }
        let ego = EgoFrame { x: r.f64()?, y: r.f64()?, heading: r.f64()? };
        let agents = (0..r.count(len, "agents")?).map(|_| read_agent(&mut r, &config)).collect::<Result<_>>()?;
        let mut ids = || -> Result<Vec<u32>> {
            let n = r.count(len, "polylines")?;
            let pieces = recordings[recording as usize].pieces.len() as u32;
            let ids: Vec<u32> = (0..n).map(|_| r.u32()).collect::<Result<_>>()?;
            match ids.iter().find(|i| **i >= pieces) {
                Some(bad) => Err(r.err(format!("polyline {bad} of {pieces}"))),
                None => Ok(ids),
            }
        };
        let (soft, hard) = (ids()?, ids()?);
        if split.contains(keep, &recordings[recording as usize].name) {
            samples.push(Sample { recording, frame, ego, agents, soft, hard });
        }
    }
    Ok((SampleSet { config, recordings, samples, split }, hash))
}

fn read_agent(r: &mut Reader, cfg: &SampleConfig) -> Result<AgentSample> {
    let track = r.u32()?;
    let type_index = r.take(1)?[0] as usize;
    let agent_type = *AgentType::ALL.get(type_index).ok_or_else(|| r.err(format!("agent type {type_index}")))?;
    let size = [r.f32()?, r.f32()?];
    let unpack = |v: u64, n: usize| (0..n).map(|i| v >> i & 1 == 1).collect::<Vec<bool>>();
    let history_valid = unpack(r.u64()?, cfg.history);
    let history = (0..cfg.history)
        .map(|_| {
            let mut row = [0.0; super::FEATURES];
            for v in &mut row {
                *v = r.f32()?;
            }
            Ok(row)
        })
        .collect::<Result<_>>()?;
    let future_valid = unpack(r.u64()?, cfg.future);
    let future = (0..cfg.future).map(|_| Ok([r.f32()?, r.f32()?])).collect::<Result<_>>()?;
    Ok(AgentSample { track, agent_type, size, history, history_valid, future, future_valid })
}
