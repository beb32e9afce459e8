//! One point each of the delay and the loss sweep of issue 12, realtime across network
//! namespaces (`integration_tests::deploy::fleet`; root needed, as CI has; skipped with a
//! message otherwise, a failure under CI). The full sweeps are in `reliability_sweeps.rs`
//! (ignored: a long run) and `RELIABILITY.md`.
//!
//! - Delay: the leader's link delayed 50 ms +-20 % (`link-delay`: this kernel has no netem).
//!   The realtime formation error lies between 0.8 x the offline runner's at 50 ms and 1.2 x
//!   offline's at 80 ms (the runtime adds up to one 10 ms exchange period and the network: 30 ms
//!   allowed). Then the delay goes to 700 ms, more than the assignment's `leader_timeout_ms`
//!   (500): the follower holds where it is (a `Hold` event, its position still) instead of
//!   chasing a stale leader, and flies on when the delay is gone.
//! - Commands: the operator's link delays what it sends by 300..700 ms while each attempt waits
//!   400 ms, so most attempts go unanswered and several copies of each command reach the
//!   coordinator: start, reform, e-stop and stop all take effect, each once (one mission, one
//!   epoch per reform). Loss itself needs netem (`tc netem loss`): where the kernel has it the
//!   leader's link also loses 10 % of its packets and the formation error must stay under
//!   10 cm; here it has not, and the test says so.

use std::time::Duration;

use integration_tests::deploy::fleet::{
    self, formation_rmse_settled, last_leader_change_s, leader_changes, path1_slots, wait_for, FleetLab,
    LEADER, SETTLE_S,
};
use integration_tests::deploy::netns::snapshot;
use sim::sweep::{jitter, Setup};
use sim::ControllerKind;

const TRANSIENT_S: f64 = sim::metrics::TRANSIENT_S;

fn skip() -> bool {
    match fleet::unavailable() {
        Some(why) => {
            integration_tests::skip(&format!("the realtime sweep tests: {why}"));
            true
        }
        None => false,
    }
}

fn offline_rmse(delay_ms: u64, duration_s: f64) -> f64 {
    let setup = Setup { duration_s: Some(duration_s), ..Setup::default() };
    setup.run(ControllerKind::Hinf, delay_ms, jitter(0.2, 0)).expect("offline run").rmse_m()
}

#[test]
fn a_delayed_leader_link_costs_what_offline_says_and_a_stale_leader_gives_hold() {
    if skip() {
        return;
    }
    let _serial = integration_tests::serial();
    let fleet = FleetLab::new("rel-delay", 1);
    let duration_s = 20.0;
    let (rmse, _) = fleet.fly("hinf", duration_s, 50.0);
    let rmse = rmse.expect("paired leader and follower states");
    let (low, high) = (0.8 * offline_rmse(50, duration_s), 1.2 * offline_rmse(80, duration_s));
    assert!(low <= rmse && rmse <= high, "realtime {rmse} m at 50 ms, offline band [{low}, {high}] m");

    // A leader whose states arrive later than the timeout: the follower holds, then resumes.
    let mission = fleet.start("hinf", 40.0);
    let follower = LEADER + 1;
    let in_formation_at = |t: f64| {
        let f = fleet.flight(mission);
        f.seen.iter().any(|s| s.agent == follower && s.mode == "Flying" && s.time_s >= t).then_some(())
    };
    wait_for(Duration::from_secs(40), "the follower flies past the transient", || {
        in_formation_at(TRANSIENT_S)
    });
    fleet.leader_delay(700.0, 0.0);
    let hold = format!("agent {follower} holds (states too old: a follower's leader, a leader's members)");
    wait_for(Duration::from_secs(10), "the follower holds", || {
        fleet.flight(mission).events.iter().any(|e| e.ends_with(&hold)).then_some(())
    });
    let held = fleet.flight(mission);
    let hold_from = held
        .seen
        .iter()
        .find(|s| s.agent == follower && s.mode == "Hold")
        .map(|s| s.time_s)
        .expect("a state in Hold");
    // Two seconds of hold: the follower stays where it stopped, it does not chase the leader.
    wait_for(Duration::from_secs(10), "two seconds of hold", || {
        let f = fleet.flight(mission);
        f.seen.iter().any(|s| s.agent == follower && s.time_s >= hold_from + 2.0).then_some(())
    });
    let f = fleet.flight(mission);
    let holding: Vec<_> = f
        .seen
        .iter()
        .filter(|s| s.agent == follower && s.time_s >= hold_from && s.time_s <= hold_from + 2.0)
        .collect();
    assert!(
        holding.iter().all(|s| s.mode == "Hold"),
        "held for 2 s: {:?}",
        holding.iter().map(|s| &s.mode).collect::<Vec<_>>()
    );
    let spread = holding.iter().map(|s| {
        let d: f64 = (0..3).map(|i| (s.p_m[i] - holding[0].p_m[i]).powi(2)).sum();
        d.sqrt()
    });
    let spread = spread.fold(0.0, f64::max);
    assert!(spread < 0.1, "the holding follower moved {spread} m");
    fleet.leader_delay(0.0, 0.0);
    let resumed = format!("agent {follower} resumed");
    wait_for(Duration::from_secs(10), "the follower resumes", || {
        fleet.flight(mission).events.iter().any(|e| e.ends_with(&resumed)).then_some(())
    });
    let out = fleet.swarm(&["mission", "stop", "--mission", &mission.to_string()], Duration::from_secs(30));
    assert!(out.status.success(), "stop: {}", String::from_utf8_lossy(&out.stdout));
}

