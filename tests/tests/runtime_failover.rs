//! Realtime failures: (c) killing the leader process mid-flight elects a new leader within
//! 500 ms and every remaining follower is back under 10 cm of its new geometry within 15 s;
//! (d) killing a follower leaves the others unaffected; (d') a frozen follower that continues
//! is readmitted.

use std::time::{Duration, Instant};

use integration_tests::{block_on, serial, spec, Probe, Swarm};
use wire::{AgentId, ClockMode, EventKind, Lifecycle, Mode, Role};

#[test]
fn killing_the_leader_elects_a_new_one_and_the_formation_recovers() {
    let _serial = serial();
    block_on(async {
        let mut swarm = Swarm::start("leader", 4);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let mission = probe.start(spec(3, ClockMode::Realtime, 40.0, 10)).await;
        probe.until_mission_time(mission, 12.0).await;
        let killed = Instant::now();
        if let Some(leader) = swarm.agents.get_mut(&1) {
            leader.kill();
        }
        let (at, change) = probe
            .wait_event(Duration::from_secs(5), "a new leader", |e| {
                e.mission == mission && matches!(e.kind, EventKind::LeaderChanged { old: Some(_), .. })
            })
            .await;
        let elected_in = at.saturating_duration_since(killed);
        assert!(elected_in < Duration::from_millis(500), "new leader after {elected_in:?}");
        assert_eq!(
            change.kind,
            EventKind::LeaderChanged { old: Some(AgentId(1)), new: AgentId(2) },
            "lowest live id leads"
        );
        let epoch = change.epoch;
        // Every remaining follower: a full second of samples of the new epoch under 10 cm.
        probe.until_in_formation(&[AgentId(3), AgentId(4)], epoch).await;
        let leader_states =
            probe.states().into_iter().filter(|(_, s)| s.agent == AgentId(2) && s.epoch == epoch).count();
        assert!(
            leader_states > 0
                && probe.states().iter().any(|(_, s)| s.agent == AgentId(2) && s.role == Role::Leader)
        );
        println!("new leader after {elected_in:?}, recovered within {:?}", killed.elapsed());
    });
}

#[test]
fn killing_a_follower_leaves_the_others_unaffected() {
    let _serial = serial();
    block_on(async {
        let mut swarm = Swarm::start("follower", 4);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let mission = probe.start(spec(3, ClockMode::Realtime, 20.0, 10)).await;
        probe.until_mission_time(mission, 11.0).await;
        if let Some(follower) = swarm.agents.get_mut(&3) {
            follower.kill();
        }
        probe
            .wait_event(Duration::from_secs(5), "the follower is reported lost", |e| {
                e.kind == EventKind::AgentLost(AgentId(3))
            })
            .await;
        probe
            .wait_event(Duration::from_secs(30), "mission completes", |e| {
                e.mission == mission && e.kind == EventKind::MissionState(Lifecycle::Completed)
            })
            .await;
        let states = probe.states();
        assert!(
            !probe
                .events
                .lock()
                .map(|e| e
                    .iter()
                    .any(|(_, e)| matches!(e.kind, EventKind::LeaderChanged { old: Some(_), .. })))
                .unwrap_or(true),
            "no leader change"
        );
        for id in [2u32, 4] {
            let mine: Vec<_> = states
                .iter()
                .map(|(_, s)| s)
                .filter(|s| s.mission == mission && s.agent == AgentId(id))
                .collect();
            let worst = mine
                .iter()
                .filter(|s| s.time_s >= 10.0)
                .filter_map(|s| s.formation_error_m)
                .fold(0.0, f64::max);
            assert!(worst < 0.1, "follower {id}: {worst} m after the other follower was killed");
            assert!(mine.iter().all(|s| s.epoch == mine[0].epoch), "follower {id} kept its assignment");
            assert!(mine.iter().any(|s| s.mode == Mode::Done), "follower {id} flew to the end");
        }
    });
}

/// (d') Issue 12: a follower that hangs (SIGSTOP) for longer than the link lease is dropped;
/// when it continues it is readmitted as the last follower under a new epoch, in its own slot
/// (nobody else moves), and flies that epoch in formation.
#[test]
fn a_frozen_follower_that_continues_is_readmitted_in_its_slot() {
    let _serial = serial();
    block_on(async {
        let swarm = Swarm::start("follower-back", 4);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let mission = probe.start(spec(3, ClockMode::Realtime, 40.0, 10)).await;
        probe.until_mission_time(mission, 11.0).await;
        let follower = swarm.agents.get(&3).expect("follower 3");
        follower.signal("-STOP");
        probe
            .wait_event(Duration::from_secs(10), "the frozen follower is reported lost", |e| {
                e.kind == EventKind::AgentLost(AgentId(3))
            })
            .await;
        follower.signal("-CONT");
        let (_, back) = probe
            .wait_event(Duration::from_secs(15), "the follower is readmitted", |e| {
                e.mission == mission && matches!(&e.kind, EventKind::FormationChanged { followers, .. } if followers.contains(&AgentId(3)))
            })
            .await;
        let EventKind::FormationChanged { leader, followers } = &back.kind else { unreachable!() };
        assert_eq!((*leader, followers.clone()), (AgentId(1), vec![AgentId(2), AgentId(4), AgentId(3)]));
        probe.until_in_formation(&[AgentId(2), AgentId(3), AgentId(4)], back.epoch).await;
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(40)).await;
        println!("follower 3 readmitted under epoch {}", back.epoch);
    });
}
