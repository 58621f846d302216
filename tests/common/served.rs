//! One tiny trained model and a dataset of two simulated recordings (written as DLP files, so
//! that stream replays can read them), built once per test binary.

use parkdiffusion::api::catalog::served_model;
use parkdiffusion::api::{Dataset, ServedModel};
use parkdiffusion::data::Source;
use parkdiffusion::sample::{SampleConfig, Split, build_set};
use parkdiffusion::sim::{SimConfig, simulate_recording};
use parkdiffusion::train::train;
use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

/// Where the tiny model was trained to.
pub fn model_dir() -> PathBuf {
    std::env::temp_dir().join(format!("pd-served-{}", std::process::id()))
}

pub fn loaded() -> &'static (Arc<ServedModel>, Arc<Dataset>) {
    static ONCE: OnceLock<(Arc<ServedModel>, Arc<Dataset>)> = OnceLock::new();
    ONCE.get_or_init(|| {
        let cfg = SimConfig { recordings: 2, minutes: 0.5, warmup_s: 90.0, ..SimConfig::default() };
        let recs: Vec<_> = (0..2).map(|i| simulate_recording(&cfg, i).0).collect();
        let data = model_dir().join("dlp");
        for r in &recs {
            parkdiffusion::formats::dlp::write_recording(&data, r).unwrap();
        }
        let names: Vec<String> = recs.iter().map(|r| r.name.clone()).collect();
        let set = build_set(&recs, &SampleConfig::default(), Split::by_tenths(&names)).unwrap().0;
        let dir = model_dir().join("model");
        train(&set, "hash", &super::tiny_training(), &dir, false).unwrap();
        let mut served = served_model("tiny".into(), &dir).unwrap();
        served.report = Some(serde_json::json!({"table_1": {}}));
        let dataset = Dataset {
            name: "sim".into(),
            format: "dlp".into(),
            model: "tiny".into(),
            set: Arc::new(set),
            hash: "hash".into(),
            source: Source { data: Some(data), ..Source::default() },
        };
        (Arc::new(served), Arc::new(dataset))
    })
}
