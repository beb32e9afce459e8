//! Realtime missions: (a) 1 + 3 followers complete under 10 cm formation error after the
//! transient; (e) a garbage payload on a state key is counted and ignored; (f) an agent
//! started before the coordinator joins when it comes up.

use std::time::Duration;

use integration_tests::{block_on, serial, spec, Probe, Swarm};
use wire::keys::Key;
use wire::{AgentId, ClockMode, EventKind, Lifecycle, Mode, Role};

const TRANSIENT_S: f64 = 10.0;

#[test]
fn a_realtime_mission_completes_in_formation() {
    let _serial = serial();
    block_on(async {
        let swarm = Swarm::start("mission", 4);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let mission = probe.start(spec(3, ClockMode::Realtime, 20.0, 10)).await;
        probe
            .wait_event(Duration::from_secs(40), "mission completes", |e| {
                e.mission == mission && e.kind == EventKind::MissionState(Lifecycle::Completed)
            })
            .await;
        let states = probe.states();
        for id in 2..=4 {
            let errors: Vec<f64> = states
                .iter()
                .filter(|(_, s)| s.mission == mission && s.agent == AgentId(id) && s.time_s >= TRANSIENT_S)
                .filter_map(|(_, s)| s.formation_error_m)
                .collect();
            assert!(
                errors.len() > 500,
                "follower {id} published {} samples after the transient",
                errors.len()
            );
            let worst = errors.iter().copied().fold(0.0, f64::max);
            assert!(worst < 0.1, "follower {id}: {worst} m formation error after the transient");
        }
        assert!(states.iter().all(|(_, s)| s.mission != mission || s.mode != Mode::Hold), "nobody held");
    });
}

#[test]
fn a_garbage_state_payload_is_counted_and_ignored() {
    let _serial = serial();
    block_on(async {
        let swarm = Swarm::start("garbage", 2);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(2, Duration::from_secs(20)).await;
        let mission = probe.start(spec(1, ClockMode::Realtime, 6.0, 10)).await;
        probe
            .wait_event(Duration::from_secs(10), "mission runs", |e| {
                e.mission == mission && e.kind == EventKind::MissionState(Lifecycle::Running)
            })
            .await;
        let leader_key = Key::state(&probe.prefix, AgentId(1)).to_keyexpr().expect("key");
        for garbage in [&b""[..], &[0xff, 0x01, 0x02], &[1, 0xff, 0xff, 0xff]] {
            probe.session.put(&leader_key, garbage.to_vec()).await.expect("put garbage");
        }
        probe
            .wait_event(Duration::from_secs(20), "mission completes", |e| {
                e.mission == mission && e.kind == EventKind::MissionState(Lifecycle::Completed)
            })
            .await;
        let follower: Vec<_> = probe
            .states()
            .into_iter()
            .map(|(_, s)| s)
            .filter(|s| s.mission == mission && s.role == Role::Follower)
            .collect();
        let counted = follower.iter().map(|s| s.health.decode_errors).max().unwrap_or(0);
        assert!(counted >= 2, "the follower counted {counted} decode errors");
        assert!(follower.iter().all(|s| s.mode != Mode::Hold), "garbage did not disturb the follower");
        assert!(follower.iter().any(|s| s.mode == Mode::Done), "the follower flew to the end");
    });
}

#[test]
fn an_agent_started_before_the_coordinator_joins() {
    let _serial = serial();
    block_on(async {
        let mut swarm = Swarm::new("early");
        swarm.start_agent(7);
        tokio::time::sleep(Duration::from_millis(1500)).await;
        swarm.start_coordinator();
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(1, Duration::from_secs(15)).await;
        swarm.start_agent(8);
        probe.wait_roster(2, Duration::from_secs(15)).await;
        let mission = probe.start(spec(1, ClockMode::Lockstep, 0.5, 10)).await;
        probe
            .wait_event(Duration::from_secs(20), "mission completes", |e| {
                e.mission == mission && e.kind == EventKind::MissionState(Lifecycle::Completed)
            })
            .await;
    });
}
