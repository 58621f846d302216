//! The model's parts on tiny configurations: shapes, masks, gradients for every weight, save and
//! load, a short overfit, Heun against the closed form, the acceleration bound on the final
//! modes, and the shipped model.

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{Optimizer, VarBuilder, VarMap};
use parkdiffusion::model::batch::Batch;
use parkdiffusion::model::kinematics::{G, Kinematics, MU, bound, clamp_acceleration};
use parkdiffusion::model::{Architecture, Config, DenoiserContext, LossWeights, MapView, Output, ParkDiffusion, PedestrianAxis};
use parkdiffusion::sample::{SampleConfig, SampleSet, Split, build_set};
use parkdiffusion::scene::{AgentType, Class};
use parkdiffusion::sim::{SimConfig, simulate_recording};

/// The samples of half a minute of recording `index` (0 is the quietest of its ten, 9 the busiest).
fn samples_of(index: usize) -> SampleSet {
    let cfg = SimConfig { recordings: 1, minutes: 0.5, warmup_s: 90.0, ..SimConfig::default() };
    let rec = simulate_recording(&cfg, index).0;
    let name = rec.name.clone();
    build_set(&[rec], &SampleConfig::default(), Split { train: vec![name], val: vec![], test: vec![] }).unwrap().0
}

fn samples() -> SampleSet {
    samples_of(0)
}

fn tiny(set: &SampleSet) -> Config {
    Config {
        architecture: Architecture { dim: 16, heads: 2, hidden: 32, modes: 3, ..Default::default() },
        ..Config::new(set.config.clone())
    }
}

fn model(set: &SampleSet) -> (VarMap, ParkDiffusion) {
    built(tiny(set))
}

/// A model of `config` with its weights drawn from [`SEED`]: the same test on every run.
fn built(config: Config) -> (VarMap, ParkDiffusion) {
    let varmap = VarMap::new();
    let (vb, hints) = parkdiffusion::train::init::builder(&varmap, &Device::Cpu);
    let m = ParkDiffusion::new(config, vb).unwrap();
    parkdiffusion::train::init::reseed(&varmap, &hints, SEED).unwrap();
    (varmap, m)
}

/// `tiny` with each agent attending to its nearest polylines only.
fn tiny_local(set: &SampleSet) -> Config {
    let mut cfg = tiny(set);
    cfg.architecture.map_view = MapView::Local(4);
    cfg
}

fn batch(set: &SampleSet, picks: &[usize], soft: usize, hard: usize) -> Batch {
    let chosen: Vec<_> = picks.iter().map(|&i| &set.samples[i]).collect();
    Batch::new(set, &chosen, soft, hard, &Device::Cpu).unwrap()
}

#[test]
fn outputs_have_the_right_shapes_and_probabilities() {
    let set = samples();
    let (_, m) = model(&set);
    let b = batch(&set, &[0, 1, 2], 64, 48);
    let out = m.predict(&b, None).unwrap();
    let agents = b.agent_mask.dim(1).unwrap();
    assert_eq!(out.trajectories.dims(), &[3, agents, 3, 10, 2]);
    let sums: Vec<Vec<f32>> = out.probabilities.sum(2).unwrap().to_vec2().unwrap();
    assert!(sums.iter().flatten().all(|s| (s - 1.0).abs() < 1e-5));
    let values: Vec<f32> = out.trajectories.flatten_all().unwrap().to_vec1().unwrap();
    assert!(values.iter().all(|v| v.is_finite()));
}

#[test]
fn padding_never_changes_real_agents() {
    let set = samples();
    for config in [tiny(&set), tiny_local(&set)] {
        padding_changes_nothing(&set, &built(config).1);
    }
}

