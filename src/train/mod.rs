//! Two-stage training (paper Sec. III-F, after LED): stage 1 trains the encoders and the denoiser
//! to predict the noise in noised ground truth; stage 2 freezes the denoiser and trains the rest —
//! initializer, kinematic layers, encoders — through the frozen leapfrog steps, with the weighted
//! min-over-K distance plus the cross-entropy of the mode probabilities. Each stage runs a model
//! whose frozen weights are plain tensors, so that no gradient is computed for them. AdamW with a per-epoch
//! exponential learning-rate decay, global gradient-norm clipping, a seed for everything random,
//! a progress bar with loss and ETA, validation figures after each stage-2 epoch, and a
//! checkpoint after every epoch (weights, optimizer moments, progress) that a resumed run continues
//! from exactly.

pub mod checkpoint;
pub mod init;
pub mod optimizer;
mod step;

use crate::eval::{Group, evaluate};
use crate::model::predictor::ModelPredictor;
use crate::model::{Architecture, Config, LossWeights, ParkDiffusion};
use crate::sample::{Sample, SampleSet, SplitName};
use crate::seeded::SeededRng;
use crate::{Error, Result};
use candle_core::{Device, Var};
use candle_nn::VarMap;
use checkpoint::{Checkpoint, EpochLog, OPTIMIZER, Progress, Provenance, WEIGHTS};
use optimizer::{AdamW, Params};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;
use step::step;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    pub seed: u64,
    /// The architecture to train (the samples' settings come from the data).
    pub model: Architecture,
    /// The weights of the stage-2 loss.
    pub loss: LossWeights,
    pub batch_size: usize,
    pub denoiser_epochs: usize,
    pub initializer_epochs: usize,
    pub learning_rate: f64,
    /// The learning rate is multiplied by this after every epoch.
    pub decay: f64,
    pub weight_decay: f64,
    /// Gradients are scaled down to this global norm.
    pub clip: f64,
    /// Train on at most this many samples per epoch (drawn anew each epoch); all when absent.
    pub samples_per_epoch: Option<usize>,
    /// Validation samples scored after each stage-2 epoch.
    pub val_samples: usize,
    /// Each batch is cut into this many shards, whose passes run side by side on rayon's pool.
    /// The trained weights depend on this number (through f32 rounding), never on the number of
    /// threads, so a run repeats exactly on any machine.
    pub shards: usize,
}

impl Default for TrainConfig {
    fn default() -> TrainConfig {
        TrainConfig {
            seed: 7,
            model: Architecture::default(),
            loss: LossWeights::default(),
            batch_size: 32,
            denoiser_epochs: 4,
            initializer_epochs: 6,
            learning_rate: 1e-3,
            decay: 0.8,
            weight_decay: 1e-4,
            clip: 5.0,
            samples_per_epoch: None,
            val_samples: 2000,
            shards: 2,
        }
    }
}

impl TrainConfig {
    fn model(&self, set: &SampleSet) -> Config {
        Config { sample: set.config.clone(), architecture: self.model.clone() }
    }

    /// The learning rate of `epoch` (from 0) of a stage, multiplied epoch by epoch as a run
    /// without a break does, so that a resumed run uses the very same rates.
    fn rate_of_epoch(&self, epoch: usize) -> f64 {
        (0..epoch).fold(self.learning_rate, |lr, _| lr * self.decay)
    }

    /// Whether a run with `self` continues one made with `other`: the same settings but for the
    /// epoch counts (a finished run may be trained for longer).
    fn continues(&self, other: &TrainConfig) -> bool {
        let epochless = |c: &TrainConfig| TrainConfig { denoiser_epochs: 0, initializer_epochs: 0, ..c.clone() };
        epochless(self) == epochless(other)
    }
}

/// The variables stage `stage` of `model` trains (see [`ParkDiffusion::trains`]), in name order.
fn stage_vars(model: &ParkDiffusion, varmap: &VarMap, stage: u8) -> Vec<(String, Var)> {
    let data = varmap.data().lock().expect("the variable map is not poisoned");
    let mut named: Vec<(String, Var)> =
        data.iter().filter(|(n, _)| model.trains(n, stage)).map(|(n, v)| (n.clone(), v.clone())).collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    named
}

/// `model` as stage `stage` trains it: the weights it updates are `varmap`'s variables, the
/// frozen ones plain tensors over the same values ([`init::frozen_but`]).
fn staged(model: &ParkDiffusion, varmap: &VarMap, stage: u8) -> Result<ParkDiffusion> {
    let vb = init::frozen_but(varmap, model.device(), |name| model.trains(name, stage));
    Ok(ParkDiffusion::new(model.config.clone(), vb)?)
}

