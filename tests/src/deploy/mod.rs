//! Helpers of the deployment tests (`tests/tests/deploy_*.rs`, issue 5).
//!
//! # Layout
//! - [`binary`]: the real binaries of the system, built once per test binary.
//! - [`deploy_dir`], [`gen_certs`]: the `deploy/` directory and its certificate script.
//! - [`netns`]: network namespaces as hosts joined by veth links ([`netns::Lab`]).

pub mod netns;

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// `deploy/` of the workspace.
pub fn deploy_dir() -> PathBuf {
    workspace().join("deploy")
}

/// The path of one of the system's binaries (`agent`, `coordinator`, `swarm`, `web`): the
/// harness's [`crate::bin`], one workspace-wide build shared with every other test.
pub fn binary(name: &str) -> PathBuf {
    crate::bin(name)
}

/// A fresh directory under the system's temp dir, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> Self {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let dir = std::env::temp_dir().join(format!(
            "swarm-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        Self(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Runs `deploy/gen-certs.sh` into `out` and returns its output; panics when it fails.
pub fn gen_certs(out: &Path) -> String {
    let output = Command::new("bash")
        .arg(deploy_dir().join("gen-certs.sh"))
        .arg(out)
        .output()
        .expect("bash runs gen-certs.sh");
    let text =
        format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr));
    assert!(output.status.success(), "gen-certs.sh failed:\n{text}");
    text
}
