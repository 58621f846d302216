//! The command line end to end on a tiny simulated set: simulate → inspect → samples → bench → eval, and
//! bad input (data, predictors, a model or data given to `serve`) that fails with a clear message
//! and a non-zero exit code.

use std::path::Path;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_parkdiffusion")).args(args).output().expect("the binary runs")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

#[test]
fn the_pipeline_runs_from_the_command_line() {
    let dir = std::env::temp_dir().join(format!("pd-cli-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let o = run(&["simulate", "--out", d, "--recordings", "2", "--minutes", "0.5", "--seed", "3"]);
    assert!(o.status.success(), "{}", text(&o));
    let o = run(&["inspect", "--format", "dlp", d]);
    assert!(o.status.success() && text(&o).contains("DJI_0002") && text(&o).contains("2 recordings"), "{}", text(&o));
    // `--json -`: only the JSON, on standard output.
    let o = run(&["inspect", "--json", "-", d]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("standard output is JSON alone");
    assert_eq!(v.as_array().map(Vec::len), Some(2));
    let cache = dir.join("samples.bin");
    let figures = dir.join("samples.json");
    let o = run(&["samples", "--data", d, "--out", cache.to_str().unwrap(), "--json", figures.to_str().unwrap()]);
    assert!(o.status.success() && text(&o).contains("training samples"), "{}", text(&o));
    // Every recording's own mix, with its split; together they hold every sample once.
    let f: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&figures).unwrap()).unwrap();
    let recordings = f["per_recording"].as_array().unwrap();
    let names: Vec<&str> = recordings.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["DJI_0001", "DJI_0002"]);
    let splits: Vec<&str> = recordings.iter().map(|r| r["split"].as_str().unwrap()).collect();
    assert_eq!(splits, ["train", "val"]);
    let per_recording: u64 = recordings.iter().map(|r| r["samples"].as_u64().unwrap()).sum();
    let per_split: u64 = ["train", "val", "test"].iter().map(|s| f["samples"][s].as_u64().unwrap()).sum();
    assert!(per_recording > 0 && per_recording == per_split, "{per_recording} vs {per_split}");
    for r in recordings.iter().filter(|r| r["samples"].as_u64() > Some(0)) {
        let total: f64 = r["mix"].as_array().unwrap().iter().map(|m| m.as_f64().unwrap()).sum();
        assert!((total - 100.0).abs() < 1e-6, "{r}");
    }
    // Progress bars are for a terminal: none in captured output.
    assert!(!text(&o).contains("ETA"), "{}", text(&o));
    // `bench` with the shipped model, predictions 50 ms apart: the pause is kept (60 predictions a
    // scene size, each 50 ms after the last) and lies outside the timings (a one-agent prediction
    // takes a few milliseconds; with the pause inside, none would be under 50).
    let bench = dir.join("bench.json");
    let started = std::time::Instant::now();
    let o = run(&[
        "bench",
        "--samples",
        cache.to_str().unwrap(),
        "--model",
        "models/parkdiffusion-sim",
        "--pause-ms",
        "50",
        "--json",
        bench.to_str().unwrap(),
    ]);
    assert!(o.status.success() && text(&o).contains("50 ms apart"), "{}", text(&o));
    let b: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&bench).unwrap()).unwrap();
    assert_eq!(b["pause_ms"], 50);
    let sizes = b["scene_latency"].as_array().unwrap();
    assert!(!sizes.is_empty());
    for l in sizes {
        let (p50, p95) = (l["p50_ms"].as_f64().unwrap(), l["p95_ms"].as_f64().unwrap());
        assert!(0.0 < p50 && p50 <= p95 && p50 < 50.0, "{l}");
    }
    assert!(started.elapsed() >= std::time::Duration::from_millis(50 * 60 * sizes.len() as u64));
    let json = dir.join("eval.json");
    let dump = dir.join("dump.jsonl");
    let o = run(&[
        "eval",
        "--samples",
        cache.to_str().unwrap(),
        "--split",
        "all",
        "--json",
        json.to_str().unwrap(),
        "--dump",
        dump.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("| ekf |") && text(&o).contains("| cv |"));
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let all = &report["predictors"][1]["groups"]["all"];
    assert!(all["min_fde"].as_f64().unwrap() >= 0.0 && all["agents"].as_u64().unwrap() > 0);
    let first: serde_json::Value = serde_json::from_str(std::fs::read_to_string(&dump).unwrap().lines().next().unwrap()).unwrap();
    assert_eq!(first["truth"].as_array().unwrap().len(), 10);
    assert_eq!(first["modes"][0].as_array().unwrap().len(), 10);
    // `calibrate` on a copy of the shipped model: the settings it chose on the validation
    // recording, written into the copy's config.json, which still loads.
    let model = dir.join("model");
    std::fs::create_dir_all(&model).unwrap();
    for file in ["config.json", "model.safetensors"] {
        std::fs::copy(format!("models/parkdiffusion-sim/{file}"), model.join(file)).unwrap();
    }
    let chosen = dir.join("calibrate.json");
    let m = model.to_str().unwrap();
    let o = run(&["calibrate", "--model", m, "--samples", cache.to_str().unwrap(), "--json", chosen.to_str().unwrap()]);
    assert!(o.status.success() && text(&o).contains("| steps | minFDE [m] |"), "{}", text(&o));
    let chosen: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&chosen).unwrap()).unwrap();
    let config: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(model.join("config.json")).unwrap()).unwrap();
    let architecture = &config["model"]["architecture"];
    assert_eq!(chosen["steps"].as_array().unwrap().len() as u64, architecture["leapfrog_steps"].as_u64().unwrap());
    assert_eq!(architecture["inference_steps"], chosen["inference_steps"]);
    for t in chosen["temperatures"].as_array().unwrap() {
        assert_eq!(architecture["temperatures"][t["class"].as_str().unwrap()], t["temperature"], "{config}");
    }
    assert!(chosen["temperatures"].as_array().unwrap().iter().any(|t| t["class"] == "pedestrian"), "{chosen}");
    let o = run(&["eval", "--predictor", "model", "--model", m, "--samples", cache.to_str().unwrap()]);
    assert!(o.status.success(), "{}", text(&o));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_input_fails_clearly() {
    let o = run(&["eval", "--data", "/nonexistent/dlp"]);
    assert!(!o.status.success() && text(&o).contains("/nonexistent/dlp"), "{}", text(&o));
    let o = run(&["eval", "--predictor", "oracle", "--samples", "x"]);
    assert!(!o.status.success() && text(&o).contains("unknown predictor `oracle`"), "{}", text(&o));
    let empty = std::env::temp_dir().join(format!("pd-empty-{}", std::process::id()));
    std::fs::create_dir_all(&empty).unwrap();
    let o = run(&["inspect", empty.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("no DLP recording"), "{}", text(&o));
    assert!(!Path::new("/nonexistent/dlp").exists());
}

#[test]
fn the_exit_code_tells_the_class_of_error() {
    // Usage (clap) and bad arguments: 2; bad data: 3; input or output: 4.
    assert_eq!(run(&["inspect", "--no-such-flag"]).status.code(), Some(2));
    let o = run(&["eval", "--predictor", "oracle", "--samples", "x"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    let bad = std::env::temp_dir().join(format!("pd-bad-config-{}.json", std::process::id()));
    std::fs::write(&bad, "{not json").unwrap();
    let o = run(&["train", "--config", bad.to_str().unwrap(), "--out", "/tmp/never"]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    let o = run(&["inspect", "--data", "/nonexistent/dlp"]);
    assert_eq!(o.status.code(), Some(4), "{}", text(&o));
    std::fs::remove_file(&bad).unwrap();
}

#[test]
fn serve_fails_clearly_on_a_bad_model_or_data() {
    let o = run(&["serve", "--addr", "127.0.0.1:0", "--model", "/nonexistent/model"]);
    assert!(!o.status.success() && text(&o).contains("/nonexistent/model"), "{}", text(&o));

    // A model directory whose weights are not safetensors.
    let dir = std::env::temp_dir().join(format!("pd-bad-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/parkdiffusion-sim/config.json");
    std::fs::copy(shipped, dir.join("config.json")).unwrap();
    std::fs::write(dir.join("model.safetensors"), b"not weights").unwrap();
    let o = run(&["serve", "--addr", "127.0.0.1:0", "--model", dir.to_str().unwrap()]);
    assert!(!o.status.success() && text(&o).contains("model.safetensors"), "{}", text(&o));
    std::fs::remove_dir_all(&dir).unwrap();

    // The data is loaded after the server listens; a bad directory still ends it with the path.
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/parkdiffusion-sim");
    let o = run(&["serve", "--addr", "127.0.0.1:0", "--model", model.to_str().unwrap(), "--data", "/nonexistent/dlp"]);
    assert!(!o.status.success() && text(&o).contains("/nonexistent/dlp"), "{}", text(&o));
}
