//! The DLP reader and writer: a written recording reads back identically, and broken files give
//! errors that name the file, the token and the field — never a panic.

use parkdiffusion::formats::dlp::{read_recording, recording_names, write_recording, write_recording_gzip};
use parkdiffusion::scene::AgentType;
use parkdiffusion::sim::{SimConfig, simulate_recording};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn small() -> SimConfig {
    SimConfig { recordings: 1, minutes: 0.5, warmup_s: 60.0, ..SimConfig::default() }
}

fn written(tag: &str) -> (PathBuf, String) {
    let dir = std::env::temp_dir().join(format!("pd-dlp-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (rec, _) = simulate_recording(&small(), 0);
    write_recording(&dir, &rec).unwrap();
    (dir, rec.name)
}

fn file(dir: &Path, name: &str, kind: &str) -> PathBuf {
    dir.join(format!("{name}_{kind}.json"))
}

fn edit(dir: &Path, name: &str, kind: &str, f: impl FnOnce(&mut Value)) {
    let path = file(dir, name, kind);
    let mut v: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    f(&mut v);
    std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
}

fn error_of(dir: &Path, name: &str) -> String {
    read_recording(dir, name).expect_err("the broken recording must not read").to_string()
}

#[test]
fn written_recordings_read_back_identically() {
    let (rec, _) = simulate_recording(&small(), 0);
    let dir = std::env::temp_dir().join(format!("pd-dlp-roundtrip-{}", std::process::id()));
    write_recording(&dir, &rec).unwrap();
    let (back, report) = read_recording(&dir, &rec.name).unwrap();
    // Compare piece by piece first, for a readable failure.
    assert_eq!(
        (back.tracks.len(), back.obstacles.len(), back.frame_count()),
        (rec.tracks.len(), rec.obstacles.len(), rec.frame_count())
    );
    for (i, (a, b)) in back.tracks.iter().zip(&rec.tracks).enumerate() {
        assert_eq!((a.agent_type, a.size, a.first_frame), (b.agent_type, b.size, b.first_frame), "track {i}");
        if let Some(k) = (0..a.states.len()).find(|&k| a.states[k] != b.states[k]) {
            panic!("track {i} state {k}: read {:?}, wrote {:?}", a.states[k], b.states[k]);
        }
    }
    assert_eq!(back, rec);
    assert_eq!(report, Default::default());
    // Reversing vehicles keep their negative speed although the file stores it unsigned.
    assert!(rec.tracks.iter().flat_map(|t| &t.states).any(|s| s.speed < -0.1), "the simulator should reverse");
    let instances: Value = serde_json::from_str(&std::fs::read_to_string(file(&dir, &rec.name, "instances")).unwrap()).unwrap();
    assert!(instances.as_object().unwrap().values().all(|i| i["speed"].as_f64().unwrap() >= 0.0));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn gzip_compressed_recordings_read_as_the_plain_ones() {
    let (rec, _) = simulate_recording(&small(), 0);
    let dir = std::env::temp_dir().join(format!("pd-dlp-gzip-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    write_recording_gzip(&dir, &rec).unwrap();
    let packed: u64 = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().metadata().unwrap().len()).sum();
    assert!(!file(&dir, &rec.name, "instances").exists() && recording_names(&dir).unwrap() == vec![rec.name.clone()]);
    assert_eq!(read_recording(&dir, &rec.name).unwrap().0, rec);
    write_recording(&dir, &rec).unwrap();
    let plain: u64 = ["scene", "frames", "agents", "instances", "obstacles"]
        .iter()
        .map(|k| std::fs::metadata(file(&dir, &rec.name, k)).unwrap().len())
        .sum();
    assert!(packed * 2 < plain, "compressed {packed} bytes, plain {plain}");
    // A compressed file cut short is named, with what is wrong with it.
    std::fs::remove_file(file(&dir, &rec.name, "agents")).unwrap();
    let path = dir.join(format!("{}_agents.json.gz", rec.name));
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let e = error_of(&dir, &rec.name);
    assert!(e.contains("_agents.json.gz") && e.contains("decompressed"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn missing_and_truncated_files_are_named() {
    let (dir, name) = written("missing");
    std::fs::remove_file(file(&dir, &name, "obstacles")).unwrap();
    let e = error_of(&dir, &name);
    assert!(e.contains("_obstacles.json"), "{e}");
    let (dir, name) = written("truncated");
    let path = file(&dir, &name, "agents");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    let e = error_of(&dir, &name);
    assert!(e.contains("_agents.json") && e.contains("line 1 column") && e.contains("invalid JSON"), "{e}");
}

#[test]
fn bad_fields_name_file_token_and_field() {
    let (dir, name) = written("fields");
    let mut token = String::new();
    edit(&dir, &name, "instances", |v| {
        let (t, inst) = v.as_object_mut().unwrap().iter_mut().next().unwrap();
        token = t.clone();
        inst["coords"] = serde_json::json!([1.0, "x"]);
    });
    let e = error_of(&dir, &name);
    assert!(e.contains("_instances.json") && e.contains(&token) && e.contains("coords"), "{e}");

    let (dir, name) = written("missing-field");
    edit(&dir, &name, "instances", |v| {
        let (t, inst) = v.as_object_mut().unwrap().iter_mut().next().unwrap();
        token = t.clone();
        inst.as_object_mut().unwrap().remove("heading");
    });
    let e = error_of(&dir, &name);
    assert!(e.contains(&token) && e.contains("`heading`") && e.contains("_instances.json"), "{e}");

    // A number too large for f64 is not finite: JSON has no NaN, this is how inf arrives.
    let (dir, name) = written("inf");
    let path = file(&dir, &name, "obstacles");
    let text = std::fs::read_to_string(&path).unwrap();
    let broken = text.replacen("\"heading\":", "\"heading\":1e999,\"was\":", 1);
    std::fs::write(&path, broken).unwrap();
    let e = error_of(&dir, &name);
    assert!(e.contains("_obstacles.json"), "{e}");
}

#[test]
fn dangling_tokens_and_disorder_are_reported() {
    let (dir, name) = written("dangling");
    edit(&dir, &name, "agents", |v| {
        let agent = v.as_object_mut().unwrap().values_mut().next().unwrap();
        agent["first_instance"] = Value::String("deadbeef".repeat(5));
    });
    let e = error_of(&dir, &name);
    assert!(e.contains("deadbeef") && e.contains("first_instance") && e.contains("not in"), "{e}");

    let (dir, name) = written("order");
    edit(&dir, &name, "frames", |v| {
        let frames = v.as_object_mut().unwrap();
        let second =
            frames.values().find(|f| f["prev"] != "" && f["next"] != "").unwrap()["frame_token"].as_str().unwrap().to_string();
        frames.get_mut(&second).unwrap()["timestamp"] = serde_json::json!(-5.0);
    });
    let e = error_of(&dir, &name);
    assert!(e.contains("out of order") && e.contains("_frames.json"), "{e}");
}

#[test]
fn unknown_types_are_kept_and_counted() {
    let (dir, name) = written("unknown");
    edit(&dir, &name, "agents", |v| {
        let agent = v.as_object_mut().unwrap().values_mut().next().unwrap();
        agent["type"] = Value::String("Hovercraft".into());
    });
    let (rec, report) = read_recording(&dir, &name).unwrap();
    assert_eq!(report.unknown_types.get("Hovercraft"), Some(&1));
    assert_eq!(rec.tracks.iter().filter(|t| t.agent_type == AgentType::Undefined).count(), 1);
}

#[test]
fn escaped_strings_read_as_the_plain_ones() {
    let (dir, name) = written("escaped");
    let (plain, _) = read_recording(&dir, &name).unwrap();
    // Every token's first character and every type name written as a JSON escape: the reader
    // borrows plain strings from the file and must still read these.
    for kind in ["frames", "agents", "instances", "obstacles", "scene"] {
        let path = file(&dir, &name, kind);
        let text = std::fs::read_to_string(&path).unwrap();
        let bytes = text.as_bytes();
        let mut out = String::new();
        let mut i = 0;
        while i < bytes.len() {
            let token = bytes.len() > i + 41 && bytes[i] == b'"' && bytes[i + 41] == b'"';
            if token && bytes[i + 1..i + 41].iter().all(u8::is_ascii_hexdigit) {
                out.push_str(&format!("\"\\u{:04x}{}", bytes[i + 1], &text[i + 2..i + 42]));
                i += 42;
            } else {
                out.push(bytes[i] as char);
                i += 1;
            }
        }
        let out = out.replace("\"Car\"", "\"C\\u0061r\"").replace("\"Pedestrian\"", "\"Pedestri\\u0061n\"");
        assert!(out.len() > text.len(), "{kind}: nothing was escaped");
        std::fs::write(&path, out).unwrap();
    }
    let (escaped, report) = read_recording(&dir, &name).unwrap();
    assert_eq!(escaped, plain);
    assert_eq!(report, Default::default());
    std::fs::remove_dir_all(dir).unwrap();
}
