//! Baselines and metrics end to end on hand-made recordings whose answers are known.

use parkdiffusion::baselines::{ConstantVelocity, Ekf};
use parkdiffusion::eval::{Group, evaluate};
use parkdiffusion::sample::{SampleConfig, Split, SplitName, build_set};
use parkdiffusion::scene::{AgentType, Map, Recording, State, Track};

const FPS: f64 = 25.0;

fn track(agent_type: AgentType, frames: usize, at: impl Fn(f64) -> (f64, f64, f64, f64)) -> Track {
    let states = (0..frames)
        .map(|f| {
            let (x, y, heading, speed) = at(f as f64 / FPS);
            State { x, y, heading, speed, accel: [0.0, 0.0] }
        })
        .collect();
    Track { agent_type, size: [4.5, 1.9], first_frame: 0, states }
}

fn recording(tracks: Vec<Track>) -> Recording {
    Recording {
        name: "HAND_0001".into(),
        start_time: "2020-01-01 00:00:00".into(),
        frame_times: (0..tracks[0].states.len()).map(|f| f as f64 / FPS).collect(),
        tracks,
        obstacles: Vec::new(),
        map: Map::default(),
    }
}

fn summary(rec: Recording, predictor: &dyn parkdiffusion::predict::Predictor) -> parkdiffusion::eval::metrics::Summary {
    let set = build_set(&[rec], &SampleConfig::default(), Split { train: vec![], val: vec!["HAND_0001".into()], test: vec![] })
        .unwrap()
        .0;
    let e = evaluate(&set, predictor, SplitName::Val, None).unwrap();
    e.groups[&Group::All].summary().unwrap()
}

#[test]
fn straight_motion_is_predicted_exactly() {
    let car = track(AgentType::Car, 500, |t| (2.0 * t, 0.0, 0.0, 2.0));
    // A pedestrian walking across, and a car reversing (negative speed, heading east).
    let walker = track(AgentType::Pedestrian, 500, |t| (5.0, -8.0 + 1.2 * t, std::f64::consts::FRAC_PI_2, 1.2));
    let reverser = track(AgentType::Car, 500, |t| (30.0 - 1.0 * t, 4.0, 0.0, -1.0));
    for p in [&ConstantVelocity as &dyn parkdiffusion::predict::Predictor, &Ekf] {
        let s = summary(recording(vec![car.clone(), walker.clone(), reverser.clone()]), p);
        assert!(s.min_ade < 1e-3 && s.min_fde < 1e-3 && s.miss_rate == 0.0, "{}: {s:?}", p.name());
        assert!(s.agents > 100);
    }
}

#[test]
fn the_error_along_the_horizon_averages_to_min_ade_and_ends_at_min_fde() {
    let (r, v) = (8.0, 2.5);
    let circle = track(AgentType::Car, 500, |t| (r * (v / r * t).sin(), r * (1.0 - (v / r * t).cos()), v / r * t, v));
    let rec = recording(vec![circle]);
    let set = build_set(&[rec], &SampleConfig::default(), Split { train: vec![], val: vec!["HAND_0001".into()], test: vec![] })
        .unwrap()
        .0;
    let e = evaluate(&set, &ConstantVelocity, SplitName::Val, None).unwrap();
    let (s, h) = (e.groups[&Group::All].summary().unwrap(), e.horizon[&Group::All].summary().unwrap());
    assert_eq!((h.agents, h.error.len()), (s.agents, set.config.future));
    let mean = h.error.iter().sum::<f64>() / h.error.len() as f64;
    assert!((mean - s.min_ade).abs() < 1e-9 && (h.error[h.error.len() - 1] - s.min_fde).abs() < 1e-9, "{h:?} {s:?}");
    // Leaving the circle, constant velocity errs more at every step.
    assert!(h.error.windows(2).all(|w| w[1] > w[0]), "{h:?}");
}

#[test]
fn the_filter_follows_a_turn_that_constant_velocity_misses() {
    // A car on a circle of radius 8 m at 2.5 m/s.
    let (r, v) = (8.0, 2.5);
    let circle = track(AgentType::Car, 500, |t| {
        let th = v / r * t;
        (r * th.sin(), r * (1.0 - th.cos()), th, v)
    });
    let cv = summary(recording(vec![circle.clone()]), &ConstantVelocity);
    let ekf = summary(recording(vec![circle]), &Ekf);
    assert!(cv.min_fde > 2.0, "constant velocity should leave the circle: {cv:?}");
    assert!(ekf.min_fde < 0.2 * cv.min_fde, "the CTRV filter should follow it: {ekf:?} vs {cv:?}");
}