/// The commit of the working tree, or "unknown" outside a git checkout.
fn git_commit() -> String {
    std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown".into())
}

/// Trains a model on the training split of `set` (content hash `hash`) into `out`; with `resume`,
/// continues the checkpoint there.
pub fn train(set: &SampleSet, hash: &str, cfg: &TrainConfig, out: &Path, resume: bool) -> Result<Checkpoint> {
    let train: Vec<&Sample> = set.of_split(SplitName::Train).collect();
    if train.is_empty() {
        return Err(Error::Invalid("the training split holds no samples".into()));
    }
    cfg.model.check()?;
    if cfg.batch_size == 0 || cfg.shards == 0 {
        return Err(Error::Invalid("training: batch_size and shards must each be at least 1".into()));
    }
    let mut varmap = VarMap::new();
    let (vb, hints) = init::builder(&varmap, &Device::Cpu);
    let model = ParkDiffusion::new(cfg.model(set), vb)?;
    let mut state = Checkpoint {
        model: model.config.clone(),
        training: cfg.clone(),
        provenance: Provenance {
            seed: cfg.seed,
            git_commit: git_commit(),
            data_hash: hash.to_string(),
            train_recordings: set.split.train.clone(),
            val_recordings: set.split.val.clone(),
            test_recordings: set.split.test.clone(),
        },
        progress: Progress { stage: 1, epochs_done: 0, seconds: 0.0 },
        history: Vec::new(),
        files: None,
    };
    if resume {
        // A run killed while saving goes on from its last committed checkpoint.
        let previous = checkpoint::recover(out, &[WEIGHTS, OPTIMIZER])?;
        if previous.model != state.model || previous.provenance.data_hash != hash || !cfg.continues(&previous.training) {
            return Err(Error::Invalid(format!(
                "cannot resume {}: it was trained with another configuration or other data",
                out.display()
            )));
        }
        varmap.load(out.join(WEIGHTS))?;
        state = Checkpoint { training: cfg.clone(), ..previous };
    } else {
        init::reseed(&varmap, &hints, cfg.seed)?;
    }
    let started = Instant::now() - std::time::Duration::from_secs_f64(state.progress.seconds);
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let mut last = None;
    for stage in [1u8, 2] {
        let epochs = if stage == 1 { cfg.denoiser_epochs } else { cfg.initializer_epochs };
        let done = match state.progress.stage.cmp(&stage) {
            std::cmp::Ordering::Less => 0,
            std::cmp::Ordering::Equal => state.progress.epochs_done,
            std::cmp::Ordering::Greater => epochs,
        };
        let mut opt =
            AdamW::new(stage_vars(&model, &varmap, stage), Params { weight_decay: cfg.weight_decay, ..Params::default() })?;
        if state.progress.stage == stage && done > 0 {
            // Within a stage, the moments carry on from where the run stopped.
            opt.load(&out.join(OPTIMIZER))?;
        }
        let trained = staged(&model, &varmap, stage)?;
        for epoch in done..epochs {
            opt.params.lr = cfg.rate_of_epoch(epoch);
            let loss = run_epoch(&trained, set, &train, cfg, stage, epoch, &mut opt)?;
            let mut log = EpochLog { stage, epoch, train_loss: loss, val_min_ade: None, val_min_fde: None, val_miss_rate: None };
            if stage == 2 {
                validate(&trained, set, cfg, &mut log)?;
            }
            eprintln!(
                "stage {stage} epoch {} of {epochs}: loss {loss:.4}{}",
                epoch + 1,
                log.val_min_fde.map_or(String::new(), |f| format!(", val minFDE {f:.3}"))
            );
            state.history.push(log);
            state.progress = Progress { stage, epochs_done: epoch + 1, seconds: started.elapsed().as_secs_f64() };
            checkpoint::save(out, &varmap, &opt, &mut state)?;
        }
        if state.progress.stage <= stage {
            state.progress = Progress { stage: stage + 1, epochs_done: 0, seconds: started.elapsed().as_secs_f64() };
        }
        last = Some(opt);
    }
    state.progress = Progress { stage: 2, epochs_done: cfg.initializer_epochs, seconds: started.elapsed().as_secs_f64() };
    checkpoint::save(out, &varmap, last.as_ref().expect("two stages ran"), &mut state)?;
    Ok(state)
}

