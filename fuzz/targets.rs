//! The bodies of the fuzz targets, shared by the libFuzzer binaries (`fuzz_targets/`) and the
//! test that replays their corpora (`tests/robust/fuzz_corpus.rs`). Each takes arbitrary bytes, writes
//! the files a reader reads into a folder of its own (inputs with several files are split at
//! 0xFF bytes, which JSON, CSV and XML text never hold) or takes them as the body a client posts,
//! and runs the reader. Any error is a fine answer; a panic, an abort or a hang is a finding.

use parkdiffusion::formats::{dlp, ind, lanelet2, table};
use std::path::PathBuf;

/// A folder for one target in this process.
fn folder(target: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("pd-fuzz-{}-{target}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    dir
}

/// `data` split at 0xFF into `n` parts (missing ones empty).
fn parts(data: &[u8], n: usize) -> Vec<&[u8]> {
    let mut out: Vec<&[u8]> = data.splitn(n, |b| *b == 0xFF).collect();
    out.resize(n, &[]);
    out
}

fn write(dir: &std::path::Path, name: &str, bytes: &[u8]) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, bytes).expect("writing a fuzz input");
    path
}

/// The five DLP files of one recording.
pub fn dlp_reader(data: &[u8]) {
    let dir = folder("dlp");
    for (kind, bytes) in ["scene", "frames", "agents", "instances", "obstacles"].iter().zip(parts(data, 5)) {
        write(&dir, &format!("DJI_0001_{kind}.json"), bytes);
    }
    let _ = dlp::read_recording(&dir, "DJI_0001");
}

/// An inD recording's three CSV files (and no map).
pub fn ind_reader(data: &[u8]) {
    let dir = folder("ind");
    for (kind, bytes) in ["recordingMeta", "tracksMeta", "tracks"].iter().zip(parts(data, 3)) {
        write(&dir, &format!("00_{kind}.csv"), bytes);
    }
    let map = write(&dir, "location1.osm", b"<osm></osm>");
    let _ = ind::read_recording(&dir, "00", Some(&map));
}

/// A Lanelet2 map.
pub fn lanelet2_reader(data: &[u8]) {
    let file = write(&folder("lanelet2"), "map.osm", data);
    let _ = lanelet2::read_map(&file, |lat, lon| [lon, lat]);
}

/// A plain trajectory table.
pub fn table_reader(data: &[u8]) {
    let file = write(&folder("table"), "table.txt", data);
    let _ = table::read_table(&file, &table::TableOptions::default());
}

/// A sample cache.
pub fn cache_reader(data: &[u8]) {
    let file = write(&folder("cache"), "samples.bin", data);
    let _ = parkdiffusion::sample::read_cache(&file);
}

/// A body posted to `POST /predict`, decoded, checked and made the model's sample.
pub fn posted_scene(data: &[u8]) {
    use parkdiffusion::api::body::decode;
    use parkdiffusion::api::dto::PostedScene;
    let cfg = parkdiffusion::sample::SampleConfig::default();
    let Ok(scene) = decode::<PostedScene>(data) else { return };
    let Ok((recording, _, ego)) = parkdiffusion::api::posted::recording_of(&scene, cfg.history, cfg.dt, cfg.piece_length) else {
        return;
    };
    let _ = parkdiffusion::sample::scene_sample(&recording, ego, cfg.history - 1, &cfg);
}

/// A target's body.
pub type Target = fn(&[u8]);

/// Every target by name, for the corpus replay.
pub const TARGETS: [(&str, Target); 6] = [
    ("dlp_reader", dlp_reader),
    ("ind_reader", ind_reader),
    ("lanelet2_reader", lanelet2_reader),
    ("table_reader", table_reader),
    ("cache_reader", cache_reader),
    ("posted_scene", posted_scene),
];