#[test]
fn the_once_protocol_scores_each_agent_once_per_window_start() {
    use parkdiffusion::eval::{Protocol, Scope, evaluate_some};
    use parkdiffusion::sample::Centre;
    use std::collections::HashSet;
    // Two cars and a walker near each other, every agent a centre: each sample holds all three.
    let a = track(AgentType::Car, 400, |t| (2.0 * t, 0.0, 0.0, 2.0));
    let b = track(AgentType::Car, 400, |t| (2.0 * t, 3.0, 0.0, 2.0));
    let walker = track(AgentType::Pedestrian, 400, |t| (5.0, -8.0 + 1.2 * t, std::f64::consts::FRAC_PI_2, 1.2));
    let cfg = SampleConfig { centre: Centre::Agents, ..SampleConfig::default() };
    let split = Split { train: vec![], val: vec!["HAND_0001".into()], test: vec![] };
    let set = build_set(&[recording(vec![a, b, walker])], &cfg, split).unwrap().0;
    let windows: HashSet<(u32, u32, u32)> = set
        .samples
        .iter()
        .flat_map(|s| s.agents.iter().filter(|a| a.scored()).map(move |a| (s.recording, s.frame, a.track)))
        .collect();
    let count = |protocol| {
        let scope = Scope { split: SplitName::Val, limit: None, protocol };
        let e = evaluate_some(&set, &ConstantVelocity, scope, None, &Default::default()).unwrap();
        (e.groups[&Group::All].summary().unwrap().agents, e.repeated)
    };
    let (every, _) = count(Protocol::Samples);
    let (once, repeated) = count(Protocol::Once);
    assert_eq!(once, windows.len());
    assert_eq!(once + repeated, every);
    assert!(every > once, "agents appear in several samples of a window start");
}

/// Constant velocity with every point pushed 0.3 m sideways, one way and the other in turn: a
/// zig-zag no car can drive (0.6 m back and forth every 0.4 s is about 7.5 m/s² and more).
struct ZigZag;

impl parkdiffusion::predict::Predictor for ZigZag {
    fn name(&self) -> String {
        "zig-zag".into()
    }

    fn predict(
        &self,
        set: &parkdiffusion::sample::SampleSet,
        sample: &parkdiffusion::sample::Sample,
    ) -> parkdiffusion::Result<Vec<parkdiffusion::predict::AgentPrediction>> {
        let mut out = ConstantVelocity.predict(set, sample)?;
        for p in out.iter_mut().flat_map(|a| &mut a.modes).flat_map(|m| m.iter_mut().enumerate()) {
            p.1[1] += if p.0 % 2 == 0 { 0.3 } else { -0.3 };
        }
        Ok(out)
    }
}

#[test]
fn held_to_mu_g_leaves_drivable_paths_and_pedestrians_alone_and_irons_out_a_zig_zag() {
    use parkdiffusion::eval::feasibility::beyond_limits;
    use parkdiffusion::eval::held::Held;
    use parkdiffusion::predict::Predictor;
    let car = track(AgentType::Car, 400, |t| (2.0 * t, 0.0, 0.0, 2.0));
    let walker = track(AgentType::Pedestrian, 400, |t| (5.0, -8.0 + 1.2 * t, std::f64::consts::FRAC_PI_2, 1.2));
    let split = Split { train: vec![], val: vec!["HAND_0001".into()], test: vec![] };
    let set = build_set(&[recording(vec![car, walker])], &SampleConfig::default(), split).unwrap().0;
    let dt = set.config.dt;
    let (mut cars, mut walkers) = (0, 0);
    for sample in &set.samples {
        let (plain, held) =
            (ConstantVelocity.predict(&set, sample).unwrap(), Held { inner: &ConstantVelocity }.predict(&set, sample).unwrap());
        let (zig, ironed) = (ZigZag.predict(&set, sample).unwrap(), Held { inner: &ZigZag }.predict(&set, sample).unwrap());
        for (j, agent) in sample.agents.iter().enumerate() {
            let now = agent.history.last().unwrap();
            let (from, v0) = ([now[0] as f64, now[1] as f64], [(now[2].cos() * now[3]) as f64, (now[2].sin() * now[3]) as f64]);
            let gap = |a: &[[f32; 2]], b: &[[f32; 2]]| {
                a.iter().zip(b).map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1])).fold(0f32, f32::max)
            };
            // Uniform motion is a point mass's path already.
            assert!(gap(&plain[j].modes[0], &held[j].modes[0]) < 1e-4);
            if agent.agent_type == AgentType::Pedestrian {
                walkers += 1;
                assert_eq!(zig[j], ironed[j], "pedestrians are not point masses");
            } else {
                cars += 1;
                assert!(beyond_limits(&zig[j].modes[0], from, v0, dt), "the zig-zag is beyond μg");
                assert!(!beyond_limits(&ironed[j].modes[0], from, v0, dt), "held, it is not");
                assert_eq!(ironed[j].probabilities, zig[j].probabilities);
            }
        }
    }
    assert!(cars > 10 && walkers > 10, "{cars} cars, {walkers} walkers");
}