fn padding_changes_nothing(set: &SampleSet, m: &ParkDiffusion) {
    // The sample with the fewest agents, alone and beside the one with the most.
    let order: Vec<usize> = {
        let mut v: Vec<usize> = (0..set.samples.len()).collect();
        v.sort_by_key(|&i| set.samples[i].agents.len());
        v
    };
    let (small, big) = (order[0], order[order.len() - 1]);
    assert!(set.samples[big].agents.len() > set.samples[small].agents.len());
    let n = set.samples[small].agents.len();
    let alone = m.predict(&batch(set, &[small], 64, 48), None).unwrap();
    let beside = m.predict(&batch(set, &[small, big], 80, 60), None).unwrap();
    let a = alone.trajectories.narrow(1, 0, n).unwrap();
    let b = beside.trajectories.narrow(0, 0, 1).unwrap().narrow(1, 0, n).unwrap();
    let diff = (a - b).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
    assert!(diff < 1e-4, "padding moved a real agent's prediction by {diff}");
}

/// Values in the padded history steps of agents seen for only part of the history cannot change
/// any output.
#[test]
fn padded_history_steps_cannot_change_any_output() {
    let set = samples_of(9);
    // The ego frame, the agent frame with pedestrians along their motion (which reads an
    // earlier step than the current one), and the local view of the map.
    let mut motion = tiny(&set);
    (motion.architecture.agent_frame, motion.architecture.pedestrian_axis) = (true, PedestrianAxis::Motion);
    for config in [tiny(&set), motion, tiny_local(&set)] {
        padded_steps_change_nothing(&set, &built(config).1);
    }
}

fn padded_steps_change_nothing(set: &SampleSet, m: &ParkDiffusion) {
    let partial: Vec<usize> = (0..set.samples.len())
        .filter(|&i| set.samples[i].agents.iter().any(|a| a.history_valid.iter().any(|v| !v)))
        .take(4)
        .collect();
    assert!(!partial.is_empty(), "no agent with a partial history to test");
    let b = batch(set, &partial, 64, 48);
    let clean = m.predict(&b, None).unwrap();
    let mut garbage = b.clone();
    let noise = Tensor::randn(0f32, 50.0, b.features.shape(), &Device::Cpu).unwrap();
    // The missing steps of real agents (padding agents are masked out as a whole).
    let missing = (b.step_mask.ones_like().unwrap() - &b.step_mask).unwrap();
    let padded = missing.broadcast_mul(&b.agent_mask.unsqueeze(2).unwrap()).unwrap().unsqueeze(3).unwrap();
    garbage.features = (&b.features + noise.broadcast_mul(&padded).unwrap()).unwrap();
    let dirty = m.predict(&garbage, None).unwrap();
    let real = |t: &Tensor| t.broadcast_mul(&b.agent_mask.unsqueeze(2).unwrap()).unwrap();
    let (ct, dt) = (clean.trajectories.flatten_from(2).unwrap(), dirty.trajectories.flatten_from(2).unwrap());
    for (x, y) in [(real(&ct), real(&dt)), (real(&clean.probabilities), real(&dirty.probabilities))] {
        let diff = (x - y).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(diff < 1e-5, "values in padded steps moved an output by {diff}");
    }
}

#[test]
fn no_polylines_at_all_is_fine() {
    let set = samples();
    for config in [tiny(&set), tiny_local(&set)] {
        let out = built(config).1.predict(&batch(&set, &[0], 0, 0), None).unwrap();
        let values: Vec<f32> = out.trajectories.flatten_all().unwrap().to_vec1().unwrap();
        assert!(values.iter().all(|v| v.is_finite()));
    }
}

/// The agent frame changes coordinates only: with every weight zero (vehicles drive on at their
/// current velocity, pedestrians stand) both frames predict the same trajectories, and the
/// stage-2 loss, made of distances to the ground truth, is the same in both.
#[test]
fn the_agent_frame_changes_coordinates_only() {
    let set = samples_of(9);
    let b = batch(&set, &[0, 1, 2], 64, 48);
    let run = |agent_frame: bool, axis: PedestrianAxis| {
        let mut cfg = tiny(&set);
        (cfg.architecture.agent_frame, cfg.architecture.pedestrian_axis) = (agent_frame, axis);
        let m = ParkDiffusion::new(cfg, VarBuilder::zeros(DType::F32, &Device::Cpu)).unwrap();
        let loss = m.proposal_loss(&b, &LossWeights::default()).unwrap().to_scalar::<f32>().unwrap();
        (m.predict(&b, None).unwrap().trajectories, loss)
    };
    let (ego, ego_loss) = run(false, PedestrianAxis::Heading);
    let largest = |t: &Tensor| t.abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
    let last = ego.narrow(3, 9, 1).unwrap();
    let moved = largest(&(&last - ego.narrow(3, 0, 1).unwrap()).unwrap());
    assert!(moved > 1.0, "some agent should move, not just {moved} m");
    for axis in [PedestrianAxis::Heading, PedestrianAxis::Motion] {
        let (own, own_loss) = run(true, axis);
        let diff = largest(&(&ego - &own).unwrap());
        assert!(diff < 1e-3, "the frames' predictions differ by {diff} m ({axis:?})");
        assert!(
            (ego_loss - own_loss).abs() < 1e-4 * ego_loss,
            "stage-2 loss {ego_loss} in the ego frame, {own_loss} in the agents' ({axis:?})"
        );
    }
}