/// The batches of one epoch and the generator for its noise: one generator per (seed, stage,
/// epoch), so that resuming replays the same epochs.
fn epoch_batches<'s>(train: &[&'s Sample], cfg: &TrainConfig, stage: u8, epoch: usize) -> (SeededRng, Vec<Vec<&'s Sample>>) {
    let mut rng = SeededRng::seed_from_u64(cfg.seed ^ ((stage as u64) << 32) ^ epoch as u64);
    let mut order: Vec<&Sample> = train.to_vec();
    order.shuffle(&mut rng);
    order.truncate(cfg.samples_per_epoch.unwrap_or(order.len()));
    let batches = batches_by_size(&mut order, cfg.batch_size.max(1), &mut rng).into_iter().map(<[_]>::to_vec).collect();
    (rng, batches)
}

#[allow(clippy::too_many_arguments)]
fn run_epoch(
    model: &ParkDiffusion,
    set: &SampleSet,
    train: &[&Sample],
    cfg: &TrainConfig,
    stage: u8,
    epoch: usize,
    opt: &mut AdamW,
) -> Result<f64> {
    let (mut rng, batches) = epoch_batches(train, cfg, stage, epoch);
    let bar = crate::progress::bar(batches.len() as u64, &format!("stage {stage}"));
    let (mut sum, mut count) = (0.0, 0usize);
    for chunk in &batches {
        sum += step(model, set, chunk, stage, &mut rng, cfg, opt)?;
        count += 1;
        bar.set_message(format!("stage {stage} loss {:.3}", sum / count as f64));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(sum / count.max(1) as f64)
}

/// Seconds a training epoch of each stage takes with `cfg` on `set`, from timing the first
/// `timed` batches of a fresh model's first epoch.
pub fn epoch_seconds(set: &SampleSet, cfg: &TrainConfig, timed: usize) -> Result<[f64; 2]> {
    let train: Vec<&Sample> = set.of_split(SplitName::Train).collect();
    let varmap = VarMap::new();
    let (vb, hints) = init::builder(&varmap, &Device::Cpu);
    let model = ParkDiffusion::new(cfg.model(set), vb)?;
    init::reseed(&varmap, &hints, cfg.seed)?;
    let mut seconds = [0.0; 2];
    for (stage, out) in [1u8, 2].into_iter().zip(&mut seconds) {
        let mut opt = AdamW::new(stage_vars(&model, &varmap, stage), Params { lr: cfg.learning_rate, ..Params::default() })?;
        let trained = staged(&model, &varmap, stage)?;
        let (mut rng, batches) = epoch_batches(&train, cfg, stage, 0);
        let n = timed.clamp(1, batches.len().max(1));
        let t = Instant::now();
        for chunk in batches.iter().take(n) {
            step(&trained, set, chunk, stage, &mut rng, cfg, &mut opt)?;
        }
        *out = t.elapsed().as_secs_f64() / n as f64 * batches.len() as f64;
    }
    Ok(seconds)
}

/// Cuts `order` into batches of similar agent counts: a batch is padded to its largest sample,
/// and the agent counts range from 1 to 64, so random batches would spend most of their compute
/// on padding. Sorting happens within pools of 16 batches, and the batches are shuffled, so each
/// epoch still mixes the whole set.
fn batches_by_size<'a, 's>(order: &'a mut [&'s Sample], size: usize, rng: &mut SeededRng) -> Vec<&'a [&'s Sample]> {
    for pool in order.chunks_mut(size * 16) {
        pool.sort_by_key(|s| s.agents.len());
    }
    let mut batches: Vec<&[&Sample]> = order.chunks(size).collect();
    batches.shuffle(rng);
    batches
}

/// Scores the model on the first `val_samples` validation samples (all agents).
fn validate(model: &ParkDiffusion, set: &SampleSet, cfg: &TrainConfig, log: &mut EpochLog) -> Result<()> {
    let val: Vec<Sample> = set.of_split(SplitName::Val).take(cfg.val_samples).cloned().collect();
    if val.is_empty() {
        return Ok(());
    }
    let subset =
        SampleSet { config: set.config.clone(), recordings: set.recordings.clone(), split: set.split.clone(), samples: val };
    // With the steps it trains with: the inference steps are chosen after training.
    let predictor = ModelPredictor { steps: model.config.architecture.leapfrog_steps, ..ModelPredictor::new(model, "model") };
    let e = evaluate(&subset, &predictor, SplitName::Val, None)?;
    if let Some(s) = e.groups.get(&Group::All).and_then(|a| a.summary()) {
        (log.val_min_ade, log.val_min_fde, log.val_miss_rate) = (Some(s.min_ade), Some(s.min_fde), Some(s.miss_rate));
    }
    Ok(())
}
