//! The sample builder (paper Sec. III-B): no input feature sees the future, the cache reads back
//! exactly, broken caches are refused, padding masks are right, the split is by recording.

use parkdiffusion::sample::{Padded, SampleConfig, SampleSet, Split, SplitName, build_set, read_cache, write_cache};
use parkdiffusion::scene::{Constraint, Recording};
use parkdiffusion::sim::{SimConfig, simulate_recording};

fn recordings(n: usize) -> Vec<Recording> {
    let cfg = SimConfig { recordings: n, minutes: 1.0, warmup_s: 90.0, ..SimConfig::default() };
    (0..n).map(|i| simulate_recording(&cfg, i).0).collect()
}

fn build(recs: &[Recording]) -> SampleSet {
    let names: Vec<String> = recs.iter().map(|r| r.name.clone()).collect();
    build_set(recs, &SampleConfig::default(), Split::by_tenths(&names)).unwrap().0
}

#[test]
fn no_input_feature_sees_the_future() {
    let recs = recordings(1);
    let set = build(&recs);
    let probe = &set.samples[set.samples.len() / 2];
    let t0 = probe.frame as usize;
    // Shake every state after the current frame; the inputs at t0 must not change.
    let mut shaken = recs.clone();
    for track in &mut shaken[0].tracks {
        for (k, s) in track.states.iter_mut().enumerate() {
            if track.first_frame + k > t0 {
                s.x += 0.7;
                s.y -= 0.4;
                s.heading += 0.3;
                s.speed *= 1.5;
                s.accel = [3.0, -2.0];
            }
        }
    }
    let again = build(&shaken);
    let same = again
        .samples
        .iter()
        .find(|s| s.frame == probe.frame && s.agents[0].track == probe.agents[0].track)
        .expect("the same ego window");
    assert_eq!(same.ego, probe.ego);
    assert_eq!(same.agents.len(), probe.agents.len());
    let mut futures_differ = false;
    for (a, b) in same.agents.iter().zip(&probe.agents) {
        assert_eq!((a.track, &a.history, &a.history_valid), (b.track, &b.history, &b.history_valid));
        futures_differ |= a.future != b.future;
    }
    assert!(futures_differ, "the shaken future must show in the targets");
    assert_eq!((same.soft.clone(), same.hard.clone()), (probe.soft.clone(), probe.hard.clone()));
}

#[test]
fn samples_follow_the_paper() {
    let set = build(&recordings(2));
    let cfg = &set.config;
    assert!(!set.samples.is_empty());
    for s in &set.samples {
        let ego = &s.agents[0];
        assert!(ego.agent_type.class() == parkdiffusion::scene::Class::Vehicle);
        assert!(ego.history_valid.iter().all(|v| *v) && ego.scored(), "the ego has a full history and future");
        // The ego is at the origin heading along x; its relative features are zero.
        let now = ego.history[cfg.history - 1];
        assert!(now[0].abs() < 1e-4 && now[1].abs() < 1e-4 && now[2].abs() < 1e-4);
        assert!(ego.history.iter().all(|row| row[6..].iter().all(|v| v.abs() < 1e-4)));
        for a in &s.agents {
            assert_eq!((a.history.len(), a.future.len()), (cfg.history, cfg.future));
            assert!(a.history_valid[cfg.history - 1], "every agent is present at the current time");
            let [x, y] = [a.history[cfg.history - 1][0], a.history[cfg.history - 1][1]];
            assert!(x.hypot(y) <= cfg.radius as f32 + 1e-3);
        }
        assert!(s.soft.len() <= cfg.max_soft && s.hard.len() <= cfg.max_hard);
        for line in set.polylines(s, Constraint::Hard).iter().chain(&set.polylines(s, Constraint::Soft)) {
            assert_eq!(line.len(), cfg.polyline_points);
        }
    }
    // Reversing shows as negative speed in the features.
    assert!(set.samples.iter().flat_map(|s| &s.agents).any(|a| a.history.iter().any(|r| r[3] < -0.2)));
    // The split is by recording: the last recording is validation, the other training.
    assert_eq!(set.split.val, vec!["DJI_0002".to_string()]);
    assert!(set.of_split(SplitName::Val).all(|s| set.recordings[s.recording as usize].name == "DJI_0002"));
    assert_eq!(set.of_split(SplitName::Train).count() + set.of_split(SplitName::Val).count(), set.samples.len());
}

#[test]
fn the_cache_reads_back_exactly_and_refuses_damage() {
    let set = build(&recordings(1));
    let dir = std::env::temp_dir().join(format!("pd-cache-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("samples.bin");
    let hash = write_cache(&path, &set).unwrap();
    let (back, back_hash) = read_cache(&path).unwrap();
    assert_eq!((back, back_hash), (set, hash));

    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 10]).unwrap();
    let e = read_cache(&path).unwrap_err().to_string();
    assert!(e.contains("samples.bin") && e.contains("truncated"), "{e}");
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 2] ^= 0xff;
    std::fs::write(&path, &flipped).unwrap();
    let e = read_cache(&path).unwrap_err().to_string();
    assert!(e.contains("hash does not match"), "{e}");
    std::fs::write(&path, b"not a cache").unwrap();
    assert!(read_cache(&path).unwrap_err().to_string().contains("not a sample cache"));
}

#[test]
fn padding_is_masked() {
    let set = build(&recordings(1));
    let s = &set.samples[0];
    let p = Padded::new(&set, s, 64, 80, 60);
    let n = s.agents.len();
    assert!(p.agent_mask[..n].iter().all(|v| *v) && p.agent_mask[n..].iter().all(|v| !*v));
    assert!(p.features[n * set.config.history * 12..].iter().all(|v| *v == 0.0));
    assert_eq!(p.soft_mask.iter().filter(|v| **v).count(), s.soft.len());
    assert_eq!(p.hard_mask.iter().filter(|v| **v).count(), s.hard.len().min(60));
    assert_eq!(&p.features[..12], &s.agents[0].history[0]);
}
