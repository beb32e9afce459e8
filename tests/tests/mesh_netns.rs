//! Issue 12's routed mesh across hosts: two routers in two network namespaces, the agents split
//! between them, a lockstep mission equal to the offline runner bit for bit. The loopback test
//! (`runtime_lockstep::lockstep_equals_offline_across_a_mesh_of_two_routers`) shows the ordering
//! lockstep needs holds across routers; this one puts every process on its own host, with the
//! routers' link between two of them, as a deployment would.
//!
//! Needs root (namespaces); skips otherwise, which fails under CI (`integration_tests::skip`).

use std::time::Duration;

use integration_tests::deploy::fleet::wait_for;
use integration_tests::deploy::netns::{self, snapshot, Lab, Lines};
use integration_tests::deploy::record::Record;
use integration_tests::deploy::{binary, strings};
use integration_tests::last_published_step;
use integration_tests::lockstep::{assert_equals_offline, offline, HINF_NOMINAL};
use wire::{AgentId, AgentState, Mode};

/// The 12 state components of a recorder line, read from the line's own text: serde_json's
/// default float parser may be off by one ulp, `str::parse` is exact (the recorder writes the
/// shortest text that reads back to the same double).
fn exact_state(line: &str) -> Option<[f64; 12]> {
    let start = line.find("\"state\":[")? + "\"state\":[".len();
    let end = start + line[start..].find(']')?;
    let parsed: Vec<f64> = line[start..end].split(',').map(str::parse).collect::<Result<_, _>>().ok()?;
    parsed.try_into().ok()
}

/// Every state the recorder printed, with its state components read exactly.
fn states(lines: &Lines) -> Vec<AgentState> {
    snapshot(lines)
        .iter()
        .filter_map(|line| {
            let record: Record = serde_json::from_str(line).ok()?;
            let mut state = record.state()?.clone();
            state.state = exact_state(line)?;
            Some(state)
        })
        .collect()
}

#[test]
fn lockstep_equals_offline_across_two_routers_on_two_hosts() {
    if let Some(why) = netns::unavailable() {
        integration_tests::skip(&format!("the routed mesh across namespaces: {why}"));
        return;
    }
    let mut lab = Lab::new(&["r1", "r2", "a1", "a2", "a3", "a4", "obs", "ops"]);
    let r1 = format!("tcp/{}:7447", lab.host("r1").addr);
    let r2 = format!("tcp/{}:7447", lab.host("r2").addr);
    let prefix = format!("mesh-{}", std::process::id());
    let quiet = [("RUST_LOG", "warn")];
    lab.spawn(
        "coordinator",
        "r1",
        &binary("coordinator"),
        &strings(&["--prefix", &prefix, "--listen", &r1]),
        &quiet,
    );
    lab.spawn(
        "router",
        "r2",
        &binary("swarm"),
        &strings(&["router", "--listen", &r2, "--connect", &r1]),
        &quiet,
    );
    let parsed_prefix = prefix.parse().expect("prefix");
    for id in 1..=4u32 {
        // The leader and follower 3 on the coordinator's router, followers 2 and 4 on the other.
        let router = if id % 2 == 1 { &r1 } else { &r2 };
        let args = wire::launch::agent_args(AgentId(id), &parsed_prefix, router);
        lab.spawn(&format!("agent-{id}"), &format!("a{id}"), &binary("agent"), &args, &quiet);
    }
    let recorder = lab.spawn(
        "recorder",
        "obs",
        &binary("lab-recorder"),
        &strings(&["--connect", &r2, "--prefix", &prefix]),
        &quiet,
    );

    let (duration_s, every) = (3.0, 10u32);
    let start = strings(&[
        "mission",
        "start",
        "--connect",
        &r1,
        "--prefix",
        &prefix,
        "--clock",
        "lockstep",
        "--followers",
        "3",
        "--duration-s",
        &duration_s.to_string(),
        "--publish-every",
        &every.to_string(),
    ]);
    // Refused until the coordinator's roster holds all four agents; then accepted once.
    let reply = wait_for(Duration::from_secs(40), "the lockstep mission accepted", || {
        let out = lab.run("ops", &binary("swarm"), &start, Duration::from_secs(10));
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        if !out.status.success() {
            eprintln!("mission start: {text}{}", String::from_utf8_lossy(&out.stderr));
            std::thread::sleep(Duration::from_millis(400));
        }
        out.status.success().then_some(text)
    });
    let mission: u64 = reply
        .split_whitespace()
        .skip_while(|w| *w != "mission")
        .nth(1)
        .and_then(|m| m.trim_end_matches(',').parse().ok())
        .unwrap_or_else(|| panic!("no mission number in {reply:?}"));

    let last = last_published_step(duration_s, every);
    wait_for(Duration::from_secs(60), "every agent's last exchange state at the recorder", || {
        let states = states(&recorder);
        (1..=4u32)
            .all(|id| {
                states.iter().any(|s| {
                    s.mission == mission && s.agent == AgentId(id) && s.mode == Mode::Flying && s.step == last
                })
            })
            .then_some(())
    });
    assert_equals_offline(
        &states(&recorder),
        mission,
        &offline(HINF_NOMINAL, 3, duration_s, u64::from(every)),
    );
}
