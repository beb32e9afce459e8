//! Reform mid-flight (realtime, 1 + 3 real processes): a new shape and a new leader at once.
//! The coordinator answers with the new epoch, publishes `LeaderChanged` and
//! `FormationChanged` (every other member on one slot), and every follower is back under
//! 10 cm of its new geometry within 15 s. Bad reforms are refused with a reason.

use std::time::{Duration, Instant};

use integration_tests::{block_on, serial, spec, Probe, Swarm};
use wire::{AgentId, ClockMode, EventKind, FormationSpec, Geometry, MissionReply, MissionRequest, Role};

fn refused(reply: MissionReply) -> String {
    match reply {
        MissionReply::Refused { reason } => reason,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[test]
fn reforming_mid_flight_changes_shape_and_leader_and_the_formation_recovers() {
    let _serial = serial();
    block_on(async {
        let mut swarm = Swarm::start("reform", 4);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let mission = probe.start(spec(3, ClockMode::Realtime, 40.0, 10)).await;
        probe.until_mission_time(mission, 12.0).await;

        let reform = |formation: Option<FormationSpec>, leader: Option<u32>| MissionRequest::Reform {
            mission,
            formation,
            leader: leader.map(AgentId),
        };
        let reason = refused(probe.request(&reform(None, Some(9))).await);
        assert!(reason.contains("leader 9 is not a member"), "{reason}");
        let g = Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: 0.0 };
        let reason = refused(probe.request(&reform(Some(FormationSpec::Explicit(vec![g, g])), None)).await);
        assert!(reason.contains("2 geometries for 3 followers"), "{reason}");
        let reason = refused(
            probe
                .request(&MissionRequest::Reform { mission: mission + 1, formation: None, leader: None })
                .await,
        );
        assert!(reason.contains("unknown mission"), "{reason}");

        let v = FormationSpec::Shape { name: "v".into(), spacing_m: 2.0 };
        let asked = Instant::now();
        let MissionReply::Reformed { mission: m, epoch, leader } =
            probe.request(&reform(Some(v), Some(3))).await
        else {
            panic!("reform refused")
        };
        assert_eq!((m, leader), (mission, AgentId(3)));
        let (_, change) = probe
            .wait_event(Duration::from_secs(5), "LeaderChanged", |e| {
                e.mission == mission && e.epoch == epoch && matches!(e.kind, EventKind::LeaderChanged { .. })
            })
            .await;
        assert_eq!(change.kind, EventKind::LeaderChanged { old: Some(AgentId(1)), new: AgentId(3) });
        let (_, formed) = probe
            .wait_event(Duration::from_secs(5), "FormationChanged", |e| {
                e.mission == mission && matches!(e.kind, EventKind::FormationChanged { .. })
            })
            .await;
        let EventKind::FormationChanged { leader: formed_leader, followers: swapped } = formed.kind else {
            panic!("{formed:?}")
        };
        let mut members = swapped.clone();
        members.sort_unstable();
        assert_eq!(
            (formed.epoch, formed_leader, members),
            (epoch, AgentId(3), vec![AgentId(1), AgentId(2), AgentId(4)]),
            "every other member takes one slot (the nearest, by the Hungarian assignment)"
        );

        let recovered_after = probe.until_in_formation(&swapped, epoch).await - asked;
        let states = probe.states();
        assert!(
            states.iter().any(|(_, s)| s.agent == AgentId(3) && s.epoch == epoch && s.role == Role::Leader),
            "agent 3 leads"
        );
        let worst_right_after = states
            .iter()
            .filter(|(t, s)| s.epoch == epoch && *t >= asked && *t < asked + Duration::from_secs(1))
            .filter_map(|(_, s)| s.formation_error_m)
            .fold(0.0, f64::max);
        let now_worst = states
            .iter()
            .filter(|(t, s)| s.epoch == epoch && *t + Duration::from_secs(1) > Instant::now())
            .filter_map(|(_, s)| s.formation_error_m)
            .fold(0.0, f64::max);
        println!(
            "reform: epoch {epoch}, worst formation error in the first second {worst_right_after:.3} \
            m, every follower under 10 cm for 1 s after {recovered_after:?} (now {now_worst:.3} m)"
        );
        // The coordinator moves the slots over a bounded-speed transition (issue 11), so the
        // followers track a moving target instead of jumping to the new spots (3.5 m off with
        // `--transition-speed-mps 0`, runtime_reform_transition).
        assert!(
            worst_right_after < 0.1,
            "the reform jumped: {worst_right_after:.3} m off the transition's targets in the first second"
        );
        assert!(recovered_after <= Duration::from_secs(15), "back in formation after {recovered_after:?}");
        assert!(now_worst < 0.1, "in formation now: {now_worst:.3} m");

        let status = probe.request(&MissionRequest::Status { mission: Some(mission) }).await;
        let MissionReply::Status(report) = status else { panic!("{status:?}") };
        assert_eq!((report.epoch, report.leader), (epoch, Some(AgentId(3))));

        // A later leader loss re-plans from the new formation: v (level with the leader), not
        // path1's own geometry (1 m above it).
        if let Some(leader) = swarm.agents.get_mut(&3) {
            leader.kill();
        }
        let (_, change) = probe
            .wait_event(Duration::from_secs(5), "re-election", |e| {
                e.mission == mission
                    && matches!(e.kind, EventKind::LeaderChanged { old: Some(AgentId(3)), .. })
            })
            .await;
        assert_eq!(
            change.kind,
            EventKind::LeaderChanged { old: Some(AgentId(3)), new: AgentId(1) },
            "lowest live id leads"
        );
        probe.until_in_formation(&[AgentId(2), AgentId(4)], change.epoch).await;
        let states = probe.states();
        let last = |id: AgentId| {
            states
                .iter()
                .rev()
                .find(|(_, s)| s.agent == id && s.epoch == change.epoch)
                .map(|(_, s)| s.state[2])
                .expect("a state")
        };
        for id in [AgentId(2), AgentId(4)] {
            let dz = last(id) - last(AgentId(1));
            assert!(dz.abs() < 0.2, "follower {id} is {dz:.2} m above the leader: not the v formation");
        }
    });
}
