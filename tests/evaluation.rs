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