#[test]
fn every_weight_receives_a_gradient() {
    let set = samples_of(9);
    for (context, view) in [
        (DenoiserContext::Own, MapView::Scene),
        (DenoiserContext::Shared, MapView::Scene),
        (DenoiserContext::Own, MapView::Local(4)),
    ] {
        let mut cfg = tiny(&set);
        (cfg.architecture.denoiser_context, cfg.architecture.map_view) = (context, view);
        let (varmap, m) = built(cfg);
        every_weight_learns(&set, &varmap, &m);
    }
}

/// Every weight of `m` gets a non-zero gradient from the two stages' losses together.
fn every_weight_learns(set: &SampleSet, varmap: &VarMap, m: &ParkDiffusion) {
    // Scenes with several agents, so that attention has more than one key to weigh.
    let crowded: Vec<usize> = (0..set.samples.len()).filter(|&i| set.samples[i].agents.len() >= 3).take(4).collect();
    assert_eq!(crowded.len(), 4, "too few crowded scenes to test");
    let b = batch(set, &crowded, 64, 48);
    let n = b.agent_mask.elem_count();
    let t: Vec<usize> = (0..n).map(|i| i % 100).collect();
    let noise = Tensor::randn(0f32, 1.0, (n, 20), &Device::Cpu).unwrap();
    let loss = (m.denoising_loss(&b, &t, &noise).unwrap() + m.proposal_loss(&b, &LossWeights::default()).unwrap()).unwrap();
    let grads = loss.backward().unwrap();
    let data = varmap.data().lock().unwrap();
    let mut missing = Vec::new();
    for (name, var) in data.iter() {
        let norm = grads.get(var.as_tensor()).map(|g| g.sqr().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap());
        if norm.is_none_or(|n| n == 0.0) {
            missing.push(name.clone());
        }
    }
    missing.sort();
    assert!(missing.is_empty(), "no gradient reaches: {missing:?}");
}

const SEED: u64 = 11;

