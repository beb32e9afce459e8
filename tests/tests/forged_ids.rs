//! Forged identities over Zenoh (issue 10) against real processes: a client floods a running
//! deployment (coordinator as router, two agents, the web service) with 10,000 states of forged
//! agent and mission ids on their own keys, 10,000 whose payload id differs from the key's
//! `{id}`, and 1,500 forged liveliness tokens (more than the 1024-agent roster). Afterwards the
//! coordinator's roster and the web's agent table hold at most `MAX_AGENTS`, the web keeps at
//! most its documented 256 mission records, both processes stay within a modest resident size
//! (printed for the issue note), and a mission still flies to completion over REST. Then a
//! forged assignment and tick of mission `u64::MAX` do not lock the agents out of the next one.

#[path = "../src/web.rs"]
mod web_harness;

use std::time::Duration;

use integration_tests::{within, Probe, Swarm};
use web_harness::WebProcess;
use wire::bounds::MAX_AGENTS;
use wire::keys::Key;
use wire::{AgentId, AgentState, Assignment, MissionReply, MissionRequest, Role};

const FORGED_STATES: u32 = 10_000;
const FORGED_TOKENS: u32 = 1_500;
/// Far above what two agents and a bounded table need, far below what 10,000 unbounded
/// entries with their histories would take.
const RSS_LIMIT_MB: f64 = 64.0;

/// Resident set size of a process (MB), from `/proc`.
fn rss_mb(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

async fn roster_len(probe: &Probe) -> usize {
    match probe.request(&MissionRequest::Status { mission: None }).await {
        MissionReply::Status(r) => r.agents.len(),
        other => panic!("status: {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_ids_leave_roster_tables_and_memory_bounded_and_the_swarm_serving() {
    let swarm = Swarm::start("forged-ids", 2);
    let web = WebProcess::start(&swarm.endpoint, &swarm.prefix, &[]).await;
    web.wait_present(2, Duration::from_secs(30)).await;
    let probe = Probe::connect(&swarm).await;
    probe.wait_roster(2, Duration::from_secs(30)).await;
    let coordinator_pid = swarm.coordinator.as_ref().expect("coordinator").pid();
    let web_pid = web.child.id().expect("web pid");
    let before = (rss_mb(coordinator_pid), rss_mb(web_pid));

    // Forged ids on their own keys pass the key check: they must be bounded by the tables.
    // Ids start at 1000 so the real agents 1 and 2 stay the lowest live ids.
    let mut tokens = Vec::new();
    for i in 0..FORGED_TOKENS {
        let key = Key::agent_presence(&swarm.prefix, AgentId(1000 + i)).to_keyexpr().expect("key");
        tokens.push(probe.session.liveliness().declare_token(key).await.expect("token"));
    }
    for i in 0..FORGED_STATES {
        let id = AgentId(100_000 + i.wrapping_mul(7919));
        let mission = u64::from(i).wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        let own = AgentState { mission, role: Role::Follower, ..AgentState::at_rest(id, mission, 1000) };
        let key = Key::state(&swarm.prefix, id).to_keyexpr().expect("key");
        probe.session.put(key, wire::encode(&own)).await.expect("put");
        // A payload whose id is not its key's: counted and dropped by every receiver.
        let other = AgentState { agent: AgentId(1), ..own };
        let key = Key::state(&swarm.prefix, AgentId(200_000 + i)).to_keyexpr().expect("key");
        probe.session.put(key, wire::encode(&other)).await.expect("put");
    }

    // The tables fill up to their caps and no further.
    within(Duration::from_secs(60), "the coordinator's roster fills to its cap", async {
        while roster_len(&probe).await < MAX_AGENTS {
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    })
    .await;
    assert_eq!(roster_len(&probe).await, MAX_AGENTS, "the roster holds at most MAX_AGENTS");
    let agents = web.call("GET", "/api/agents", "").await.json();
    let listed = agents.as_array().map_or(0, Vec::len);
    assert!(listed <= MAX_AGENTS, "the web lists {listed} agents, more than {MAX_AGENTS}");
    let missions = web.call("GET", "/api/missions", "").await.json();
    let records = missions.as_array().map_or(0, Vec::len);
    assert!(records <= web::registry::MAX_RECORDS, "the web keeps {records} mission records");
    let after = (rss_mb(coordinator_pid), rss_mb(web_pid));
    println!(
        "forged ids: roster {MAX_AGENTS}, web agents {listed}, web missions {records}; \
         RSS coordinator {:.1} -> {:.1} MB, web {:.1} -> {:.1} MB",
        before.0, after.0, before.1, after.1
    );
    assert!(after.0 < RSS_LIMIT_MB && after.1 < RSS_LIMIT_MB, "resident size {after:?} MB");

    // Still serving: the forged tokens go, and a short mission of the real agents completes.
    drop(tokens);
    within(Duration::from_secs(30), "the forged agents leave the roster", async {
        while roster_len(&probe).await > 2 {
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    })
    .await;
    let short = r#"{"scenario":"path1","followers":1,"duration_s":2,"clock":"lockstep"}"#;
    web.fly(short, Duration::from_secs(60)).await;

    // A forged assignment (and tick) of mission u64::MAX: the agents refuse it by the
    // mission-number rule (WIRE.md section 9), so the next real mission still flies. The real
    // assignment it is made from is the one agent 1 serves (a subscriber declared just before
    // the mission could miss it: its declaration races the first assignment to the router).
    let current = Key::current(&swarm.prefix, AgentId(1)).to_keyexpr().expect("key");
    let replies = probe.session.get(current).timeout(Duration::from_secs(5)).await.expect("get");
    let real = replies.recv_async().await.expect("agent 1 serves its assignment");
    let real = real.result().expect("a sample, not an error");
    let mut forged: Assignment = wire::decode(&real.payload().to_bytes()).expect("an assignment");
    forged.mission = u64::MAX;
    for id in [1, 2] {
        forged.agent = AgentId(id);
        let key = Key::assignment(&swarm.prefix, AgentId(id)).to_keyexpr().expect("key");
        probe.session.put(key, wire::encode(&forged)).await.expect("put");
    }
    let tick = wire::ClockTick { mission: u64::MAX, epoch: u64::MAX, step: 1 };
    probe
        .session
        .put(Key::clock(&swarm.prefix).to_keyexpr().expect("key"), wire::encode(&tick))
        .await
        .expect("put");
    web.fly(short, Duration::from_secs(60)).await;
}
