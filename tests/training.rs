//! Two-stage training on a tiny configuration: it runs, writes a checkpoint that loads back and
//! predicts the same, is repeatable for a seed, and resumes.

mod common;

use common::tiny_training;
use parkdiffusion::eval::{Group, evaluate};
use parkdiffusion::model::predictor::ModelPredictor;
use parkdiffusion::sample::{SampleConfig, SampleSet, Split, SplitName, build_set};
use parkdiffusion::sim::{SimConfig, simulate_recording};
use parkdiffusion::train::checkpoint::load_model;
use parkdiffusion::train::{TrainConfig, train};

/// The samples of `n` short recordings, split by default (three make train, val and test).
fn samples_of(n: usize) -> SampleSet {
    let cfg = SimConfig { recordings: n, minutes: 0.5, warmup_s: 90.0, ..SimConfig::default() };
    let recs: Vec<_> = (0..n).map(|i| simulate_recording(&cfg, i).0).collect();
    let names: Vec<String> = recs.iter().map(|r| r.name.clone()).collect();
    build_set(&recs, &SampleConfig::default(), Split::by_tenths(&names)).unwrap().0
}

fn samples() -> SampleSet {
    samples_of(2)
}

#[test]
fn training_writes_a_repeatable_checkpoint_that_predicts() {
    let set = samples();
    let base = std::env::temp_dir().join(format!("pd-train-{}", std::process::id()));
    let (a, b) = (base.join("a"), base.join("b"));
    let first = train(&set, "hash", &tiny_training(), &a, false).unwrap();
    assert_eq!(first.history.len(), 2);
    assert!(first.history[1].val_min_fde.is_some_and(|f| f.is_finite()));
    assert_eq!(first.provenance.data_hash, "hash");
    let second = train(&set, "hash", &tiny_training(), &b, false).unwrap();
    assert_eq!(first.history, second.history, "the same seed trains the same model");
    assert_eq!(std::fs::read(a.join("model.safetensors")).unwrap(), std::fs::read(b.join("model.safetensors")).unwrap());

    let (model, checkpoint) = load_model(&a).unwrap();
    assert_eq!(checkpoint, first);
    let predictor = ModelPredictor::new(&model, "model");
    let e = evaluate(&set, &predictor, SplitName::Val, None).unwrap();
    let all = e.groups[&Group::All].summary().unwrap();
    assert!(all.min_fde.is_finite() && all.agents > 0);

    // Resuming a finished run trains nothing more and keeps the weights.
    let before = std::fs::read(a.join("model.safetensors")).unwrap();
    let resumed = train(&set, "hash", &tiny_training(), &a, true).unwrap();
    assert_eq!(resumed.history.len(), 2);
    assert_eq!(std::fs::read(a.join("model.safetensors")).unwrap(), before);
    // …but not with other data.
    assert!(train(&set, "other", &tiny_training(), &a, true).is_err());
    std::fs::remove_dir_all(base).unwrap();
}

#[test]
fn the_model_report_holds_every_table() {
    use parkdiffusion::eval::model_report::{Trained, build, find_config, report_markdown};
    use parkdiffusion::model::Components;
    let set = samples_of(3);
    let base = std::env::temp_dir().join(format!("pd-report-{}", std::process::id()));
    let vanilla = TrainConfig { components: Components { map: false, types: false, kinematics: false }, ..tiny_training() };
    let load = |dir: std::path::PathBuf, cfg: &TrainConfig| {
        train(&set, "hash", cfg, &dir, false).unwrap();
        let (model, checkpoint) = load_model(&dir).unwrap();
        Trained { dir, model, checkpoint }
    };
    let full = load(base.join("full"), &tiny_training());
    let ablations = [load(base.join("vanilla"), &vanilla)];
    assert!(build(&set, "other", &full, &ablations, vec![]).is_err(), "a model trained on other data is refused");

    let report = build(&set, "hash", &full, &ablations, vec!["the command".into()]).unwrap();
    assert_eq!(report.table_1.predictors.len(), 3);
    assert_eq!(report.masking.len(), 5);
    assert_eq!(report.ablations[0].row.name, "vanilla (LED-style)");
    assert!(report.ratios_to_ekf.min_fde.is_finite() && report.ratios_to_ekf.min_fde > 0.0);
    assert!(report.model.parameters > 0 && report.model.weights_bytes > 4 * report.model.parameters as u64);
    assert_eq!(report.data.test_samples, set.of_split(SplitName::Test).count());
    assert_eq!(report.table_1.data.split, SplitName::Test, "published figures come from the test split");
    let text = report_markdown(&report);
    for part in ["Table I", "Table III", "Table IV", "Table V", "| 100 |", "the command", "minFDE along the rows"] {
        assert!(text.contains(part), "the report lacks {part}:\n{text}");
    }

    // The reproducing command names the configuration file that matches the checkpoint.
    let configs = base.join("configs");
    std::fs::create_dir_all(&configs).unwrap();
    std::fs::write(configs.join("a.json"), serde_json::to_string(&vanilla).unwrap()).unwrap();
    std::fs::write(configs.join("b.json"), serde_json::to_string(&tiny_training()).unwrap()).unwrap();
    assert_eq!(find_config(&configs, &tiny_training()), Some(configs.join("b.json")));
    assert_eq!(find_config(&configs, &TrainConfig::default()), None);
    std::fs::remove_dir_all(base).unwrap();
}

#[test]
fn training_never_reads_the_test_split() {
    let set = samples_of(3);
    let split = set.split.clone();
    assert!(set.of_split(SplitName::Test).count() > 0, "the test split holds samples");
    // Every number of every test sample made unusable: reading any of them would change (or
    // poison) the weights.
    let mut poisoned = set.clone();
    for s in poisoned.samples.iter_mut().filter(|s| split.test.contains(&set.recordings[s.recording as usize].name)) {
        for a in &mut s.agents {
            a.history.iter_mut().for_each(|h| h.fill(f32::NAN));
            a.future.iter_mut().for_each(|f| *f = [f32::NAN; 2]);
        }
    }
    let base = std::env::temp_dir().join(format!("pd-test-split-{}", std::process::id()));
    let with = train(&poisoned, "hash", &tiny_training(), &base.join("with"), false).unwrap();
    let without = train(&set.clone().without(SplitName::Test), "hash", &tiny_training(), &base.join("without"), false).unwrap();
    assert_eq!(with.history, without.history);
    let weights = |d: &str| std::fs::read(base.join(d).join("model.safetensors")).unwrap();
    assert_eq!(weights("with"), weights("without"));
    assert_eq!(with.provenance.test_recordings, split.test);
    std::fs::remove_dir_all(base).unwrap();
}
