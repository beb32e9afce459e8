//! Faults across network namespaces (issue 12), as root like `deploy_netns` (skipped with a
//! message otherwise, a failure under CI): the fault harness itself
//! (`integration_tests::deploy::faults`), then one run each of the fault scenarios behind
//! RELIABILITY.md's figures 1 to 3 with their invariants checked.

use std::path::Path;
use std::time::{Duration, Instant};

use integration_tests::deploy::faults::{backend, wall_us, Backend, Direction, FaultKind, Netem, Signal};
use integration_tests::deploy::netns::{self, Lab};
use integration_tests::deploy::{binary, scenarios, strings};

/// The state letter of `/proc/PID/stat` (`S` sleeping, `T` stopped, ...), `None` once gone.
fn proc_state(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    stat.rsplit_once(") ").and_then(|(_, rest)| rest.chars().next())
}

fn wait_until(timeout: Duration, what: &str, mut f: impl FnMut() -> bool) {
    let deadline = Instant::now() + timeout;
    while !f() {
        assert!(Instant::now() < deadline, "timed out after {timeout:?}: {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn qdisc(ns: &str, dev: &str) -> String {
    let out = std::process::Command::new("tc").args(["-n", ns, "qdisc", "show", "dev", dev]).output();
    out.map(|o| String::from_utf8_lossy(&o.stdout).to_string()).unwrap_or_default()
}

#[test]
fn the_harness_cuts_and_heals_links_impairs_them_and_stops_kills_and_restarts_processes() {
    if let Some(why) = netns::unavailable() {
        integration_tests::skip(&format!("the fault harness test: {why}"));
        return;
    }
    let _serial = integration_tests::serial();
    let mut lab = Lab::new(&["a", "b"]);
    let router = format!("tcp/{}:7447", netns::HUB_ADDR);
    let prefix = format!("faults-harness-{}", std::process::id());
    lab.spawn(
        "router",
        "hub",
        &binary("coordinator"),
        &strings(&["--prefix", &prefix, "--listen", &router]),
        &[("RUST_LOG", "warn")],
    );
    let status = |lab: &Lab| {
        let args = ["mission", "status", "--connect", &router, "--prefix", &prefix, "--timeout-ms", "1000"];
        lab.run("a", &binary("swarm"), &strings(&args), Duration::from_secs(4)).status.success()
    };
    wait_until(Duration::from_secs(30), "the router answers from host a", || status(&lab));

    // A cut link carries nothing; healed, it does again.
    let cut_at = wall_us();
    lab.cut("a");
    assert!(!status(&lab), "a cut host still reaches the router");
    let healed_at = lab.heal("a");
    wait_until(Duration::from_secs(20), "the healed host reaches the router", || status(&lab));
    let faults = lab.faults();
    assert_eq!(faults.iter().map(|f| f.kind.clone()).collect::<Vec<_>>(), [FaultKind::Cut, FaultKind::Heal]);
    assert!(faults[0].at_us >= cut_at && faults[1].at_us == healed_at && healed_at > faults[0].at_us);

    // Impairments: a rate limit (tbf) everywhere, netem where the kernel has it.
    let (a_ns, a_hub_end) = (lab.host("a").netns.clone(), "v2");
    let rate = Netem { rate_kbit: Some(512), ..Netem::default() };
    lab.impair("a", Direction::Both, &rate).expect("tbf rate limit");
    assert!(qdisc(&a_ns, "eth0").contains("tbf"), "{}", qdisc(&a_ns, "eth0"));
    assert!(qdisc(&lab.hub.netns, a_hub_end).contains("tbf"));
    assert!(status(&lab), "the router answers through a 512 kbit/s link");
    let delay = Netem::delay(30.0, 5.0);
    match backend() {
        Ok(Backend::Qdisc) => {
            lab.impair("a", Direction::FromHost, &delay).expect("netem delay");
            assert!(qdisc(&a_ns, "eth0").contains("delay 30ms"), "{}", qdisc(&a_ns, "eth0"));
            assert!(status(&lab), "the router answers through a delayed link");
        }
        Ok(Backend::Queue) => {
            // link-netem (what it does to packets is measured in tests/tests/link_netem.rs).
            lab.impair("a", Direction::Both, &delay).expect("link-netem delay");
            assert!(status(&lab), "the router answers through a delayed link");
        }
        Err(why) => {
            eprintln!("netem not exercised: {why}");
            let error = lab.impair("a", Direction::FromHost, &delay).expect_err("no netem here");
            assert!(error.contains("netem"), "{error}");
        }
    }
    lab.clear("a");
    assert!(!qdisc(&a_ns, "eth0").contains("tbf") && !qdisc(&lab.hub.netns, a_hub_end).contains("tbf"));

    // Process faults on a process that only sleeps.
    lab.spawn("sleeper", "b", Path::new("sleep"), &strings(&["600"]), &[]);
    let pid = lab.pid("sleeper");
    wait_until(Duration::from_secs(5), "sleeper runs", || proc_state(pid) == Some('S'));
    lab.signal("sleeper", Signal::Stop);
    wait_until(Duration::from_secs(5), "sleeper stopped", || proc_state(pid) == Some('T'));
    lab.signal("sleeper", Signal::Cont);
    wait_until(Duration::from_secs(5), "sleeper continues", || proc_state(pid) == Some('S'));
    lab.signal("sleeper", Signal::Kill);
    assert_eq!(proc_state(pid), None, "killed and reaped");
    lab.restart("sleeper");
    let again = lab.pid("sleeper");
    assert_ne!(again, pid);
    wait_until(Duration::from_secs(5), "sleeper runs again", || proc_state(again) == Some('S'));
    let kinds: Vec<FaultKind> = lab
        .faults()
        .into_iter()
        .map(|f| f.kind)
        .filter(|k| matches!(k, FaultKind::Signal(_) | FaultKind::Restart))
        .collect();
    assert_eq!(
        kinds,
        [
            FaultKind::Signal(Signal::Stop),
            FaultKind::Signal(Signal::Cont),
            FaultKind::Signal(Signal::Kill),
            FaultKind::Restart
        ]
    );
}

/// Flies one fault scenario in a fresh lab, prints its outcome and fails on any invariant it
/// broke or any timing it lacks. (Its timing targets are the bench's, `chaos`, not this test's:
/// RELIABILITY.md.)
fn figure(name: &str, run: impl FnOnce(&mut scenarios::FleetLab) -> scenarios::Outcome) {
    if let Some(why) = netns::unavailable() {
        integration_tests::skip(&format!("{name}: {why}"));
        return;
    }
    let _serial = integration_tests::serial();
    let mut fleet = scenarios::FleetLab::start(&name.replace(' ', ""), 4);
    let outcome = run(&mut fleet);
    println!("{name}: {:?}", outcome.values);
    assert!(outcome.violations.is_empty(), "{name}: {:#?}", outcome.violations);
}

#[test]
fn figure_1_a_stopped_leader_is_replaced_and_takes_the_new_epoch_when_continued() {
    figure("figure 1", |fleet| scenarios::leader_stopped(fleet, 5.0, scenarios::FAULT_AT_S));
}

#[test]
fn figure_2_a_partitioned_leader_is_replaced_and_one_epoch_rules_after_the_heal() {
    figure("figure 2", |fleet| scenarios::leader_partitioned(fleet, 10.0, scenarios::FAULT_AT_S));
}

#[test]
fn figure_3_a_killed_coordinator_restarts_rebuilds_its_roster_and_no_retry_duplicates_a_mission() {
    figure("figure 3", |fleet| scenarios::coordinator_killed(fleet, 5.0, scenarios::FAULT_AT_S));
}
