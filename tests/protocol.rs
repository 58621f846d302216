//! The standard pedestrian protocol on tables written here, in the usual fold layout
//! (`fold/{train,val,test}/*.txt`): which agents count, and figures checked by hand.

use parkdiffusion::baselines::ConstantVelocity;
use parkdiffusion::data::{Format, Source, load_samples};
use parkdiffusion::eval::{Evaluation, Group, Protocol, Scope, evaluate_some};
use parkdiffusion::sample::{SampleConfig, SplitName};
use std::fmt::Write;
use std::path::Path;

/// Rows `frame agent x y`, ten frame ids per 0.4 s step, as the ETH/UCY files have them.
fn table(rows: &[(u32, u32, f64, f64)]) -> String {
    let mut out = String::new();
    for (step, agent, x, y) in rows {
        writeln!(out, "{}\t{agent}\t{x:.3}\t{y:.3}", step * 10).unwrap();
    }
    out
}

/// The test table:
/// - agent 1: steps 0–19, straight along x at 0.5 m per step (one full window, t = 7);
/// - agent 2: steps 0–20 north at 0.4 m per step, turning east after step 12 (windows t = 7, 8);
/// - agent 3: steps 10–30 straight (windows t = 17, 18);
/// - agent 4: steps 4–19, seen over only part of the history of its one complete future (t = 7).
fn write_fold(dir: &Path) {
    let mut test = Vec::new();
    for s in 0..=19 {
        test.push((s, 1, 0.5 * s as f64, 0.0));
    }
    for s in 0..=20u32 {
        let (x, y) = if s <= 12 { (10.0, 5.0 + 0.4 * s as f64) } else { (10.0 + 0.4 * (s - 12) as f64, 9.8) };
        test.push((s, 2, x, y));
    }
    for s in 10..=30 {
        test.push((s, 3, 40.0 + 0.3 * s as f64, 40.0));
    }
    for s in 4..=19 {
        test.push((s, 4, 2.0 + 0.2 * s as f64, 2.0));
    }
    test.sort_by_key(|r| (r.0, r.1));
    let straight: Vec<_> = (0..=25).map(|s| (s, 1, 0.5 * s as f64, 1.0)).collect();
    for (folder, rows) in [("train", &straight), ("val", &straight), ("test", &test)] {
        std::fs::create_dir_all(dir.join(folder)).unwrap();
        std::fs::write(dir.join(folder).join(format!("{folder}_scene.txt")), table(rows)).unwrap();
    }
}

fn score(dir: &Path, protocol: Protocol) -> Evaluation {
    let source = Source { data: Some(dir.to_path_buf()), format: Format::Table, ..Source::default() };
    let (set, _) = load_samples(&source, &SampleConfig::pedestrian_benchmark(), SplitName::All).unwrap();
    assert_eq!(set.split.test, ["test/test_scene"], "the folders are the split");
    assert_eq!(
        (set.split.train.as_slice(), set.split.val.as_slice()),
        (&["train/train_scene".to_string()][..], &["val/val_scene".to_string()][..])
    );
    let scope = Scope { split: SplitName::Test, limit: None, protocol };
    evaluate_some(&set, &ConstantVelocity, scope, None, &Default::default()).unwrap()
}

#[test]
fn the_standard_protocol_scores_whole_windows_once_with_hand_checked_figures() {
    let dir = std::env::temp_dir().join(format!("pd-protocol-{}", std::process::id()));
    write_fold(&dir);
    let standard = score(&dir, Protocol::Standard);
    let all = standard.groups[&Group::All].summary().unwrap();
    // Agents 1 (once), 2 (twice) and 3 (twice); never agent 4, whose history is incomplete.
    assert_eq!(all.agents, 5);
    // Constant velocity is exact on the straight walks; agent 2 turns 5 and 4 steps into its
    // futures. Its errors grow by 0.4·√2 m per step after the turn: window 7 has FDE 7·0.4√2 and
    // ADE 28·0.4√2 / 12, window 8 FDE 8·0.4√2 and ADE 36·0.4√2 / 12.
    let e = 0.4 * 2f64.sqrt();
    let close = |a: f64, b: f64| (a - b).abs() < 1e-3;
    assert!(close(all.min_fde, (7.0 + 8.0) * e / 5.0), "minFDE {}", all.min_fde);
    assert!(close(all.min_ade_independent, (28.0 + 36.0) / 12.0 * e / 5.0), "minADE {}", all.min_ade_independent);
    assert!(close(all.miss_rate, 40.0));
    // The once-per-window protocol also scores agent 4 (its future is whole).
    let once = score(&dir, Protocol::Once);
    assert_eq!(once.groups[&Group::All].summary().unwrap().agents, 6);
    std::fs::remove_dir_all(dir).unwrap();
}
