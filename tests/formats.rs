//! inD (with a Lanelet2 map) and plain trajectory tables, on small files written here in the
//! official layouts: what the readers make of them, the errors bad files get, and a
//! samples → train → eval run on each format through the command line.

mod common;

use common::ind::{LAT0, LON0, ind_dataset, write_table};
use parkdiffusion::formats::{ind, lanelet2, table, utm};
use parkdiffusion::scene::{AgentType, Constraint};
use std::path::PathBuf;
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pd-formats-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn ind_recordings_read_with_their_lanelet2_map() {
    let data = ind_dataset(&scratch("read"));
    let (rec, report) = ind::read_recording(&data, "07", None).unwrap();
    assert_eq!(rec.frame_count(), 750);
    assert!((rec.frame_rate() - 25.0).abs() < 1e-9);
    let types: Vec<AgentType> = rec.tracks.iter().map(|t| t.agent_type).collect();
    assert_eq!(types, [AgentType::Car, AgentType::Bus, AgentType::Pedestrian, AgentType::Bicycle]);
    assert_eq!(rec.tracks[0].size, [4.5, 1.8]);
    assert_eq!(rec.tracks[2].size, [0.0, 0.0], "VRUs keep inD's zero size");
    assert!((rec.tracks[1].states[0].heading - std::f64::consts::PI).abs() < 1e-9, "degrees become radians");
    assert!(rec.tracks[0].states[10].speed < 0.0, "the reversing car keeps a negative speed");

    assert_eq!(report.map.lanelets, 1);
    assert_eq!(report.map.not_drawn.get("virtual"), Some(&1));
    assert_eq!(rec.map.count(Constraint::Soft), 1);
    assert_eq!(rec.map.count(Constraint::Hard), 1);
    // Nodes land at their UTM position less the recording's origin.
    let origin = utm::project(LAT0, LON0, 32);
    let at = |dlat: f64, dlon: f64| {
        let [e, n] = utm::project(LAT0 + dlat, LON0 + dlon, 32);
        [e - origin[0], n - origin[1]]
    };
    let soft = rec.map.polylines.iter().find(|p| p.constraint == Constraint::Soft).unwrap();
    assert_eq!(soft.points, vec![at(0.00005, -0.0004), at(0.00005, 0.0), at(0.00005, 0.0004)]);
    assert!((soft.points[2][0] - 28.2).abs() < 0.3 && (soft.points[1][1] - 5.56).abs() < 0.05, "{:?}", soft.points);
    assert!(report.map_file.ends_with("maps/lanelets/01_bendplatz/location1.osm"));
    assert_eq!(lanelet2::constraint_of("fence"), Some(Constraint::Hard));
    assert_eq!(lanelet2::constraint_of("stop_line"), Some(Constraint::Soft));
}

/// `edit` changes one file of a fresh copy of the inD set; reading must fail naming `needle`.
fn ind_fails(name: &str, file: &str, edit: impl Fn(String) -> String, needle: &str) {
    let data = ind_dataset(&scratch(name));
    let path = if file.ends_with(".osm") { data.parent().unwrap().join(file) } else { data.join(file) };
    let text = edit(std::fs::read_to_string(&path).unwrap());
    std::fs::write(&path, text).unwrap();
    let err = ind::read_recording(&data, "07", None).unwrap_err().to_string();
    assert!(err.contains(needle), "expected `{needle}` in: {err}");
}

