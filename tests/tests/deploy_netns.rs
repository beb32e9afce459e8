//! The deployment across hosts, with network namespaces as hosts (`iproute2`; needs root, as
//! CI has; skipped with a message otherwise, a failure under CI).
//!
//! Hosts: `hub` (the coordinator in router mode, listening on `tcp/10.77.0.1:7447`, and the
//! bridge every link ends on), `web`, `ops` (the operator's machine: `swarm mission`,
//! `swarm watch`, the web health check), and four agents `a1`..`a4`, each in its own
//! namespace with its own veth link. Agents start through the image's entrypoint, so their ids
//! come from their hostnames as under `docker compose --scale`.
//!
//! A 1 + 3 realtime mission flies over the links; the test checks the followers' formation
//! error after the transient, cuts one follower's link (`ip link set ... down`), checks that the
//! coordinator reports it lost and drops it from the roster while the others keep flying in
//! formation to the end, checks the mission's metrics, and stops every process with SIGTERM.
//!
//! Between the cut and the loss (about 1 s with the link lease of `wire::session`) the other
//! followers may hold: the leader's states are published with `CongestionControl::Block`, and
//! the router's push to the dead link blocks its forwarding until the link is dropped. The test therefore checks the
//! formation before the cut and from the loss on, not over the whole mission.
//!
//! The router is the coordinator (`--listen`), not `zenohd`: building `zenohd` from crates.io
//! would compile zenoh a second time in CI, and the compose file already covers zenohd.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use integration_tests::deploy::netns::{self, snapshot, Lab, Lines};
use integration_tests::deploy::{binary, deploy_dir, strings};

const TRANSIENT_S: f64 = 10.0;
/// Formation error bound after the transient (the runtime's own requirement).
const FORMATION_M: f64 = 0.1;
const MISSION_S: f64 = 50.0;
/// Mission time at which the link is cut: 3 s of formation after the transient.
const CUT_AT_S: f64 = 13.0;

/// One state line of `swarm watch`.
#[derive(Debug, Clone)]
struct State {
    time_s: f64,
    agent: u32,
    role: String,
    mode: String,
    error_m: Option<f64>,
}

fn parse_state(line: &str) -> Option<State> {
    let w: Vec<&str> = line.split_whitespace().collect();
    if w.first() != Some(&"t") || w.get(3) != Some(&"agent") {
        return None;
    }
    let error_m = w.iter().position(|x| *x == "err").and_then(|i| w.get(i + 1)).and_then(|e| e.parse().ok());
    Some(State {
        time_s: w.get(1)?.parse().ok()?,
        agent: w.get(4)?.parse().ok()?,
        role: (*w.get(5)?).to_string(),
        mode: (*w.get(6)?).to_string(),
        error_m,
    })
}

fn states(lines: &Lines) -> Vec<State> {
    snapshot(lines).iter().filter_map(|l| parse_state(l)).collect()
}

/// Prints the tail of `swarm watch` when the test fails, to say what the fleet was doing.
struct Tail(Lines);

impl Drop for Tail {
    fn drop(&mut self) {
        if std::thread::panicking() {
            let lines = snapshot(&self.0);
            let events: Vec<&String> = lines.iter().filter(|l| l.starts_with("[event]")).collect();
            eprintln!("--- swarm watch: every event ---");
            for l in events {
                eprintln!("{l}");
            }
            eprintln!("--- swarm watch: last 40 lines ---");
            for l in lines.iter().rev().take(40).rev() {
                eprintln!("{l}");
            }
        }
    }
}

/// Polls `f` every 200 ms until it returns `Some`, for at most `timeout`.
fn wait_for<T>(timeout: Duration, what: &str, mut f: impl FnMut() -> Option<T>) -> T {
    let deadline = Instant::now() + timeout;
    loop {
        if let Some(v) = f() {
            return v;
        }
        assert!(Instant::now() < deadline, "timed out after {timeout:?}: {what}");
        std::thread::sleep(Duration::from_millis(200));
    }
}

/// The id the entrypoint gives an agent whose hostname is `hostname`.
fn entrypoint_id(hostname: &str) -> u32 {
    let out = Command::new("sh")
        .arg(deploy_dir().join("entrypoint.sh"))
        .arg("agent")
        .env("SWARM_DRY_RUN", "1")
        .env("HOSTNAME", hostname)
        .env_remove("AGENT_ID")
        .output()
        .expect("sh runs");
    String::from_utf8_lossy(&out.stdout).lines().nth(2).and_then(|id| id.parse().ok()).expect("agent --id N")
}

/// The path the compose file's web health check probes.
fn web_health_path() -> String {
    let compose: serde_yaml::Value = serde_yaml::from_str(
        &std::fs::read_to_string(deploy_dir().join("docker-compose.yml")).expect("compose file"),
    )
    .expect("yaml");
    let test = &compose["services"]["web"]["healthcheck"]["test"];
    assert_eq!(test[1].as_str(), Some("http-ok"), "the web health check is http-ok HOST:PORT PATH");
    test[3].as_str().expect("a path").to_string()
}

