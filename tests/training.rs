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
    // …but not with other data or other settings.
    assert!(train(&set, "other", &tiny_training(), &a, true).is_err());
    assert!(train(&set, "hash", &TrainConfig { learning_rate: 0.5, ..tiny_training() }, &a, true).is_err());
    std::fs::remove_dir_all(base).unwrap();
}

/// A batch is cut into the configuration's number of shards whatever the machine, so the weights
/// come out the same on one thread as on three.
#[test]
fn the_weights_depend_on_the_shards_not_on_the_threads() {
    let set = samples();
    let base = std::env::temp_dir().join(format!("pd-shards-{}", std::process::id()));
    let weights = |threads: usize| {
        let dir = base.join(threads.to_string());
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| train(&set, "hash", &tiny_training(), &dir, false)).unwrap();
        std::fs::read(dir.join("model.safetensors")).unwrap()
    };
    assert_eq!(weights(1), weights(3));
    let zero = train(&set, "hash", &TrainConfig { shards: 0, ..tiny_training() }, &base.join("zero"), false);
    assert!(zero.unwrap_err().to_string().contains("shards"));
    std::fs::remove_dir_all(base).unwrap();
}

/// A run stopped after an epoch and resumed ends with the very weights of a run without a break:
/// the optimizer's moments, the learning rate and the epochs' random draws all carry on.
#[test]
fn a_resumed_run_is_the_run_without_a_break() {
    let set = samples();
    let base = std::env::temp_dir().join(format!("pd-resume-{}", std::process::id()));
    let (whole, stopped) = (base.join("whole"), base.join("stopped"));
    let full = TrainConfig { initializer_epochs: 3, ..tiny_training() };
    let unbroken = train(&set, "hash", &full, &whole, false).unwrap();
    // The same run stopped after the first stage-2 epoch, then resumed for the other two.
    train(&set, "hash", &TrainConfig { initializer_epochs: 1, ..full.clone() }, &stopped, false).unwrap();
    let resumed = train(&set, "hash", &full, &stopped, true).unwrap();
    let losses = |c: &parkdiffusion::train::checkpoint::Checkpoint| c.history.iter().map(|h| h.train_loss).collect::<Vec<_>>();
    assert_eq!(losses(&resumed), losses(&unbroken));
    let weights = |d: &std::path::Path| std::fs::read(d.join("model.safetensors")).unwrap();
    assert_eq!(weights(&stopped), weights(&whole));
    assert_eq!(resumed.training, full);

    // Without the optimizer's state a run cannot go on exactly, and says so.
    std::fs::remove_file(stopped.join("optimizer.safetensors")).unwrap();
    let more = TrainConfig { initializer_epochs: 4, ..full.clone() };
    train(&set, "hash", &TrainConfig { initializer_epochs: 2, ..full.clone() }, &whole, false).unwrap();
    std::fs::remove_file(whole.join("optimizer.safetensors")).unwrap();
    let err = train(&set, "hash", &more, &whole, true).unwrap_err().to_string();
    assert!(err.contains("optimizer.safetensors"), "{err}");
    std::fs::remove_dir_all(base).unwrap();
}

