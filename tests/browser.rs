//! The demo page in a real browser: headless Chromium loads the page from the running server,
//! runs the page's self-test (click an agent, press "next") and the DOM must show a drawn scene
//! with predictions, the selected agent's modes and the changed scene, and Live mode must draw
//! streamed predictions; and the same for an inD
//! dataset with its Lanelet2 map, served beside a DLP one by its own model. Screenshots are kept
//! in target/browser/. Needs Debian's `chromium`; `.ci/run` installs it and sets
//! PARKDIFFUSION_E2E=1, which turns a missing browser into a failure.

mod common;

use common::{Server, model, root, small_data};
use std::process::Command;

fn chromium() -> Option<&'static str> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"].into_iter().find(|p| std::path::Path::new(p).exists())
}

fn run_chromium(browser: &str, profile: &std::path::Path, extra: &[&str], url: &str) -> String {
    let _ = std::fs::remove_dir_all(profile);
    let out = Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--window-size=1280,800",
            "--virtual-time-budget=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(extra)
        .arg(url)
        .output()
        .expect("chromium runs");
    String::from_utf8_lossy(&out.stdout).to_string()
}

fn attribute(dom: &str, name: &str) -> Option<String> {
    let body = &dom[dom.find("<body")?..];
    let body = &body[..body.find('>')?];
    let at = body.find(&format!("{name}=\""))? + name.len() + 2;
    Some(body[at..at + body[at..].find('"')?].to_string())
}

fn browser() -> Option<&'static str> {
    let found = chromium();
    if found.is_none() {
        assert!(std::env::var_os("PARKDIFFUSION_E2E").is_none(), "PARKDIFFUSION_E2E is set but chromium is not installed");
        eprintln!("skipped: no chromium (install Debian's chromium; .ci/run does)");
    }
    found
}

/// Loads `page` (with `#selftest`), checks the self-test's DOM, keeps a screenshot as `shot`;
/// returns the DOM.
fn check_page(browser: &str, dir: &std::path::Path, page: &str, shot: &str) -> String {
    let dom = run_chromium(browser, &dir.join("profile"), &["--dump-dom"], page);
    let get = |n: &str| attribute(&dom, n).unwrap_or_else(|| panic!("the page has no {n}:\n{}", &dom[..dom.len().min(2000)]));
    assert_eq!(get("data-status"), "drawn");
    assert!(get("data-agents-drawn").parse::<usize>().unwrap() >= 1);
    assert!(get("data-predictions-drawn").parse::<usize>().unwrap() >= 1, "no prediction was drawn");
    assert!(get("data-polylines-drawn").parse::<usize>().unwrap() >= 1, "no map was drawn");
    assert_eq!(get("data-selftest"), "select:true next:true");
    assert!(dom.contains("mode-table"), "selecting an agent lists its modes");
    let first_draw: f64 = get("data-first-draw-ms").parse().unwrap();
    println!("{page}: first draw with predictions after {first_draw} ms (browser clock)");

    let shots = root().join("target/browser");
    std::fs::create_dir_all(&shots).unwrap();
    let shot = shots.join(shot);
    let _ = std::fs::remove_file(&shot);
    run_chromium(browser, &dir.join("profile"), &[&format!("--screenshot={}", shot.display())], page);
    let png = std::fs::read(&shot).expect("a screenshot was written");
    assert!(png.starts_with(b"\x89PNG") && png.len() > 20_000, "the screenshot is empty ({} bytes)", png.len());
    println!("screenshot: {}", shot.display());
    dom
}

#[test]
fn the_demo_draws_scenes_and_predictions_in_a_browser() {
    let Some(browser) = browser() else { return };
    let dir = std::env::temp_dir().join(format!("pd-browser-{}", std::process::id()));
    let data = small_data(&dir);
    let server = Server::start(&["--model", &model(), "--data", data.to_str().unwrap(), "--split", "all"]);
    check_page(browser, &dir, &format!("{}/#selftest", server.url), "demo.png");
    // Live mode: the recording played through the stream socket, predictions drawn per frame.
    let dom = run_chromium(
        browser,
        &dir.join("profile"),
        &["--dump-dom", "--virtual-time-budget=120000"],
        &format!("{}/#livetest", server.url),
    );
    assert_eq!(
        attribute(&dom, "data-livetest").as_deref(),
        Some("frames:true predictions:true"),
        "{}",
        &dom[..dom.len().min(1500)]
    );
    let latency: f64 = attribute(&dom, "data-live-latency-ms").unwrap().parse().unwrap();
    println!("live: last frame answered {latency} ms after it was sent");
    let _ = std::fs::remove_dir_all(dir);
}

fn run(args: &[&str]) {
    let out = Command::new(common::bin()).args(args).output().unwrap();
    assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn the_demo_draws_an_ind_scene_beside_a_dlp_set() {
    let Some(browser) = browser() else { return };
    let dir = std::env::temp_dir().join(format!("pd-browser-ind-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let dlp = small_data(&dir);
    let ind = common::ind::ind_dataset(&dir.join("inD"));
    // A tiny model of the inD set, then both sets served, each by its model.
    let (cache, tiny) = (dir.join("ind.bin"), dir.join("ind-tiny"));
    let train_cfg = dir.join("train.json");
    std::fs::write(&train_cfg, r#"{"model": {"dim": 16, "heads": 2, "hidden": 32, "modes": 3}, "denoiser_epochs": 1, "initializer_epochs": 1, "samples_per_epoch": 32, "val_samples": 16}"#).unwrap();
    run(&["samples", "--format", "ind", "--data", ind.to_str().unwrap(), "--out", cache.to_str().unwrap()]);
    run(&[
        "train",
        "--samples",
        cache.to_str().unwrap(),
        "--out",
        tiny.to_str().unwrap(),
        "--config",
        train_cfg.to_str().unwrap(),
    ]);
    let served = serde_json::json!({
        "models": [{"name": "parkdiffusion-sim", "dir": model()}, {"name": "ind-tiny", "dir": tiny}],
        "datasets": [
            {"name": "dlp-small", "model": "parkdiffusion-sim", "source": {"data": dlp}},
            {"name": "ind", "model": "ind-tiny", "source": {"format": "ind", "data": ind, "locations": [1]}}
        ]
    });
    let file = dir.join("datasets.json");
    std::fs::write(&file, served.to_string()).unwrap();
    let server = Server::start(&["--datasets", file.to_str().unwrap(), "--split", "all"]);
    let datasets = server.get("/api/v1/datasets").unwrap();
    assert!(datasets.contains("\"model\":\"ind-tiny\"") && datasets.contains("\"format\":\"ind\""), "{datasets}");
    let dom = check_page(browser, &dir, &format!("{}/?dataset=ind#selftest", server.url), "demo-ind.png");
    assert_eq!(attribute(&dom, "data-dataset").as_deref(), Some("ind"));
    let _ = std::fs::remove_dir_all(dir);
}