/// Agent ids in the coordinator's roster, from `swarm mission status` run on `ops`; the
/// command's output goes to `last` (for failure messages).
fn roster(lab: &Lab, router: &str, prefix: &str, last: &mut String) -> Option<Vec<u32>> {
    let out = lab.run(
        "ops",
        &binary("swarm"),
        &strings(&["mission", "status", "--connect", router, "--prefix", prefix, "--timeout-ms", "2000"]),
        Duration::from_secs(10),
    );
    *last = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    eprintln!("swarm mission status ({}):\n{last}", out.status);
    if !out.status.success() {
        return None;
    }
    Some(
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .filter_map(|l| l.trim().strip_prefix("agent "))
            .filter_map(|r| r.split_whitespace().next()?.parse().ok())
            .collect(),
    )
}

#[test]
fn a_mission_flies_across_namespaces_and_survives_a_cut_link() {
    if let Some(why) = netns::unavailable() {
        integration_tests::skip(&format!("the multi-host deployment test: {why}"));
        return;
    }
    let agents = ["a1", "a2", "a3", "a4"];
    let mut hosts = vec!["web", "ops"];
    hosts.extend(agents);
    let mut lab = Lab::new(&hosts);
    let router = format!("tcp/{}:7447", netns::HUB_ADDR);
    let prefix = format!("netns-{}", std::process::id());
    let quiet = [("RUST_LOG", "warn")];

    lab.spawn(
        "coordinator",
        "hub",
        &binary("coordinator"),
        &strings(&["--prefix", &prefix, "--listen", &router]),
        &quiet,
    );
    let web_addr = format!("{}:8080", lab.host("web").addr);
    lab.spawn(
        "web",
        "web",
        &binary("web"),
        &strings(&["--connect", &router, "--prefix", &prefix, "--listen", &web_addr, "--insecure-open"]),
        &quiet,
    );
    let bin_dir = binary("agent").parent().expect("bin dir").display().to_string();
    let path = format!("{bin_dir}:{}", std::env::var("PATH").unwrap_or_default());
    let entrypoint = deploy_dir().join("entrypoint.sh").display().to_string();
    let mut host_of: BTreeMap<u32, &str> = BTreeMap::new();
    for host in agents {
        let hostname = format!("agent-{host}");
        host_of.insert(entrypoint_id(&hostname), host);
        let env = [("PATH", path.as_str()), ("HOSTNAME", hostname.as_str()), ("RUST_LOG", "warn")];
        lab.spawn(
            host,
            host,
            Path::new("sh"),
            &strings(&[&entrypoint, "agent", "--connect", &router, "--prefix", &prefix]),
            &env,
        );
    }
    assert_eq!(host_of.len(), agents.len(), "the entrypoint gave distinct ids");

    // Every agent joins across its link; the coordinator answers (its compose health check).
    let mut status = String::new();
    let mut ids = wait_for(Duration::from_secs(30), "four agents in the roster", || {
        roster(&lab, &router, &prefix, &mut status).filter(|r| r.len() == agents.len())
    });
    ids.sort_unstable();
    assert_eq!(ids, host_of.keys().copied().collect::<Vec<_>>(), "the roster holds the entrypoint's ids");
    // The web service answers its compose health check from another host.
    let health = web_health_path();
    let http_ok = deploy_dir().join("http-ok.sh").display().to_string();
    wait_for(Duration::from_secs(20), "web health check from ops", || {
        lab.run("ops", Path::new("bash"), &strings(&[&http_ok, &web_addr, &health]), Duration::from_secs(5))
            .status
            .success()
            .then_some(())
    });

    let watch = lab.spawn(
        "watch",
        "ops",
        &binary("swarm"),
        &strings(&["watch", "--connect", &router, "--prefix", &prefix, "--every", "5"]),
        &quiet,
    );
    let _tail = Tail(watch.clone());
    wait_for(Duration::from_secs(15), "swarm watch sees the agents", || {
        (states(&watch).len() >= agents.len()).then_some(())
    });
    let start = lab.run(
        "ops",
        &binary("swarm"),
        &strings(&[
            "mission",
            "start",
            "--connect",
            &router,
            "--prefix",
            &prefix,
            "--followers",
            "3",
            "--duration-s",
            &MISSION_S.to_string(),
        ]),
        Duration::from_secs(15),
    );
    let reply = String::from_utf8_lossy(&start.stdout).to_string();
    assert!(start.status.success(), "mission start: {reply}{}", String::from_utf8_lossy(&start.stderr));
    let leader: u32 = reply
        .trim()
        .rsplit(' ')
        .next()
        .and_then(|l| l.parse().ok())
        .unwrap_or_else(|| panic!("no leader in {reply:?}"));
    let followers: Vec<u32> = ids.iter().copied().filter(|id| *id != leader).collect();

    // In formation after the transient, over the links.
    let flying = |from_s: f64, to_s: f64, who: &[u32]| -> Vec<State> {
        states(&watch)
            .into_iter()
            .filter(|s| who.contains(&s.agent) && s.time_s >= from_s && s.time_s <= to_s)
            .collect()
    };
    let leader_time = |lines: &Lines| {
        states(lines)
            .iter()
            .filter(|s| s.agent == leader && s.mode == "Flying")
            .map(|s| s.time_s)
            .fold(0.0, f64::max)
    };
    wait_for(Duration::from_secs(60), "the mission reaches the cut time", || {
        (leader_time(&watch) >= CUT_AT_S).then_some(())
    });
    let check_formation = |samples: &[State], who: &[u32], when: &str| {
        for id in who {
            let mine: Vec<&State> = samples.iter().filter(|s| s.agent == *id).collect();
            assert!(mine.len() >= 10, "{when}: follower {id} published {} samples", mine.len());
            for s in mine {
                assert_eq!(
                    (s.role.as_str(), s.mode.as_str()),
                    ("Follower", "Flying"),
                    "{when}: follower {id} at t {} s",
                    s.time_s
                );
                let e = s.error_m.unwrap_or(f64::INFINITY);
                assert!(e < FORMATION_M, "{when}: follower {id} is {e} m off its place at t {} s", s.time_s);
            }
        }
    };
    check_formation(&flying(TRANSIENT_S + 1.0, CUT_AT_S, &followers), &followers, "before the cut");

    // Cut one follower's cable. Until the router gives up on the dead link (its blocked
    // pushes time out, or the lease expires) the others may hold: the formation is checked
    // before the cut and after the loss is reported.
    let victim = *followers.iter().max().expect("followers");
    lab.cut(host_of[&victim]);
    let lost_line = format!("agent {victim} lost");
    let lost = wait_for(Duration::from_secs(40), "the coordinator reports the cut agent lost", || {
        snapshot(&watch).into_iter().find(|l| l.starts_with("[event]") && l.ends_with(&lost_line))
    });
    let lost_at_s: f64 = lost
        .split(" t ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|t| t.parse().ok())
        .expect("event time");
    let roster_after = wait_for(Duration::from_secs(20), "the roster without the cut agent", || {
        roster(&lab, &router, &prefix, &mut status).filter(|r| !r.contains(&victim))
    });
    assert_eq!(roster_after.len(), agents.len() - 1, "only the cut agent left the roster: {roster_after:?}");

    // The others fly on, in formation, to the end; the mission completes with its metrics.
    let remaining: Vec<u32> = followers.iter().copied().filter(|id| *id != victim).collect();
    let completed = wait_for(Duration::from_secs(60), "the mission completes", || {
        snapshot(&watch)
            .into_iter()
            .find_map(|l| l.split_once("completed: ").map(|(_, json)| json.to_string()))
    });
    check_formation(&flying(lost_at_s, MISSION_S - 0.5, &remaining), &remaining, "after the loss");
    let metrics: serde_json::Value =
        serde_json::from_str(&completed).unwrap_or_else(|e| panic!("metrics {completed}: {e}"));
    assert_eq!(metrics["leader"].as_u64(), Some(u64::from(leader)), "{metrics}");
    assert_eq!(metrics["leader_changes"].as_u64(), Some(0), "the leader was never lost: {metrics}");
    assert!(
        metrics["leader_rmse_after_m"].as_f64().unwrap_or(f64::INFINITY) < FORMATION_M,
        "leader tracking: {metrics}"
    );
    let of = |id: u32| {
        metrics["agents"]
            .as_array()
            .and_then(|a| a.iter().find(|x| x["agent"].as_u64() == Some(u64::from(id))))
            .cloned()
            .unwrap_or_else(|| panic!("no metrics of agent {id}: {metrics}"))
    };
    // The cut follower flew in formation until its cable was pulled. (The others' whole-mission
    // figures include the holds between the cut and the loss, so they are checked from the
    // samples above instead.)
    let cut = of(victim);
    assert!(
        cut["samples"].as_u64().unwrap_or(0) > 0
            && cut["rmse_after_m"].as_f64().unwrap_or(f64::INFINITY) < FORMATION_M,
        "cut follower: {cut}"
    );
    for id in &remaining {
        assert!(of(*id)["samples"].as_u64().unwrap_or(0) > 100, "follower {id} flew to the end: {metrics}");
    }

    // Clean shutdown on SIGTERM, as `docker compose down` sends it.
    let mut stoppable: Vec<String> =
        host_of.iter().filter(|(id, _)| **id != victim).map(|(_, h)| (*h).to_string()).collect();
    stoppable.extend(["watch", "web", "coordinator"].map(String::from));
    for name in stoppable {
        let status = lab.terminate(&name, Duration::from_secs(10));
        assert!(
            status.is_some_and(|s| s.success()),
            "{name} did not exit cleanly within 10 s of SIGTERM: {status:?}"
        );
    }
}