#[test]
fn the_model_report_holds_every_table() {
    use parkdiffusion::model::Components;
    use parkdiffusion::model_report::{Trained, build, find_config, report_markdown};
    let set = samples_of(3);
    let base = std::env::temp_dir().join(format!("pd-report-{}", std::process::id()));
    let mut vanilla = tiny_training();
    vanilla.model.components = Components { map: false, types: false, kinematics: false };
    let load = |dir: std::path::PathBuf, cfg: &TrainConfig| {
        train(&set, "hash", cfg, &dir, false).unwrap();
        let (model, checkpoint) = load_model(&dir).unwrap();
        Trained { dir, model, checkpoint }
    };
    let full = load(base.join("full"), &tiny_training());
    let (model, checkpoint) = load_model(&full.dir).unwrap();
    let ablations = [load(base.join("vanilla"), &vanilla), Trained { dir: full.dir.clone(), model, checkpoint }];
    assert!(build(&set, "other", &full, &ablations, vec![]).is_err(), "a model trained on other data is refused");

    let report = build(&set, "hash", &full, &ablations, vec!["the command".into()]).unwrap();
    assert_eq!(report.table_1.predictors.len(), 3);
    assert_eq!(report.masking.len(), 5);
    assert_eq!(report.ablations[0].row.name, "vanilla (LED)");
    assert!(report.ablations[0].feasibility.is_some(), "each ablation's vehicle modes are checked against the map");
    // A row without kinematic layers is scored once more with its vehicles held to μg; a row with
    // them holds its own.
    let held = report.ablations[0].held.as_ref().expect("the vanilla row held to μg");
    assert_eq!(held.groups[&Group::All].agents, report.ablations[0].row.groups[&Group::All].agents);
    assert!(report.ablations[1].held.is_none());
    let all = &report.ratios_to_ekf[&Group::All];
    assert!(all.min_fde.is_finite() && all.min_fde > 0.0);
    assert!(report.model.parameters > 0 && report.model.weights_bytes > 4 * report.model.parameters as u64);
    assert_eq!(report.data.test_samples, set.of_split(SplitName::Test).count());
    assert_eq!(report.table_1.data.split, SplitName::Test, "published figures come from the test split");
    // The temperature is fitted on validation and scored on test: its "as given" figures are the
    // model's own on test.
    let tempered = report.temperature.iter().find(|t| t.group == Group::All).expect("a temperature for all agents");
    let given = report.table_1.predictors[2].probability.get(&Group::All).unwrap();
    assert_eq!(tempered.before.ece, given.ece);
    assert!((0.25..=4.0).contains(&tempered.temperature));
    let text = report_markdown(&report);
    // One ablation is no ladder of the paper's steps: shown, not judged.
    assert!(report.ladders.is_empty() && report.ladders_held.is_empty());
    let parts = ["Table I", "Table III", "Table IV", "Table V", "| 100 |", "the command", "no step is judged"];
    let new = [
        "brier-minFDE",
        "Feasibility of vehicle modes",
        "minJFDE",
        "By observed history steps",
        "Error along the horizon",
        "beyond the limits [%] |",
        "held to ‖a‖ ≤ μg after the fact",
        "| pedestrian | MR |",
        "tempered on the validation split",
    ];
    for part in parts.into_iter().chain(new) {
        assert!(text.contains(part), "the report lacks {part}:\n{text}");
    }

    // The reproducing command names the configuration file that matches the checkpoint.
    let configs = base.join("configs");
    std::fs::create_dir_all(&configs).unwrap();
    std::fs::write(configs.join("a.json"), serde_json::to_string(&vanilla).unwrap()).unwrap();
    std::fs::write(configs.join("b.json"), serde_json::to_string(&tiny_training()).unwrap()).unwrap();
    assert_eq!(find_config(&configs, &tiny_training()), Some((configs.join("b.json"), None)));
    assert_eq!(find_config(&configs, &TrainConfig::default()), None);
    // A repeat with another seed names the file and the seed to pass beside it.
    let reseeded = TrainConfig { seed: tiny_training().seed + 1, ..tiny_training() };
    assert_eq!(find_config(&configs, &reseeded), Some((configs.join("b.json"), Some(reseeded.seed))));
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

/// Stage 2 leaves the denoiser exactly as stage 1 trained it — with its own context encoder
/// (LED) and with the shared one (whose encoder stage 2 does train).
#[test]
fn stage_two_never_changes_the_denoiser_or_its_own_context() {
    use parkdiffusion::model::DenoiserContext;
    let set = samples();
    let base = std::env::temp_dir().join(format!("pd-frozen-{}", std::process::id()));
    for context in [DenoiserContext::Own, DenoiserContext::Shared] {
        let mut cfg = tiny_training();
        cfg.model.denoiser_context = context;
        let stage1 = TrainConfig { initializer_epochs: 0, ..cfg.clone() };
        let (one, both) = (base.join(format!("{context:?}-1")), base.join(format!("{context:?}-2")));
        train(&set, "hash", &stage1, &one, false).unwrap();
        train(&set, "hash", &cfg, &both, false).unwrap();
        let read = |dir: &std::path::Path| {
            candle_core::safetensors::load(dir.join("model.safetensors"), &candle_core::Device::Cpu).unwrap()
        };
        let (before, after) = (read(&one), read(&both));
        let values = |t: &candle_core::Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let (mut frozen, mut trained) = (0, 0);
        for (name, tensor) in &before {
            let same = values(tensor) == values(&after[name]);
            if name.starts_with("denoiser.") {
                assert!(same, "{context:?}: stage 2 changed {name}");
                frozen += 1;
            } else if name.starts_with("initializer.") {
                assert!(!same, "{context:?}: stage 2 did not train {name}");
                trained += 1;
            }
        }
        let own_context = before.keys().any(|n| n.starts_with("denoiser.context.agent_encoder."));
        assert_eq!(own_context, context == DenoiserContext::Own);
        assert!(frozen > 6 && trained > 6);
        // The shared context is trained in stage 2, so the denoiser sees another context.
        let shared_changed = before.iter().any(|(n, t)| n.starts_with("agent_encoder.") && values(t) != values(&after[n]));
        assert!(shared_changed, "{context:?}: stage 2 trains the initializer's context encoder");
    }
    std::fs::remove_dir_all(base).ok();
}

/// A kill at any point of a save leaves the last committed checkpoint: before `config.json` is
/// replaced, the previous one (its staged files dropped); after, the new one (its staged files
/// renamed into place). Either way the run resumes to the weights of a run without a break. Each
/// kill is made by leaving the files as the save's steps would have left them.
#[test]
fn a_kill_while_saving_leaves_the_last_committed_checkpoint() {
    use parkdiffusion::train::checkpoint::{load_model, recover};
    let set = samples();
    let base = std::env::temp_dir().join(format!("pd-kill-{}", std::process::id()));
    let full = TrainConfig { initializer_epochs: 3, ..tiny_training() };
    let whole = base.join("whole");
    train(&set, "hash", &full, &whole, false).unwrap();
    let (one, two) = (base.join("one"), base.join("two"));
    train(&set, "hash", &TrainConfig { initializer_epochs: 1, ..full.clone() }, &one, false).unwrap();
    train(&set, "hash", &TrainConfig { initializer_epochs: 2, ..full.clone() }, &two, false).unwrap();
    let read = |p: std::path::PathBuf| std::fs::read(p).unwrap();
    let files = ["model.safetensors", "optimizer.safetensors"];
    // The save of epoch 2 over the checkpoint of epoch 1, killed after `stage` or after `commit`.
    let killed = |name: &str, committed: bool| {
        let dir = base.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        for f in files.into_iter().chain(["config.json"]) {
            std::fs::copy(one.join(f), dir.join(f)).unwrap();
        }
        for f in files {
            std::fs::copy(two.join(f), dir.join(format!("{f}.partial"))).unwrap();
        }
        if committed {
            std::fs::copy(two.join("config.json"), dir.join("config.json")).unwrap();
        }
        dir
    };
    for (name, committed, expected) in [("staged", false, &one), ("committed", true, &two)] {
        let dir = killed(name, committed);
        load_model(&dir).unwrap();
        for f in files {
            assert_eq!(read(dir.join(f)), read(expected.join(f)), "{name}: {f}");
            assert!(!dir.join(format!("{f}.partial")).exists(), "{name}: {f}.partial is left");
        }
        let resumed = train(&set, "hash", &full, &dir, true).unwrap();
        assert_eq!(resumed.history.len(), 1 + 3);
        assert_eq!(read(dir.join("model.safetensors")), read(whole.join("model.safetensors")), "{name}");
    }
    // Killed half-way through writing a staged file: that file is dropped.
    let dir = killed("cut", false);
    let staged = read(dir.join("model.safetensors.partial"));
    std::fs::write(dir.join("model.safetensors.partial"), &staged[..staged.len() / 2]).unwrap();
    recover(&dir, &files).unwrap();
    assert_eq!(read(dir.join("model.safetensors")), read(one.join("model.safetensors")));
    // Weights that are not the ones config.json names are refused, naming the file.
    std::fs::write(dir.join("model.safetensors"), b"not weights").unwrap();
    let err = load_model(&dir).err().expect("damaged weights are refused").to_string();
    assert!(err.contains("model.safetensors") && err.contains("damaged"), "{err}");
    std::fs::remove_dir_all(base).unwrap();
}

/// `calibrate` reads the validation split only, chooses steps by its rule, and the temperatures
/// it writes make the model give the probabilities the evaluation's tempering scored.
#[test]
fn calibration_chooses_on_validation_and_the_model_applies_its_temperatures() {
    use parkdiffusion::calibrate::calibrate;
    use parkdiffusion::eval::probability::temperature;
    use parkdiffusion::scene::Class;
    let set = samples_of(3);
    let base = std::env::temp_dir().join(format!("pd-calibrate-{}", std::process::id()));
    train(&set, "hash", &tiny_training(), &base, false).unwrap();
    let (mut model, _) = load_model(&base).unwrap();
    model.config.architecture.temperatures.insert(Class::Vehicle, 3.0);
    let chosen = calibrate(&set, &mut model).unwrap();
    assert!(model.config.architecture.temperatures.is_empty(), "calibration fits the trained probabilities");
    let trained = model.config.architecture.leapfrog_steps;
    assert_eq!(chosen.steps.iter().map(|r| r.steps).collect::<Vec<_>>(), (1..=trained).collect::<Vec<_>>());
    let reference = chosen.steps[trained - 1].min_fde;
    let fewest = chosen.steps.iter().find(|r| r.min_fde <= reference * 1.03).unwrap().steps;
    assert_eq!(chosen.inference_steps, fewest);
    let without_test = calibrate(&set.clone().without(SplitName::Test), &mut model).unwrap();
    // The same choices (the figures agree up to the order of the parallel sums).
    assert_eq!((without_test.inference_steps, without_test.by_class()), (chosen.inference_steps, chosen.by_class()));
    for (a, b) in without_test.steps.iter().zip(&chosen.steps) {
        assert!((a.min_fde - b.min_fde).abs() < 1e-9);
    }
    assert!(chosen.temperatures.iter().any(|t| t.class == Class::Pedestrian));

    // Grid temperatures 2 and 1/2 for pedestrians and vehicles, applied by the model, give the
    // figures the evaluation's own tempering gives the untempered model.
    let at = |model: &parkdiffusion::model::ParkDiffusion| {
        let p = ModelPredictor { steps: chosen.inference_steps, ..ModelPredictor::new(model, "model") };
        evaluate(&set, &p, SplitName::Val, None).unwrap()
    };
    let untempered = at(&model);
    model.config.architecture.temperatures = [(Class::Pedestrian, temperature(18)), (Class::Vehicle, temperature(6))].into();
    let tempered = at(&model);
    for (group, index) in [(Group::Pedestrian, 18), (Group::Vehicle, 6)] {
        let (want, got) =
            (untempered.probability[&group].summary_at(index).unwrap(), tempered.probability[&group].summary().unwrap());
        assert!((want.ece - got.ece).abs() < 1e-5 && (want.brier_min_fde - got.brier_min_fde).abs() < 1e-5, "{group:?}");
        assert_ne!(untempered.probability[&group].summary().unwrap().ece, got.ece, "{group:?}: tempering changed nothing");
    }
    std::fs::remove_dir_all(base).unwrap();
}