#[test]
fn commands_get_through_a_slow_link_once_each_and_the_formation_holds_under_loss() {
    if skip() {
        return;
    }
    let _serial = integration_tests::serial();
    let fleet = FleetLab::new("rel-cmd", 1);
    let netem = fleet::netem_unavailable();
    match &netem {
        None => fleet.netem("lead", "loss 10%"),
        Some(why) => {
            eprintln!("no loss on the leader's link ({why}): the 10 % loss point is not measured here")
        }
    }
    let text = |o: &std::process::Output| {
        format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
    };
    let long = Duration::from_secs(60);
    let slow = |args: &[&str]| {
        let mut all = args.to_vec();
        all.extend(["--timeout-ms", "30000", "--attempt-ms", "400"]);
        fleet.swarm_delayed(&all, 500.0, 200.0, long)
    };
    let start = slow(&["mission", "start", "--followers", "1", "--leader", "1", "--duration-s", "120"]);
    assert!(start.status.success(), "start: {}", text(&start));
    let mission: u64 = text(&start)
        .split("mission ")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .and_then(|m| m.trim().parse().ok())
        .unwrap_or_else(|| panic!("no mission number in {}", text(&start)));
    let follower = LEADER + 1;
    wait_for(Duration::from_secs(60), "the mission flies 16 s", || {
        fleet.flight(mission).seen.iter().any(|s| s.agent == LEADER && s.time_s >= 16.0).then_some(())
    });
    if netem.is_none() {
        // Over TCP a lost packet is a retransmission: a stall that outlasts the lease (1 s) loses
        // the leader, and the swarm re-elects and re-forms (about 1 run in 7 at 10 % here). The
        // bound holds for the formation as flown, its re-forming transient left out: with the
        // roles swapped the two vehicles pass each other, and separation holds stretched that
        // past 5 s in CI (both resumed 5.0 s after the change). So after a change the error is
        // taken over REFORM_WINDOW_S once REFORM_SETTLE_S have passed (well within the 120 s mission).
        const REFORM_SETTLE_S: f64 = 12.0;
        const REFORM_WINDOW_S: f64 = 4.0;
        let mut end_s = 16.0;
        let f = wait_for(Duration::from_secs(60), "a settled window after the last leader change", || {
            let f = fleet.flight(mission);
            let change = last_leader_change_s(&f.seen).filter(|&t| t < 16.0 + REFORM_SETTLE_S);
            end_s = change.map_or(16.0, |t| t + REFORM_SETTLE_S + REFORM_WINDOW_S);
            f.seen.iter().any(|s| s.time_s >= end_s).then_some(f)
        });
        let before: Vec<_> = f.seen.iter().filter(|s| s.time_s <= end_s).cloned().collect();
        let changes = leader_changes(&before);
        let settle = if changes > 0 { REFORM_SETTLE_S } else { SETTLE_S };
        let rmse = formation_rmse_settled(&before, &path1_slots(1), TRANSIENT_S, settle).expect("pairs");
        eprintln!(
            "10 % loss: formation RMSE {rmse} m to {end_s} s, {changes} leader change(s); events {:#?}",
            f.events
        );
        assert!(rmse <= 0.10, "formation RMSE {rmse} m at 10 % loss ({changes} leader changes)");
    }
    let m = mission.to_string();
    let reform = slow(&["mission", "reform", "--mission", &m, "--shape", "line", "--spacing", "2"]);
    assert!(reform.status.success() && text(&reform).starts_with("reformed"), "reform: {}", text(&reform));
    let estop = slow(&["estop"]);
    assert!(estop.status.success(), "estop: {}", text(&estop));
    wait_for(Duration::from_secs(20), "every agent lands after the e-stop", || {
        let f = fleet.flight(mission);
        let down = |id: &u32| {
            f.seen
                .iter()
                .rev()
                .find(|s| s.agent == *id)
                .is_some_and(|s| s.mode == "Landing" || s.mode == "Landed")
        };
        [LEADER, follower].iter().all(down).then_some(())
    });
    let stop = slow(&["mission", "stop", "--mission", &m]);
    assert!(stop.status.success() && text(&stop).starts_with("stopped"), "stop: {}", text(&stop));
    let lines = snapshot(&fleet.watch);
    let of = |what: &str| lines.iter().filter(|l| l.contains(" epoch ") && l.ends_with(what)).count();
    assert_eq!(of("mission Created"), 1, "one mission, however many copies of the start arrived");
    // A leader lost to the bad link re-forms the swarm once more when it is readmitted.
    let tag = format!("[event] mission {m} ");
    let mission_events: Vec<&String> = lines.iter().filter(|l| l.starts_with(&tag)).collect();
    let readmitted = mission_events.iter().filter(|l| l.ends_with(" joined")).count();
    let formation_changes = mission_events.iter().filter(|l| l.contains("formation changed")).count();
    assert_eq!(formation_changes, 1 + readmitted, "one reform, one new epoch ({readmitted} readmissions)");
    assert_eq!(of("mission Aborted"), 1, "stopped once");
}