/// Each weight's gradient, as backpropagation gives it, against the loss's change along it:
/// (L(θ + εĝ) − L(θ − εĝ)) / 2ε must be ‖g‖ for ĝ = g/‖g‖. Catches a backward pass that computes
/// a wrong gradient (candle's conv1d did for its kernel), which the test above cannot see.
#[test]
fn every_gradient_matches_the_change_of_the_loss_along_it() {
    let set = samples_of(9);
    let crowded: Vec<usize> = (0..set.samples.len()).filter(|&i| set.samples[i].agents.len() >= 3).take(3).collect();
    let b = batch(&set, &crowded, 64, 48);
    let n = b.agent_mask.elem_count();
    let t: Vec<usize> = (0..n).map(|i| (7 * i) % 100).collect();
    // Seeded weights and noise: the same test, kinks of the loss included, on every run.
    let values: Vec<f32> = (0..n * 20).map(|i| ((i * 7919) % 2000) as f32 / 1000.0 - 1.0).collect();
    let noise = Tensor::from_vec(values, (n, 20), &Device::Cpu).unwrap();
    for view in [MapView::Scene, MapView::Local(4)] {
        let mut cfg = tiny(&set);
        cfg.architecture.map_view = view;
        let (varmap, m) = built(cfg);
        let stages: [&dyn Fn() -> Tensor; 2] =
            [&|| m.denoising_loss(&b, &t, &noise).unwrap(), &|| m.proposal_loss(&b, &LossWeights::default()).unwrap()];
        let named: Vec<(String, Var)> = varmap.data().lock().unwrap().iter().map(|(k, v)| (k.clone(), v.clone())).collect();
        let (mut wrong, mut checked) = (Vec::new(), 0);
        for (stage, loss) in stages.iter().enumerate() {
            let grads = loss().backward().unwrap();
            for (name, var) in &named {
                let Some(g) = grads.get(var.as_tensor()) else { continue };
                let norm = g.sqr().unwrap().sum_all().unwrap().sqrt().unwrap().to_scalar::<f32>().unwrap() as f64;
                if norm < 1e-3 {
                    continue;
                }
                // A step along ĝ that moves the loss by about 0.1 %, and the weights by at most
                // 0.003: short enough for the loss to be nearly linear over it. Where f32 rounding
                // of the loss (≈ 1e-7·|L|), magnified by the division by the step, could pass
                // for 2 % of the gradient, the weight cannot be checked this way.
                let level = loss().to_scalar::<f32>().unwrap().abs().max(1e-3) as f64;
                let step = (1e-3 * level / norm).min(3e-3);
                let rounding = 20.0 * level * f32::EPSILON as f64 / (2.0 * step);
                if rounding > 0.02 * norm {
                    continue;
                }
                let original = var.as_tensor().copy().unwrap();
                let along = |sign: f64| {
                    var.set(&(&original + (g * (sign * step / norm)).unwrap()).unwrap()).unwrap();
                    loss().to_scalar::<f32>().unwrap() as f64
                };
                let change = (along(1.0) - along(-1.0)) / (2.0 * step);
                var.set(&original).unwrap();
                checked += 1;
                if (change - norm).abs() > 0.05 * norm + rounding {
                    wrong.push(format!("stage {}: {name} ({view:?}): ‖g‖ {norm:.4}, the loss changes by {change:.4}", stage + 1));
                }
            }
        }
        assert!(wrong.is_empty(), "gradients off:\n{}", wrong.join("\n"));
        assert!(2 * checked > named.len(), "only {checked} gradients could be checked ({view:?})");
    }
}

#[test]
fn save_then_load_keeps_every_weight_and_the_outputs() {
    let set = samples();
    let (varmap, m) = model(&set);
    let dir = std::env::temp_dir().join(format!("pd-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.safetensors");
    varmap.save(&path).unwrap();
    let vb = unsafe { VarBuilder::from_mmaped_safetensors(&[&path], DType::F32, &Device::Cpu).unwrap() };
    let loaded = ParkDiffusion::new(tiny(&set), vb).unwrap();
    let b = batch(&set, &[0, 1], 64, 48);
    let (x, y) = (m.predict(&b, None).unwrap(), loaded.predict(&b, None).unwrap());
    // Every weight comes back bit for bit.
    let saved = candle_core::safetensors::load(&path, &Device::Cpu).unwrap();
    let data = varmap.data().lock().unwrap();
    assert_eq!(saved.len(), data.len());
    for (name, var) in data.iter() {
        let bits =
            |t: &Tensor| t.flatten_all().unwrap().to_vec1::<f32>().unwrap().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&saved[name]), bits(var.as_tensor()), "weight {name}");
    }
    // The outputs agree to rounding only: a loaded model runs the GRU's inference pass, the trainable
    // one its tensor ops, whose float order differs by CPU.
    let diff = (x.trajectories - y.trajectories).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
    assert!(diff < 1e-5, "outputs differ by {diff}");
}

