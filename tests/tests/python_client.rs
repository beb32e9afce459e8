//! The language-neutral promise of WIRE.md: a Python client (PyPI `eclipse-zenoh`, a decoder
//! written from the document alone) subscribes to a running mission and decodes its states.

use std::process::Command;
use std::time::Duration;

use integration_tests::{block_on, serial, spec, Probe, Swarm};
use wire::{ClockMode, EventKind, Lifecycle};

fn python_has_zenoh() -> bool {
    Command::new("python3").args(["-c", "import zenoh"]).status().is_ok_and(|s| s.success())
}

#[test]
fn the_python_example_decodes_live_states() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let selftest = Command::new("python3")
        .arg(root.join("wire/python/decode_state.py"))
        .arg("--selftest")
        .output()
        .expect("python3 runs");
    assert!(selftest.status.success(), "decoder self-test: {}", String::from_utf8_lossy(&selftest.stderr));
    // CI installs eclipse-zenoh into its virtual environment (.ci/run); a developer machine
    // without it is told, and under CI its absence fails the test.
    if !python_has_zenoh() {
        integration_tests::skip(
            "the live part needs the PyPI package eclipse-zenoh (pip install eclipse-zenoh)",
        );
        return;
    }
    let _serial = serial();
    block_on(async {
        let swarm = Swarm::start("python", 2);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(2, Duration::from_secs(20)).await;
        let mission = probe.start(spec(1, ClockMode::Realtime, 8.0, 10)).await;
        probe
            .wait_event(Duration::from_secs(10), "mission runs", |e| {
                e.mission == mission && e.kind == EventKind::MissionState(Lifecycle::Running)
            })
            .await;
        let out = tokio::task::spawn_blocking({
            let (endpoint, prefix) = (swarm.endpoint.clone(), swarm.prefix.to_string());
            let script = root.join("wire/python/subscribe.py");
            move || {
                Command::new("python3")
                    .arg(script)
                    .args([
                        "--connect",
                        &endpoint,
                        "--prefix",
                        &prefix,
                        "--count",
                        "20",
                        "--timeout",
                        "15",
                        "--json",
                    ])
                    .output()
            }
        })
        .await
        .expect("join")
        .expect("python3 runs");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "subscribe.py failed: {}\n{stdout}",
            String::from_utf8_lossy(&out.stderr)
        );
        let states: Vec<serde_json::Value> =
            stdout.lines().map(|l| serde_json::from_str(l).expect("one JSON state per line")).collect();
        assert_eq!(states.len(), 20);
        for s in &states {
            assert_eq!(s["mission"].as_u64(), Some(mission), "{s}");
            assert!(
                s["state"].as_array().is_some_and(
                    |a| a.len() == 12 && a.iter().all(|x| x.as_f64().is_some_and(f64::is_finite))
                ),
                "{s}"
            );
        }
        let agents: std::collections::BTreeSet<u64> =
            states.iter().filter_map(|s| s["agent"].as_u64()).collect();
        assert_eq!(agents.into_iter().collect::<Vec<_>>(), vec![1, 2], "both agents decoded");
    });
}
