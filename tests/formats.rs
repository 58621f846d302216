//! inD (with a Lanelet2 map) and plain trajectory tables, on small files written here in the
//! official layouts: what the readers make of them, the errors bad files get, and a
//! samples → train → eval run on each format through the command line.

use parkdiffusion::formats::{ind, lanelet2, table, utm};
use parkdiffusion::scene::{AgentType, Constraint};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const LAT0: f64 = 50.7825;
const LON0: f64 = 6.0698;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pd-formats-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A Lanelet2 map near (LAT0, LON0): a dashed thin line, a curbstone, a virtual line and one
/// lanelet between the first two.
fn osm() -> String {
    let node = |id: i32, dlat: f64, dlon: f64| format!("  <node id=\"{id}\" lat=\"{}\" lon=\"{}\"/>\n", LAT0 + dlat, LON0 + dlon);
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<osm version=\"0.6\" generator=\"test\">\n");
    for (i, dlon) in [-0.0004, 0.0, 0.0004].iter().enumerate() {
        s += &node(-(i as i32) - 1, 0.00005, *dlon);
        s += &node(-(i as i32) - 11, -0.00005, *dlon);
        s += &node(-(i as i32) - 21, 0.0002, *dlon);
    }
    let way = |id: i32, nodes: [i32; 3], tags: &str| {
        let nd: String = nodes.iter().map(|n| format!("    <nd ref=\"{n}\"/>\n")).collect();
        format!("  <way id=\"{id}\">\n{nd}{tags}  </way>\n")
    };
    s += &way(100, [-1, -2, -3], "    <tag k=\"type\" v=\"line_thin\"/>\n    <tag k=\"subtype\" v=\"dashed\"/>\n");
    s += &way(101, [-11, -12, -13], "    <tag k=\"type\" v=\"curbstone\"/>\n    <tag k=\"subtype\" v=\"high\"/>\n");
    s += &way(102, [-21, -22, -23], "    <tag k=\"type\" v=\"virtual\"/>\n");
    s += "  <relation id=\"200\">\n    <member type=\"way\" ref=\"100\" role=\"left\"/>\n    <member type=\"way\" ref=\"101\" role=\"right\"/>\n    <tag k=\"type\" v=\"lanelet\"/>\n  </relation>\n</osm>\n";
    s
}

/// An inD recording `id` at location 1: a car, a truck, a pedestrian and a cyclist crossing the
/// frame in straight lines at 25 Hz for 30 s; the car reverses.
fn write_ind(data: &Path, id: &str) {
    let frames = 750;
    let origin = utm::project(LAT0, LON0, 32);
    let meta = format!(
        "recordingId,locationId,frameRate,speedLimit,weekday,startTime,duration,numTracks,numVehicles,numVRUs,latLocation,lonLocation,xUtmOrigin,yUtmOrigin,orthoPxToMeter\n{},1,25,13.89,Tuesday,8,{},4,2,2,{LAT0},{LON0},{},{},0.0126\n",
        id.parse::<u32>().unwrap(),
        frames as f64 / 25.0,
        origin[0],
        origin[1]
    );
    std::fs::write(data.join(format!("{id}_recordingMeta.csv")), meta).unwrap();
    // class, width, length, start, velocity, heading (degrees)
    let agents = [
        ("car", 1.8, 4.5, [-20.0f64, -2.0], [-2.0f64, 0.0], 0.0),
        ("truck_bus", 2.5, 9.0, [20.0, 2.0], [-3.0, 0.0], 180.0),
        ("pedestrian", 0.0, 0.0, [0.0, -15.0], [0.0, 1.2], 90.0),
        ("bicycle", 0.0, 0.0, [-15.0, 5.0], [4.0, 0.5], 7.125),
    ];
    let mut tracks_meta = String::from("recordingId,trackId,initialFrame,finalFrame,numFrames,width,length,class\n");
    let mut tracks = String::from(
        "recordingId,trackId,frame,trackLifetime,xCenter,yCenter,heading,width,length,xVelocity,yVelocity,xAcceleration,yAcceleration,lonVelocity,latVelocity,lonAcceleration,latAcceleration\n",
    );
    for (k, (class, w, l, p, v, h)) in agents.iter().enumerate() {
        writeln!(tracks_meta, "{},{k},0,{},{frames},{w},{l},{class}", id.parse::<u32>().unwrap(), frames - 1).unwrap();
        let lon = if k == 0 { -2.0 } else { v[0].hypot(v[1]) };
        for f in 0..frames {
            let t = f as f64 / 25.0;
            let (x, y) = (p[0] + v[0] * t, p[1] + v[1] * t);
            writeln!(
                tracks,
                "{},{k},{f},{f},{x:.4},{y:.4},{h},{w},{l},{},{},0,0,{lon},0,0,0",
                id.parse::<u32>().unwrap(),
                v[0],
                v[1]
            )
            .unwrap();
        }
    }
    std::fs::write(data.join(format!("{id}_tracksMeta.csv")), tracks_meta).unwrap();
    std::fs::write(data.join(format!("{id}_tracks.csv")), tracks).unwrap();
}

/// The official layout: `data/XX_*.csv` beside `maps/lanelets/01_bendplatz/location1.osm`.
fn ind_dataset(name: &str) -> PathBuf {
    let root = scratch(name);
    let data = root.join("data");
    std::fs::create_dir_all(&data).unwrap();
    write_ind(&data, "07");
    write_ind(&data, "08");
    let maps = root.join("maps/lanelets/01_bendplatz");
    std::fs::create_dir_all(&maps).unwrap();
    std::fs::write(maps.join("location1.osm"), osm()).unwrap();
    data
}

/// A pedestrian table: frame ids stepping by 10, four walkers, one of them missing for a while.
fn write_table(file: &Path) {
    let mut s = String::new();
    for f in 0..60u32 {
        for a in 0..4u32 {
            if a == 3 && (30..35).contains(&f) {
                continue;
            }
            let t = f as f64 * 0.4;
            let (x, y) = (a as f64 * 2.0 + 0.5 * t, 1.3 * t - a as f64);
            writeln!(s, "{}\t{}\t{x:.3}\t{y:.3}", f * 10, a + 1).unwrap();
        }
    }
    std::fs::write(file, s).unwrap();
}

#[test]
fn ind_recordings_read_with_their_lanelet2_map() {
    let data = ind_dataset("read");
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
    let data = ind_dataset(name);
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
    let data = ind_dataset("nomap");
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
    std::fs::write(&train_cfg, r#"{"dim": 16, "heads": 2, "hidden": 32, "modes": 3, "batch_size": 8, "denoiser_epochs": 1, "initializer_epochs": 1, "samples_per_epoch": 32, "val_samples": 16}"#).unwrap();
    let mut args: Vec<String> = ["samples", "--out", &cache].iter().map(|s| s.to_string()).collect();
    args.extend(data.iter().map(|s| s.to_string()));
    if let Some(cfg) = sample_config {
        let path = dir.join("samples.json");
        std::fs::write(&path, cfg).unwrap();
        args.extend(["--sample-config".to_string(), path.display().to_string()]);
    }
    run(&args.iter().map(String::as_str).collect::<Vec<_>>());
    run(&["train", "--samples", &cache, "--out", &model, "--config", train_cfg.to_str().unwrap()]);
    let out = run(&["eval", "--samples", &cache, "--predictor", "cv,model", "--model", &model, "--protocol", "once"]);
    String::from_utf8_lossy(&out.stdout).to_string()
}

#[test]
fn every_format_runs_samples_train_and_eval() {
    let data = ind_dataset("smoke");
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
