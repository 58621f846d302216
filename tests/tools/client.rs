//! A client generated from the committed openapi/openapi.json by openapi-python-client (a
//! mainstream generator from PyPI) drives the running server: tests/client/check.py. `.ci/run`
//! installs the generator and sets PARKDIFFUSION_E2E=1, which turns a missing one into a failure.

use crate::common::{Server, model, root, small_data};
use std::process::Command;

#[test]
fn a_generated_python_client_works_against_the_server() {
    let generator = Command::new("openapi-python-client").arg("--version").output();
    if !generator.as_ref().is_ok_and(|o| o.status.success()) {
        assert!(std::env::var_os("PARKDIFFUSION_E2E").is_none(), "PARKDIFFUSION_E2E is set but openapi-python-client is missing");
        eprintln!("skipped: openapi-python-client is not installed (pip install openapi-python-client; .ci/run does)");
        return;
    }
    let dir = std::env::temp_dir().join(format!("pd-client-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("client");
    let generated = Command::new("openapi-python-client")
        .args(["generate", "--overwrite", "--path"])
        .arg(root().join("openapi/openapi.json"))
        .arg("--output-path")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        generated.status.success(),
        "{}{}",
        String::from_utf8_lossy(&generated.stdout),
        String::from_utf8_lossy(&generated.stderr)
    );
    let data = small_data(&dir);
    let server = Server::start(&["--model", &model(), "--data", data.to_str().unwrap(), "--split", "all"]);
    let check = Command::new("python3")
        .arg(root().join("tests/client/check.py"))
        .arg(&server.url)
        .env("PYTHONPATH", &out)
        .output()
        .unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&check.stdout), String::from_utf8_lossy(&check.stderr));
    assert!(check.status.success(), "{text}");
    assert!(text.contains("all checks passed"), "{text}");
    let _ = std::fs::remove_dir_all(dir);
}
