//! Complete or refused data: the built-in set's manifest catches recordings cut short or removed
//! since they were simulated (they are simulated again), and a sample cache is built again when
//! the files it was made from change or when it cannot be read.

use parkdiffusion::data::builtin::ensure_with;
use parkdiffusion::data::{Source, load_samples};
use parkdiffusion::sample::{SampleConfig, SplitName};
use parkdiffusion::sim::SimConfig;
use std::path::Path;

fn small() -> SimConfig {
    SimConfig { recordings: 2, minutes: 0.3, warmup_s: 30.0, ..SimConfig::default() }
}

fn size(p: &Path) -> u64 {
    std::fs::metadata(p).unwrap().len()
}

#[test]
fn the_built_in_set_is_completed_when_a_recording_is_cut_short_or_missing() {
    let dir = std::env::temp_dir().join(format!("pd-data-builtin-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let names = ["DJI_0001".to_string(), "DJI_0002".to_string()];
    ensure_with(&dir, &names, &small()).unwrap();
    let instances = dir.join("DJI_0001_instances.json.gz");
    // The built-in set is kept compressed.
    assert!(!dir.join("DJI_0001_instances.json").exists());
    let whole = size(&instances);
    // Cut short after it was written (a disk that filled up, a copy interrupted): simulated again.
    let file = std::fs::OpenOptions::new().write(true).open(&instances).unwrap();
    file.set_len(whole / 2).unwrap();
    drop(file);
    ensure_with(&dir, &names, &small()).unwrap();
    assert_eq!(size(&instances), whole);
    // A file removed: the same.
    std::fs::remove_file(dir.join("DJI_0002_agents.json.gz")).unwrap();
    ensure_with(&dir, &names, &small()).unwrap();
    assert!(dir.join("DJI_0002_agents.json.gz").exists());
    // Another configuration (here another seed) is not this set: all of it is simulated again.
    let other = SimConfig { seed: 99, ..small() };
    ensure_with(&dir, &names[..1], &other).unwrap();
    assert!(!dir.join("DJI_0002_scene.json.gz").exists(), "the recordings of the other configuration are removed");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_sample_cache_is_built_again_when_its_files_change_or_it_cannot_be_read() {
    let dir = std::env::temp_dir().join(format!("pd-data-cache-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cfg = small();
    for i in 0..2 {
        parkdiffusion::formats::dlp::write_recording(&dir, &parkdiffusion::sim::simulate_recording(&cfg, i).0).unwrap();
    }
    let source = Source { data: Some(dir.clone()), ..Source::default() };
    let (first, hash) = load_samples(&source, &SampleConfig::default(), SplitName::All).unwrap();
    let (cache, sources) = (dir.join("samples.bin"), dir.join("samples.bin.sources.json"));
    assert!(cache.exists() && sources.exists());
    let listed = std::fs::read_to_string(&sources).unwrap();
    assert!(listed.contains("DJI_0001_instances.json"), "{listed}");
    // The same recording written again later: the cache is made again from it.
    std::thread::sleep(std::time::Duration::from_millis(1100));
    parkdiffusion::formats::dlp::write_recording(&dir, &parkdiffusion::sim::simulate_recording(&cfg, 0).0).unwrap();
    let (again, same_hash) = load_samples(&source, &SampleConfig::default(), SplitName::All).unwrap();
    assert_ne!(std::fs::read_to_string(&sources).unwrap(), listed, "the sources were listed again");
    assert_eq!((again.samples.len(), same_hash.as_str()), (first.samples.len(), hash.as_str()));
    // A cache cut short is built again instead of stopping the command.
    std::fs::write(&cache, &std::fs::read(&cache).unwrap()[..100]).unwrap();
    let (rebuilt, _) = load_samples(&source, &SampleConfig::default(), SplitName::All).unwrap();
    assert_eq!(rebuilt.samples.len(), first.samples.len());
    assert!(size(&cache) > 100);
    std::fs::remove_dir_all(dir).unwrap();
}
