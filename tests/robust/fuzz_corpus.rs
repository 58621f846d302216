//! Replays the fuzz targets' corpora (`fuzz/corpus/<target>/`, the seeds and whatever fuzzing
//! kept) through the same target bodies the fuzzers run: every input must be answered without a
//! panic. Fuzzing itself runs outside the tests (`cargo +nightly fuzz run <target>` in `fuzz/`).

#[path = "../../fuzz/targets.rs"]
mod targets;

use std::path::Path;

#[test]
fn every_corpus_input_is_answered_without_a_panic() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus");
    for (name, target) in targets::TARGETS {
        let dir = root.join(name);
        let mut inputs: Vec<_> = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())).flatten().collect();
        inputs.sort_by_key(|e| e.path());
        assert!(!inputs.is_empty(), "{name} has no seed");
        for input in inputs {
            // A fuzzer running beside the tests replaces its corpus files as it goes.
            let Ok(bytes) = std::fs::read(input.path()) else { continue };
            target(&bytes);
        }
    }
}

#[test]
fn the_seeds_are_read_whole() {
    // Seeds that the readers refuse would only teach the fuzzer error paths.
    let seed =
        |name: &str| std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus").join(name).join("small")).unwrap();
    let dir = std::env::temp_dir().join(format!("pd-seed-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let table = dir.join("t.txt");
    std::fs::write(&table, seed("table_reader")).unwrap();
    assert!(parkdiffusion::formats::table::read_table(&table, &Default::default()).is_ok());
    let osm = dir.join("m.osm");
    std::fs::write(&osm, seed("lanelet2_reader")).unwrap();
    assert!(parkdiffusion::formats::lanelet2::read_map(&osm, |lat, lon| [lon, lat]).is_ok());
    let cache = dir.join("s.bin");
    std::fs::write(&cache, seed("cache_reader")).unwrap();
    assert!(parkdiffusion::sample::read_cache(&cache).is_ok());
    let dlp = seed("dlp_reader");
    for (kind, part) in ["scene", "frames", "agents", "instances", "obstacles"].iter().zip(dlp.split(|b| *b == 0xFF)) {
        std::fs::write(dir.join(format!("DJI_0001_{kind}.json")), part).unwrap();
    }
    let read = parkdiffusion::formats::dlp::read_recording(&dir, "DJI_0001");
    assert!(read.is_ok(), "{:?}", read.err());
    let ind = seed("ind_reader");
    for (kind, part) in ["recordingMeta", "tracksMeta", "tracks"].iter().zip(ind.split(|b| *b == 0xFF)) {
        std::fs::write(dir.join(format!("00_{kind}.csv")), part).unwrap();
    }
    let read = parkdiffusion::formats::ind::read_recording(&dir, "00", Some(&osm));
    assert!(read.is_ok(), "{:?}", read.err());
    let scene: parkdiffusion::api::dto::PostedScene = parkdiffusion::api::body::decode(&seed("posted_scene")).unwrap();
    assert!(parkdiffusion::api::posted::recording_of(&scene, 10, 0.4, 6.0).is_ok());
    std::fs::remove_dir_all(dir).unwrap();
}
