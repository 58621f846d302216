//! Property-based tests of the running server from its own OpenAPI document, with schemathesis
//! (PyPI): every operation but the WebSocket stream, generated valid and invalid requests, every
//! check but "a schema-valid request is accepted" — the limits that depend on the served model
//! (its K, its diffusion steps, the agent types it knows, the history it reads) cannot be stated in
//! a static schema, and are answered 422. `.ci/run` installs schemathesis and sets
//! PARKDIFFUSION_E2E=1, which turns a missing one into a failure.

use crate::common::{Server, model, small_data};
use std::process::Command;

#[test]
fn the_server_keeps_what_its_schema_says() {
    if !Command::new("schemathesis").arg("--version").output().is_ok_and(|o| o.status.success()) {
        assert!(std::env::var_os("PARKDIFFUSION_E2E").is_none(), "PARKDIFFUSION_E2E is set but schemathesis is missing");
        eprintln!("skipped: schemathesis is not installed (pip install schemathesis; .ci/run does)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("pd-schema-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let data = small_data(&dir);
    let server = Server::start(&["--model", &model(), "--data", data.to_str().unwrap(), "--split", "all"]);
    let out = Command::new("schemathesis")
        .arg("run")
        .arg(format!("{}/api/v1/openapi.json", server.url))
        .args(["--url", &server.url, "--max-examples", "40", "--checks", "all"])
        .args(["--exclude-checks", "positive_data_acceptance", "--exclude-path", "/api/v1/stream"])
        .args(["--generation-deterministic", "--no-color"])
        .current_dir(&dir)
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    let cases = text.lines().find(|l| l.contains(" generated")).unwrap_or("no summary").trim().to_string();
    println!("schemathesis: {cases}");
    assert!(out.status.success(), "{text}");
    let _ = std::fs::remove_dir_all(dir);
}
