//! A v-to-ring reform with a new leader (lockstep, 1 + 4 real processes), flown twice: with
//! the coordinator's bounded-speed transition (Hungarian slots, 0.5 m/s peak) and with
//! `--transition-speed-mps 0` (every target jumps at once, the behaviour before transitions,
//! which measured a 4.4 m formation error right after the request). The `Completed` metrics
//! report the minimum separation flown during the reform; with the transition it must stay
//! well clear of the 0.3 m minimum and the formation error must stay small.

use std::time::Duration;

use integration_tests::{block_on, serial, spec, Probe, Swarm};
use wire::{AgentId, ClockMode, EventKind, FormationSpec, Lifecycle, MissionReply, MissionRequest};

/// Flies the reform with the coordinator's `extra` flags: the `Completed` metrics, the
/// reform's epoch, and the worst formation error in the first second of that epoch (m).
fn fly(tag: &str, extra: &[&str]) -> (serde_json::Value, u64, f64) {
    block_on(async {
        let mut swarm = Swarm::new(tag);
        swarm.start_coordinator_with(extra);
        for id in 1..=4 {
            swarm.start_agent(id);
        }
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let mut s = spec(3, ClockMode::Lockstep, 30.0, 10);
        s.formation = FormationSpec::Shape { name: "v".into(), spacing_m: 2.0 };
        let mission = probe.start(s).await;
        probe.until_mission_time(mission, 10.0).await;
        let ring = FormationSpec::Shape { name: "ring".into(), spacing_m: 2.0 };
        let reply = probe
            .request(&MissionRequest::Reform { mission, formation: Some(ring), leader: Some(AgentId(3)) })
            .await;
        let MissionReply::Reformed { epoch, .. } = reply else { panic!("reform refused: {reply:?}") };
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(180)).await;
        let (_, done) = probe
            .wait_event(Duration::from_secs(5), "Completed metrics", |e| {
                e.mission == mission && matches!(e.kind, EventKind::Completed { .. })
            })
            .await;
        let EventKind::Completed { metrics_json } = done.kind else { unreachable!() };
        let states = probe.states();
        let start_s = states
            .iter()
            .filter(|(_, s)| s.mission == mission && s.epoch == epoch)
            .map(|(_, s)| s.time_s)
            .fold(f64::INFINITY, f64::min);
        let worst = states
            .iter()
            .filter(|(_, s)| s.epoch == epoch && s.time_s < start_s + 1.0)
            .filter_map(|(_, s)| s.formation_error_m)
            .fold(0.0, f64::max);
        (serde_json::from_str(&metrics_json).expect("metrics json"), epoch, worst)
    })
}

#[test]
fn a_reform_with_a_new_leader_moves_at_bounded_speed_and_keeps_the_members_apart() {
    let _serial = serial();
    let (metrics, epoch, moved_error_m) = fly("reform-transition", &[]);
    let t = metrics["transitions"]
        .as_array()
        .and_then(|list| list.iter().find(|t| t["epoch"] == epoch))
        .unwrap_or_else(|| panic!("no transition of epoch {epoch} in {metrics}"));
    let duration_s = t["duration_s"].as_f64().expect("duration");
    let planned_m = t["planned_min_separation_m"].as_f64().expect("planned");
    let flown_m = t["flown_min_separation_m"].as_f64().expect("flown");
    // Without a transition nothing is planned: the whole flight's minimum (the reform is where
    // members come closest) stands for it.
    let (jump, _, jump_error_m) = fly("reform-jump", &["--transition-speed-mps", "0"]);
    let jump_min_m = jump["min_separation_m"].as_f64().expect("a separation");
    println!(
        "v-to-ring reform, new leader: transition {duration_s:.2} s, planned min separation {planned_m:.3} m, \
         flown {flown_m:.3} m, worst formation error in its first second {moved_error_m:.3} m; jump: \
         min separation {jump_min_m:.3} m, worst formation error {jump_error_m:.3} m"
    );
    assert!(duration_s > 1.0, "a bounded-speed move takes time: {duration_s} s");
    assert!(flown_m > 0.6, "members came {flown_m:.3} m close during the transition");
    assert!(flown_m > 0.7 * planned_m, "flown {flown_m:.3} m vs planned {planned_m:.3} m");
    assert!(jump_error_m > 2.0, "the jump is what the transition replaces: {jump_error_m:.3} m");
    assert!(
        moved_error_m < 0.25 * jump_error_m,
        "formation error {moved_error_m:.3} m vs {jump_error_m:.3} m without the transition"
    );
}
