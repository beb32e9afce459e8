//! One point each of the delay and the loss sweep of issue 12, realtime across network
//! namespaces (`integration_tests::deploy::fleet`; root and `tc` needed, as CI has; skipped with
//! a message otherwise, a failure under CI). The full sweeps are in `reliability_sweeps.rs`
//! (ignored: a long run) and `docs/reliability-sweeps.md`.
//!
//! - Delay: 50 ms +-20 % (netem, uniform jitter) on what the leader sends. The realtime formation
//!   error lies between 0.8 x the offline runner's at 50 ms and 1.2 x offline's at 50 ms plus
//!   the runtime's own latency (at most one 10 ms exchange period and the network: 30 ms
//!   allowed). Then the delay goes to 700 ms, more than the assignment's `leader_timeout_ms`
//!   (500): the follower holds where it is (a `Hold` event, its position still) instead of
//!   chasing a stale leader, and flies on when the delay is gone.
//! - Loss: 10 % of the leader's packets lost (random), and 30 % of the operator's: the
//!   formation error stays under 10 cm, and start, reform, e-stop and stop all take effect
//!   (each command retried until answered).

use std::time::Duration;

use integration_tests::deploy::fleet::{
    self, formation_rmse_after, path1_geometries, wait_for, FleetLab, LEADER,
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
    let (rmse, _) = fleet.fly("hinf", duration_s, "delay 50ms 10ms");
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
    fleet.netem("lead", "delay 700ms");
    let hold = format!("agent {follower} holds (leader state too old)");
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
    fleet.netem("lead", "");
    let resumed = format!("agent {follower} resumed");
    wait_for(Duration::from_secs(10), "the follower resumes", || {
        fleet.flight(mission).events.iter().any(|e| e.ends_with(&resumed)).then_some(())
    });
    let out = fleet.swarm(&["mission", "stop", "--mission", &mission.to_string()], Duration::from_secs(30));
    assert!(out.status.success(), "stop: {}", String::from_utf8_lossy(&out.stdout));
}

#[test]
fn commands_get_through_lossy_links_and_the_formation_holds_at_ten_percent_loss() {
    if skip() {
        return;
    }
    let _serial = integration_tests::serial();
    let fleet = FleetLab::new("rel-loss", 1);
    fleet.netem("lead", "loss 10%");
    fleet.netem("ops", "loss 30%");
    let mission = fleet.start("hinf", 60.0);
    let follower = LEADER + 1;
    wait_for(Duration::from_secs(60), "the mission flies 16 s", || {
        fleet.flight(mission).seen.iter().any(|s| s.agent == LEADER && s.time_s >= 16.0).then_some(())
    });
    let f = fleet.flight(mission);
    let before_reform: Vec<_> = f.seen.iter().filter(|s| s.time_s <= 16.0).cloned().collect();
    let rmse = formation_rmse_after(&before_reform, &path1_geometries(1), TRANSIENT_S).expect("pairs");
    assert!(rmse <= 0.10, "formation RMSE {rmse} m at 10 % loss");

    let text = |o: &std::process::Output| String::from_utf8_lossy(&o.stdout).to_string();
    let m = mission.to_string();
    let long = Duration::from_secs(40);
    let reform = fleet.swarm(
        &["mission", "reform", "--mission", &m, "--shape", "line", "--spacing", "2", "--timeout-ms", "20000"],
        long,
    );
    assert!(reform.status.success() && text(&reform).starts_with("reformed"), "reform: {}", text(&reform));
    let estop = fleet.swarm(&["estop", "--timeout-ms", "20000"], long);
    assert!(estop.status.success(), "estop: {}", text(&estop));
    wait_for(Duration::from_secs(20), "every agent lands after the e-stop", || {
        let f = fleet.flight(mission);
        [LEADER, follower]
            .iter()
            .all(|id| {
                f.seen
                    .iter()
                    .rev()
                    .find(|s| s.agent == *id)
                    .is_some_and(|s| s.mode == "Landing" || s.mode == "Landed")
            })
            .then_some(())
    });
    let stop = fleet.swarm(&["mission", "stop", "--mission", &m, "--timeout-ms", "20000"], long);
    assert!(stop.status.success() && text(&stop).starts_with("stopped"), "stop: {}", text(&stop));
    let aborted = format!("[event] mission {mission} ");
    wait_for(Duration::from_secs(10), "the mission is aborted", || {
        snapshot(&fleet.watch)
            .iter()
            .any(|l| l.starts_with(&aborted) && l.ends_with("mission Aborted"))
            .then_some(())
    });
}
