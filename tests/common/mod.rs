//! A real server process for the end-to-end tests: the built binary, on a free port, with the
//! shipped model and a small simulated DLP directory; killed when dropped. [`ind`] writes small
//! inD files.
// Each test binary that includes `common` uses only some of it.
#![allow(dead_code)]

pub mod ind;
pub mod served;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub struct Server {
    child: Child,
    pub url: String,
}

pub fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_parkdiffusion")
}

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A small simulated DLP directory under `dir`.
pub fn small_data(dir: &Path) -> PathBuf {
    let data = dir.join("dlp");
    let d = data.to_str().unwrap();
    let out = Command::new(bin())
        .args(["simulate", "--out", d, "--recordings", "2", "--minutes", "0.5", "--seed", "5"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    data
}

impl Server {
    /// Starts `serve` with `args` and waits until it is ready.
    pub fn start(args: &[&str]) -> Server {
        let mut child = Command::new(bin())
            .args(["serve", "--addr", "127.0.0.1:0"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("the server starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        let url =
            line.split_whitespace().find(|w| w.starts_with("http://")).expect("the server says where it listens").to_string();
        let server = Server { child, url: url.trim_end_matches('/').to_string() };
        let started = Instant::now();
        while !server.get("/api/v1/ready").is_some_and(|b| b.contains("\"ready\":true")) {
            assert!(started.elapsed() < Duration::from_secs(120), "the server did not become ready");
            std::thread::sleep(Duration::from_millis(200));
        }
        server
    }

    /// A GET with a tiny HTTP/1.1 client (no extra dependency); the body, or None on failure.
    pub fn get(&self, path: &str) -> Option<String> {
        use std::io::{Read, Write};
        let addr = self.url.trim_start_matches("http://");
        let mut s = std::net::TcpStream::connect(addr).ok()?;
        write!(s, "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n").ok()?;
        let mut text = String::new();
        s.read_to_string(&mut text).ok()?;
        text.split_once("\r\n\r\n").map(|(_, b)| b.to_string())
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The smallest training that exercises every part: for tests that need a trained model.
pub fn tiny_training() -> parkdiffusion::train::TrainConfig {
    let model = parkdiffusion::model::Architecture { dim: 16, heads: 2, hidden: 32, modes: 3, ..Default::default() };
    parkdiffusion::train::TrainConfig {
        model,
        batch_size: 8,
        denoiser_epochs: 1,
        initializer_epochs: 1,
        samples_per_epoch: Some(48),
        val_samples: 20,
        ..Default::default()
    }
}

/// The model the end-to-end tests serve: the shipped one.
pub fn model() -> String {
    root().join("models/parkdiffusion-sim").display().to_string()
}