#[test]
fn a_short_overfit_lowers_the_loss() {
    let set = samples();
    let (varmap, m) = model(&set);
    let b = batch(&set, &[0, 1], 64, 48);
    let vars: Vec<Var> = varmap.all_vars();
    let mut opt = candle_nn::AdamW::new(vars, candle_nn::ParamsAdamW { lr: 3e-3, ..Default::default() }).unwrap();
    let first = m.proposal_loss(&b, &LossWeights::default()).unwrap().to_scalar::<f32>().unwrap();
    for _ in 0..40 {
        let loss = m.proposal_loss(&b, &LossWeights::default()).unwrap();
        opt.backward_step(&loss).unwrap();
    }
    let last = m.proposal_loss(&b, &LossWeights::default()).unwrap().to_scalar::<f32>().unwrap();
    assert!(last < 0.7 * first, "loss {first} -> {last}");
}

#[test]
fn heun_matches_the_closed_form_and_the_bound_holds() {
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu);
    let kin = Kinematics::new(8, 0.4, vb).unwrap();
    // A constant control well inside the bound (|u| = 1 m/s², where tanh barely bends it).
    let u = Tensor::new(&[[[[0.6f32, -0.8]; 10]]], &Device::Cpu).unwrap();
    let v0 = Tensor::new(&[[2.0f32, 1.0]], &Device::Cpu).unwrap();
    let positions = kin.point_mass(&u, &v0).unwrap();
    let p: Vec<Vec<f32>> = positions.reshape((10, 2)).unwrap().to_vec2().unwrap();
    // A trajectory within the bound comes back from the clamp as it went in.
    let clamped = clamp_acceleration(&positions, &v0, 0.4).unwrap();
    let moved = (clamped - &positions).unwrap().abs().unwrap().max_all().unwrap().to_scalar::<f32>().unwrap();
    assert!(moved < 1e-4, "the clamp moved a feasible trajectory by {moved} m");
    let bounded: Vec<f32> = bound(&u, MU * G).unwrap().flatten_all().unwrap().to_vec1().unwrap();
    let (ux, uy) = (bounded[0] as f64, bounded[1] as f64);
    for (k, row) in p.iter().enumerate() {
        let t = 0.4 * (k + 1) as f64;
        let (x, y) = (2.0 * t + 0.5 * ux * t * t, 1.0 * t + 0.5 * uy * t * t);
        assert!((row[0] as f64 - x).abs() < 1e-4 && (row[1] as f64 - y).abs() < 1e-4, "step {k}: {row:?} vs ({x}, {y})");
    }
    let huge = Tensor::new(&[[300.0f32, -400.0], [1e6, 1e6]], &Device::Cpu).unwrap();
    let b: Vec<Vec<f32>> = bound(&huge, MU * G).unwrap().to_vec2().unwrap();
    for r in b {
        assert!((r[0] as f64).hypot(r[1] as f64) <= MU * G + 1e-4);
    }
}

/// With its MLP silent (all weights zero) the pedestrians' ODE is p' = u: the control is the
/// velocity, so a constant one walks a straight line at that speed.
#[test]
fn the_pedestrian_ode_reads_its_control_as_a_velocity() {
    let kin = Kinematics::new(8, 0.4, VarBuilder::zeros(DType::F32, &Device::Cpu)).unwrap();
    let u = Tensor::new(&[[[[1.2f32, -0.5]; 10]]], &Device::Cpu).unwrap();
    let p: Vec<Vec<f32>> = kin.pedestrian(&u).unwrap().reshape((10, 2)).unwrap().to_vec2().unwrap();
    for (k, row) in p.iter().enumerate() {
        let t = 0.4 * (k + 1) as f32;
        assert!((row[0] - 1.2 * t).abs() < 1e-5 && (row[1] + 0.5 * t).abs() < 1e-5, "step {k}: {row:?}");
    }
}

#[test]
fn context_masking_hides_polylines_repeatably() {
    use parkdiffusion::model::predictor::ModelPredictor;
    use parkdiffusion::predict::Predictor;
    let set = samples();
    let (_, m) = model(&set);
    let sample = set.samples.iter().find(|s| s.soft.len() + s.hard.len() > 20).expect("a sample with polylines");
    let full = ModelPredictor::new(&m, "model").predict(&set, sample).unwrap();
    let hidden = ModelPredictor { hide: 1.0, ..ModelPredictor::new(&m, "model") };
    let (a, b) = (hidden.predict(&set, sample).unwrap(), hidden.predict(&set, sample).unwrap());
    assert_eq!(a, b, "the same polylines are hidden each time");
    assert_ne!(a, full, "hiding the map changes the prediction");
    let mut none = sample.clone();
    (none.soft, none.hard) = (Vec::new(), Vec::new());
    assert_eq!(ModelPredictor::new(&m, "model").predict(&set, &none).unwrap(), a, "all hidden is no map at all");
}

