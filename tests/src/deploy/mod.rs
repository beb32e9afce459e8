//! Helpers of the deployment tests (`tests/tests/deploy_*.rs`, issue 5).
//!
//! # Layout
//! - [`binary`]: the real binaries of the system, built once per test binary.
//! - [`deploy_dir`], [`gen_certs`]: the `deploy/` directory and its certificate script.
//! - [`netns`]: network namespaces as hosts joined by veth links ([`netns::Lab`]).
//! - [`faults`]: faults of a lab: netem impairments, cut and healed links, signals, restarts.
//! - [`impair`], [`queue_netem`]: netem's impairments in user space (`link-netem` behind
//!   NFQUEUE), for kernels without `sch_netem`.
//! - [`record`], [`invariants`]: the run recorder's JSON lines and the checks and timings on them.
//! - [`scenarios`]: the fault scenarios of RELIABILITY.md in a lab with the whole system.
//! - [`fleet`]: a realtime fleet in a lab, faults on a link with netem, and the formation error
//!   as the offline metrics define it (the delay and loss sweeps of issue 12).

pub mod faults;
pub mod fleet;
pub mod impair;
pub mod invariants;
pub mod netns;
pub mod queue_netem;
pub mod record;
pub mod scenarios;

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

/// Owned arguments for a lab process, from literals.
pub fn strings(args: &[&str]) -> Vec<String> {
    args.iter().map(|a| (*a).to_string()).collect()
}

pub use crate::TempDir;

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
