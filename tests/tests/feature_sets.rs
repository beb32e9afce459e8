//! One feature set for zenoh: every crate zenoh is built from resolves the same features in
//! `cargo test --workspace` (dev-dependencies included), in the README's
//! `cargo build --workspace --bins` (none) and in `cargo test -p X` of each member that uses
//! zenoh. Otherwise cargo compiles zenoh once more (about 4 minutes here) for the narrower set.
//! `wire/Cargo.toml` enables the missing features ("One feature set"); this test names what to
//! add there when a dependency change makes the sets drift apart.

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

/// Package (`name vX.Y.Z`) -> the feature lists it is built with (host and target builds can
/// differ), from `cargo tree`.
type Features = BTreeMap<String, BTreeSet<String>>;

fn cargo_tree(args: &[&str]) -> String {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["tree", "--prefix", "none"])
        .args(args)
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .output()
        .expect("cargo tree runs");
    assert!(out.status.success(), "cargo tree {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    String::from_utf8(out.stdout).expect("utf-8")
}

/// The registry packages of a tree with their features (workspace members left out).
fn features(args: &[&str]) -> Features {
    let mut all = Features::new();
    for line in cargo_tree(&[args, &["-f", "{p}|{f}"]].concat()).lines() {
        let line = line.trim_end_matches(" (*)");
        let Some((package, features)) = line.split_once('|') else { continue };
        if !package.contains("(/") {
            all.entry(package.trim().to_owned()).or_default().insert(features.to_owned());
        }
    }
    all
}

#[test]
fn zenoh_is_built_with_one_feature_set() {
    let zenoh: BTreeSet<String> = cargo_tree(&["-p", "zenoh", "-e", "normal,build", "-f", "{p}"])
        .lines()
        .map(|l| l.trim_end_matches(" (*)").to_owned())
        .collect();
    assert!(zenoh.iter().any(|p| p.starts_with("zenoh-protocol ")), "zenoh's dependencies: {zenoh:?}");
    let full = features(&["--workspace"]);
    let mut narrower = vec![vec!["--workspace", "-e", "no-dev"]];
    for member in ["wire", "agent", "coordinator", "web", "swarm", "integration-tests"] {
        narrower.push(vec!["-p", member]);
        narrower.push(vec!["-p", member, "-e", "no-dev"]);
    }
    let mut drift = Vec::new();
    for args in &narrower {
        for (package, got) in features(args) {
            let want = full.get(&package).cloned().unwrap_or_default();
            if zenoh.contains(&package) && got != want {
                drift.push(format!(
                    "`cargo tree {}`: {package} has {got:?}, the test build {want:?}",
                    args.join(" ")
                ));
            }
        }
    }
    assert!(drift.is_empty(), "enable these features in wire/Cargo.toml:\n{}", drift.join("\n"));
}