/// The largest acceleration of any real vehicle's mode (the first step against the current
/// velocity, then the second differences of positions), m/s².
fn max_vehicle_acceleration(b: &Batch, out: &Output, dt: f64) -> f64 {
    let (bs, a, k, t, _) = out.trajectories.dims5().unwrap();
    let y: Vec<f32> = out.trajectories.flatten_all().unwrap().to_vec1().unwrap();
    let last = b.features.narrow(2, b.features.dim(2).unwrap() - 1, 1).unwrap().squeeze(2).unwrap();
    let last: Vec<Vec<Vec<f32>>> = last.to_vec3().unwrap();
    let (types, real): (Vec<Vec<u32>>, Vec<Vec<f32>>) = (b.types.to_vec2().unwrap(), b.agent_mask.to_vec2().unwrap());
    let mut worst = 0f64;
    for (i, j) in (0..bs).flat_map(|i| (0..a).map(move |j| (i, j))) {
        if real[i][j] == 0.0 || AgentType::ALL[types[i][j] as usize].class() == Class::Pedestrian {
            continue;
        }
        let f = &last[i][j];
        let (p0, v0) = ([f[0] as f64, f[1] as f64], [(f[2].cos() * f[3]) as f64, (f[2].sin() * f[3]) as f64]);
        for m in 0..k {
            let at = |s: usize, c: usize| y[(((i * a + j) * k + m) * t + s) * 2 + c] as f64;
            // Position one step before now, as the current velocity implies it for the first step.
            let p = |s: isize, c: usize| if s < 0 { p0[c] } else { at(s as usize, c) };
            let first = [0, 1].map(|c| 2.0 * (at(0, c) - p0[c] - v0[c] * dt) / (dt * dt));
            worst = worst.max(first[0].hypot(first[1]));
            for s in 1..t as isize {
                let d = [0, 1].map(|c| (p(s, c) - 2.0 * p(s - 1, c) + p(s - 2, c)) / (dt * dt));
                worst = worst.max(d[0].hypot(d[1]));
            }
        }
    }
    worst
}

#[test]
fn every_vehicle_mode_respects_the_acceleration_bound() {
    let set = samples();
    let (_, m) = model(&set);
    let b = batch(&set, &[0, 1, 2, 3, 4, 5], 64, 48);
    let worst = max_vehicle_acceleration(&b, &m.predict(&b, None).unwrap(), set.config.dt);
    assert!(worst <= MU * G + 1e-3, "a vehicle mode accelerates at {worst} m/s²");
}

#[test]
fn the_shipped_model_loads_and_predicts() {
    use parkdiffusion::train::checkpoint::load_model;
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/parkdiffusion-sim");
    let (m, checkpoint) = load_model(&dir).unwrap();
    let c = checkpoint.model.architecture.components;
    assert!(c.map && c.types && c.kinematics);
    let set = samples();
    assert_eq!(set.config, checkpoint.model.sample, "the shipped model reads the default samples");
    let b = batch(&set, &[0, 1, 2, 3], 64, 48);
    let out = m.predict(&b, None).unwrap();
    assert_eq!(out.trajectories.dim(2).unwrap(), 6, "K = 6 modes");
    let values: Vec<f32> = out.trajectories.flatten_all().unwrap().to_vec1().unwrap();
    assert!(values.iter().all(|v| v.is_finite()));
    let sums: Vec<Vec<f32>> = out.probabilities.sum(2).unwrap().to_vec2().unwrap();
    assert!(sums.iter().flatten().all(|s| (s - 1.0).abs() < 1e-5));
    let worst = max_vehicle_acceleration(&b, &out, set.config.dt);
    assert!(worst <= MU * G + 1e-3, "a vehicle mode accelerates at {worst} m/s²");
}