#[test]
fn bad_ind_files_fail_with_file_and_line() {
    let map = "maps/lanelets/01_bendplatz/location1.osm";
    ind_fails("row", "07_tracks.csv", |t| t.replacen("\n7,0,3,3,", "\n7,0,3\n7,0,3,3,", 1), "07_tracks.csv: line 5");
    ind_fails("number", "07_tracks.csv", |t| t.replacen(",-2,0,0,0\n", ",nan,0,0,0\n", 1), "column `lonVelocity`");
    ind_fails("class", "07_tracksMeta.csv", |t| t.replace(",car", ",tram"), "line 2: column `class`: unknown class `tram`");
    ind_fails("column", "07_tracksMeta.csv", |t| t.replace("numFrames", "frames"), "missing column `numFrames`");
    ind_fails("rate", "07_recordingMeta.csv", |t| t.replace(",25,13.89", ",5,13.89"), "past the duration");
    ind_fails("gap", "07_tracks.csv", |t| t.replacen("\n7,0,5,5,", "\n7,0,6,6,", 1), "frame 6 follows frame 4");
    ind_fails("node", map, |t| t.replace("<nd ref=\"-12\"/>", "<nd ref=\"-99\"/>"), "way 101: node -99 does not exist");
    ind_fails(
        "member",
        map,
        |t| t.replace("ref=\"101\" role", "ref=\"109\" role"),
        "relation 200: member way 109 does not exist",
    );
    ind_fails("xml", map, |t| t.replace("</osm>", "</os>"), "invalid XML");
    // Through the command line: the same message and a non-zero exit code.
    let data = ind_dataset(&scratch("cli"));
    let meta = data.join("08_tracksMeta.csv");
    std::fs::write(&meta, std::fs::read_to_string(&meta).unwrap().replace(",bicycle", ",unicycle")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_parkdiffusion")).args(["inspect", "--format", "ind"]).arg(&data).output().unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && text.contains("08_tracksMeta.csv: line 5") && text.contains("unicycle"), "{text}");
    let data = ind_dataset(&scratch("nomap"));
    std::fs::remove_dir_all(data.parent().unwrap().join("maps")).unwrap();
    let err = ind::read_recording(&data, "07", None).unwrap_err().to_string();
    assert!(err.contains("no Lanelet2 map") && err.contains("--map"), "{err}");
}

#[test]
fn tables_read_with_options_and_split_tracks_at_gaps() {
    let dir = scratch("table");
    let file = dir.join("walkers.txt");
    write_table(&file);
    let (rec, report) = table::read_table(&file, &table::TableOptions::default()).unwrap();
    assert_eq!(report.frame_step, 10, "inferred from the rows");
    assert_eq!(report.tracks_split_at_gaps, 1);
    assert_eq!(rec.tracks.len(), 5);
    assert_eq!(rec.frame_count(), 60);
    assert!((rec.frame_rate() - 2.5).abs() < 1e-9);
    let s = &rec.tracks[0].states[5];
    assert!((s.speed - 1.3f64.hypot(0.5)).abs() < 1e-2 && (s.heading - 1.3f64.atan2(0.5)).abs() < 1e-2, "{s:?}");
    assert!(rec.tracks.iter().all(|t| t.agent_type == AgentType::Pedestrian));

    let bad = dir.join("bad.txt");
    std::fs::write(&bad, "0 1 0.0 0.0\n10 1 0.5\n").unwrap();
    let err = table::read_table(&bad, &table::TableOptions::default()).unwrap_err().to_string();
    assert!(err.contains("bad.txt: line 2") && err.contains("3 columns"), "{err}");
    // Found by fuzzing: a frame far beyond the others allocated a frame time for every step between.
    std::fs::write(&bad, "0 1 0.0 0.0\n10 1 0.5 0.5\n24000000000 2 1.0 1.0\n").unwrap();
    let err = table::read_table(&bad, &table::TableOptions::default()).unwrap_err().to_string();
    assert!(err.contains("line 3") && err.contains("spans at most"), "{err}");
    std::fs::write(&bad, "0 1 0.0 0.0\n10 1 0.5 inf\n").unwrap();
    let err = table::read_table(&bad, &table::TableOptions::default()).unwrap_err().to_string();
    assert!(err.contains("line 2: column 4 (y)"), "{err}");
    std::fs::write(&bad, "0 1 0.0 0.0 Car\n10 1 0.5 0.1 Tram\n").unwrap();
    let opts = table::TableOptions { type_column: Some(4), ..Default::default() };
    let err = table::read_table(&bad, &opts).unwrap_err().to_string();
    assert!(err.contains("line 2: column 5: unknown agent type `Tram`"), "{err}");
}

fn run(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_parkdiffusion")).args(args).output().expect("the binary runs");
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "{args:?}: {text}");
    out
}

/// samples → train (tiny) → eval through the command line, with `data` the format's flags.
fn smoke(name: &str, data: &[&str], sample_config: Option<&str>) -> String {
    let dir = scratch(name);
    let cache = dir.join("samples.bin").display().to_string();
    let model = dir.join("model").display().to_string();
    let train_cfg = dir.join("train.json");
    std::fs::write(&train_cfg, r#"{"model": {"dim": 16, "heads": 2, "hidden": 32, "modes": 3}, "batch_size": 8, "denoiser_epochs": 1, "initializer_epochs": 1, "samples_per_epoch": 32, "val_samples": 16}"#).unwrap();
    let mut args: Vec<String> = ["samples", "--out", &cache].iter().map(|s| s.to_string()).collect();
    args.extend(data.iter().map(|s| s.to_string()));
    if let Some(cfg) = sample_config {
        let path = dir.join("samples.json");
        std::fs::write(&path, cfg).unwrap();
        args.extend(["--sample-config".to_string(), path.display().to_string()]);
    }
    run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    run(&["train", "--samples", &cache, "--out", &model, "--config", train_cfg.to_str().unwrap()]);
    // K and the denoising steps are inference settings, up to the trained ones.
    run(&["eval", "--samples", &cache, "--predictor", "model", "--model", &model, "--modes", "2", "--steps", "2"]);
    let wrong = Command::new(env!("CARGO_BIN_EXE_parkdiffusion"))
        .args(["eval", "--samples", &cache, "--predictor", "model", "--model", &model, "--modes", "4"])
        .output()
        .unwrap();
    assert!(!wrong.status.success() && String::from_utf8_lossy(&wrong.stderr).contains("--modes: 4 is not in 1..=3"));
    let out = run(&["eval", "--samples", &cache, "--predictor", "cv,model", "--model", &model, "--protocol", "once"]);
    String::from_utf8_lossy(&out.stdout).to_string()
}

#[test]
fn every_format_runs_samples_train_and_eval() {
    let data = ind_dataset(&scratch("smoke"));
    let table = smoke("ind", &["--format", "ind", "--data", data.to_str().unwrap(), "--locations", "1,2"], None);
    assert!(table.contains("| model |") && table.contains("not scored again"), "{table}");

    let dir = scratch("table-data");
    write_table(&dir.join("a.txt"));
    write_table(&dir.join("b.txt"));
    let centred = r#"{"centre": "agents", "radius": 30.0}"#;
    let table = smoke("tables", &["--format", "table", "--data", dir.to_str().unwrap(), "--time-step", "0.4"], Some(centred));
    assert!(table.contains("| model |"), "{table}");

    let dlp = scratch("dlp");
    let d = dlp.join("dlp").display().to_string();
    run(&["simulate", "--out", &d, "--recordings", "2", "--minutes", "0.5", "--seed", "3"]);
    let table = smoke("dlp-smoke", &["--data", &d], None);
    assert!(table.contains("| model |"), "{table}");
}
