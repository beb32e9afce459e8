//! The failsafe ladder with real processes (issue 11): an e-stop reaches every agent with the
//! coordinator dead; followers of a frozen leader hold, then land; a waypoint outside the
//! geofence stops the leader at the boundary within one control step; a leader pushed toward
//! its follower makes them stop before their separation is violated.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use integration_tests::{block_on, serial, spec, within, Probe, Proc, Swarm};
use wire::keys::Key;
use wire::{
    AgentId, AgentState, BreachAction, ClockMode, EStop, EStopAction, Event, EventKind, Failsafe,
    FormationSpec, Geofence, Geometry, LandReason, Lifecycle, MissionSpec, Mode, WaypointReference,
};

const DT_S: f64 = 1e-3;

/// A realtime waypoint mission with explicit follower geometries.
fn waypoint_spec(points_m: Vec<[f64; 3]>, cruise_mps: f64, geometries: Vec<Geometry>) -> MissionSpec {
    MissionSpec {
        scenario: "waypoints".into(),
        reference: Some(WaypointReference { points_m, cruise_mps }),
        followers: geometries.len() as u32,
        formation: FormationSpec::Explicit(geometries),
        duration_s: Some(14.0),
        ..spec(0, ClockMode::Realtime, 14.0, 10)
    }
}

fn behind(d_m: f64) -> Geometry {
    Geometry { d_m, rho_rad: 0.0, sigma_rad: 0.0 }
}

fn position(s: &AgentState) -> [f64; 3] {
    [s.state[0], s.state[1], s.state[2]]
}

/// Waits until every agent of `ids` published a state of `mission` in `mode`; the arrival of
/// each one's first such state.
async fn until_all_in(
    probe: &Probe,
    mission: u64,
    ids: &[u32],
    mode: Mode,
    timeout: Duration,
) -> Vec<Instant> {
    within(timeout, &format!("every agent {mode:?}"), async {
        loop {
            let states = probe.states();
            let first: Vec<Option<Instant>> = ids
                .iter()
                .map(|id| {
                    states
                        .iter()
                        .find(|(_, s)| s.mission == mission && s.agent == AgentId(*id) && s.mode == mode)
                        .map(|(t, _)| *t)
                })
                .collect();
            if first.iter().all(Option::is_some) {
                return first.into_iter().flatten().collect();
            }
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    })
    .await
}

#[test]
fn estop_with_the_coordinator_dead_lands_every_agent() {
    let _serial = serial();
    block_on(async {
        // The router is a coordinator of another prefix, so the mission's coordinator can die
        // while the agents stay connected.
        let mut swarm = Swarm::new("estop");
        let router = Proc::spawn(
            "coordinator",
            &[
                "--prefix".into(),
                format!("{}-router", swarm.prefix),
                "--listen".into(),
                swarm.endpoint.clone(),
            ],
        );
        let mut coordinator = Proc::spawn(
            "coordinator",
            &["--prefix".into(), swarm.prefix.to_string(), "--connect".into(), swarm.endpoint.clone()],
        );
        for id in 1..=3 {
            swarm.start_agent(id);
        }
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(3, Duration::from_secs(20)).await;
        let mission = probe.start(spec(2, ClockMode::Realtime, 60.0, 10)).await;
        probe.until_mission_time(mission, 11.0).await;
        coordinator.kill();
        let states = probe.states();
        let t_kill =
            states.iter().filter(|(_, s)| s.mission == mission).map(|(_, s)| s.time_s).fold(0.0, f64::max);
        probe.until_mission_time(mission, t_kill + 1.0).await;
        assert!(
            probe.states().iter().any(|(_, s)| s.time_s > t_kill + 0.5 && s.mode == Mode::Flying),
            "the agents fly on without the coordinator"
        );

        let estop = EStop { agents: None, action: EStopAction::Land };
        let key = Key::estop(&swarm.prefix).to_keyexpr().expect("key");
        let sent = Instant::now();
        probe.session.put(key, wire::encode(&estop)).await.expect("e-stop published");
        let landing = until_all_in(&probe, mission, &[1, 2, 3], Mode::Landing, Duration::from_secs(5)).await;
        let latencies: Vec<Duration> = landing.iter().map(|t| t.saturating_duration_since(sent)).collect();
        let worst = latencies.iter().max().copied().unwrap_or_default();
        println!("e-stop to Landing telemetry: {latencies:?} (worst {worst:?}; target 100 ms)");
        assert!(worst < Duration::from_millis(500), "e-stop took {worst:?}");

        until_all_in(&probe, mission, &[1, 2, 3], Mode::Landed, Duration::from_secs(30)).await;
        for id in 1..=3 {
            let last = probe.states().into_iter().rev().find(|(_, s)| s.agent == AgentId(id)).map(|(_, s)| s);
            let last = last.expect("a state");
            assert_eq!((last.mode, last.state[2]), (Mode::Landed, 0.0), "agent {id} rests on the ground");
        }
        // Events travel apart from states: under load the last one may arrive after the states.
        let reasons = || {
            let events = probe.events.lock().map(|e| e.clone()).unwrap_or_default();
            let estopped = |e: &Event| match e.kind {
                EventKind::Landing { agent, reason: LandReason::EStop } => Some(agent),
                _ => None,
            };
            events.iter().filter_map(|(_, e)| estopped(e)).collect::<BTreeSet<_>>()
        };
        within(Duration::from_secs(10), "every agent says why it lands", async {
            while reasons().len() < 3 {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await;
        assert_eq!(reasons().len(), 3, "every agent says why it lands");
        drop(router);
    });
}

#[test]
fn followers_of_a_frozen_leader_hold_then_land() {
    let _serial = serial();
    block_on(async {
        // The leader announces a 9 s link lease (its own ZENOH_CONFIG; the system's is 1 s,
        // `wire::session`), so the router keeps it, frozen, in the roster: no re-election
        // comes before the followers' land timeout, which is what this test is about.
        let dir = integration_tests::TempDir::new("frozen");
        let config = dir.0.join("long-lease.json5");
        std::fs::write(&config, "{ transport: { link: { tx: { lease: 9000 } } } }").expect("config");
        let mut swarm = Swarm::new("frozen");
        swarm.start_coordinator();
        let args = ["--id", "1", "--prefix", swarm.prefix.as_str(), "--connect", swarm.endpoint.as_str()];
        let env = [("ZENOH_CONFIG", config.as_os_str())];
        swarm.agents.insert(1, Proc::spawn_with_env("agent", &args.map(str::to_owned), &env));
        for id in [2, 3] {
            swarm.start_agent(id);
        }
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(3, Duration::from_secs(20)).await;
        let land_after_ms = 1000;
        let mission = probe
            .start(MissionSpec {
                failsafe: Some(Failsafe { land_after_ms, ..Failsafe::DEFAULT }),
                ..spec(2, ClockMode::Realtime, 40.0, 10)
            })
            .await;
        probe.until_mission_time(mission, 11.0).await;
        let leader = swarm.agents.get(&1).expect("leader process");
        leader.signal("-STOP");
        for id in [2, 3] {
            let agent = AgentId(id);
            let (_, hold) = probe
                .wait_event(Duration::from_secs(5), "follower holds", |e| e.kind == EventKind::Hold(agent))
                .await;
            let (_, land) = probe
                .wait_event(Duration::from_secs(5), "follower lands", |e| {
                    e.kind == EventKind::Landing { agent, reason: LandReason::HoldTimeout }
                })
                .await;
            let held_s = land.time_s - hold.time_s;
            println!("follower {id}: held {held_s:.3} s of mission time, then landed");
            assert!((0.999..1.1).contains(&held_s), "follower {id} held {held_s} s");
        }
        until_all_in(&probe, mission, &[2, 3], Mode::Landed, Duration::from_secs(30)).await;
        leader.signal("-CONT");
    });
}

#[test]
fn a_waypoint_outside_the_geofence_stops_the_leader_at_the_boundary() {
    let _serial = serial();
    block_on(async {
        let swarm = Swarm::start("fence", 2);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(2, Duration::from_secs(20)).await;
        let fence =
            Geofence { min_m: [-3.0, -3.0, -1.0], max_m: [3.0, 3.0, 4.0], on_breach: BreachAction::Hold };
        let points = vec![[0.0, 0.0, 1.0], [5.0, 0.0, 1.0]];
        let mission = probe
            .start(MissionSpec {
                failsafe: Some(Failsafe { geofence: Some(fence), ..Failsafe::DEFAULT }),
                ..waypoint_spec(points.clone(), 1.0, vec![behind(1.0)])
            })
            .await;
        let (_, breach) = probe
            .wait_event(Duration::from_secs(20), "the leader breaches", |e| {
                e.mission == mission && matches!(e.kind, EventKind::GeofenceBreach { agent: AgentId(1), .. })
            })
            .await;
        // The first control step whose reference is outside the box: the leader stops in it
        // at the latest (earlier if its braking point, 0.3 s ahead, leaves first).
        let reference = sim::Scenario::waypoints(&points, 1.0).expect("reference").reference;
        let k_out = (0..20_000u64).find(|k| reference.sample(*k as f64 * DT_S).p[0] > 3.0).expect("leaves");
        let t_out = k_out as f64 * DT_S;
        println!("breach event at t = {} s, the reference leaves at {t_out} s", breach.time_s);
        assert!(
            breach.time_s <= t_out + 1e-9 && breach.time_s > t_out - 0.5,
            "breach at {} s, the reference left at {t_out} s",
            breach.time_s
        );
        assert!(matches!(breach.kind, EventKind::GeofenceBreach { position_m: [3.0, _, _], .. }));
        probe.until_mission_time(mission, 13.0).await;
        let mut farthest = 0.0_f64;
        for (_, s) in probe.states().iter().filter(|(_, s)| s.mission == mission) {
            let p = position(s);
            for ((lo, hi), x) in fence.min_m.iter().zip(&fence.max_m).zip(p.iter()) {
                farthest = farthest.max(lo - x).max(x - hi);
            }
        }
        println!("farthest beyond the fence: {farthest:.4} m");
        assert!(farthest <= 0.1, "an agent was {farthest} m beyond the fence");
        let leader_hold = probe.states().iter().any(|(_, s)| s.agent == AgentId(1) && s.mode == Mode::Hold);
        assert!(leader_hold, "the leader holds at the boundary");
    });
}

#[test]
fn a_breach_with_on_breach_abort_lands_every_member_and_aborts_the_mission() {
    let _serial = serial();
    block_on(async {
        let swarm = Swarm::start("fence-abort", 3);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(3, Duration::from_secs(20)).await;
        let fence =
            Geofence { min_m: [-3.0, -3.0, -1.0], max_m: [3.0, 3.0, 4.0], on_breach: BreachAction::Abort };
        let mission = probe
            .start(MissionSpec {
                failsafe: Some(Failsafe { geofence: Some(fence), ..Failsafe::DEFAULT }),
                ..waypoint_spec(vec![[0.0, 0.0, 1.0], [5.0, 0.0, 1.0]], 1.0, vec![behind(1.0), behind(2.0)])
            })
            .await;
        probe.wait_lifecycle(mission, Lifecycle::Aborted, Duration::from_secs(30)).await;
        until_all_in(&probe, mission, &[1, 2, 3], Mode::Landed, Duration::from_secs(30)).await;
        let events = probe.events.lock().map(|e| e.clone()).unwrap_or_default();
        let reason = |id: u32| {
            events.iter().find_map(|(_, e)| match e.kind {
                EventKind::Landing { agent, reason } if agent == AgentId(id) && e.mission == mission => {
                    Some(reason)
                }
                _ => None,
            })
        };
        let reasons = [reason(1), reason(2), reason(3)];
        println!("landing reasons: {reasons:?}");
        assert_eq!(reasons[0], Some(LandReason::Geofence), "the leader lands for its breach");
        assert_eq!(reasons[1..], [Some(LandReason::EStop); 2], "the coordinator lands the others");
    });
}

#[test]
fn a_leader_pushed_toward_its_follower_stops_them_before_the_separation_is_violated() {
    let _serial = serial();
    block_on(async {
        let swarm = Swarm::start("separation", 2);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(2, Duration::from_secs(20)).await;
        // The leader hovers at x = 1 by t = 20 s, when the leader-only circumstance pushes it
        // with 4 N along -x for 0.25 s (its first pulse, sim::scenario::LEADER_ONLY_PULSE_TIMES_S),
        // toward its follower 0.6 m behind.
        let mission = probe
            .start(MissionSpec {
                circumstance: "leader-only".into(),
                duration_s: Some(24.0),
                ..waypoint_spec(vec![[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]], 0.5, vec![behind(0.6)])
            })
            .await;
        let (_, first) = probe
            .wait_event(Duration::from_secs(45), "a separation event", |e| {
                e.mission == mission && matches!(e.kind, EventKind::SeparationViolation { .. })
            })
            .await;
        probe.until_mission_time(mission, first.time_s + 2.0).await;
        let states = probe.states();
        let track = |id: u32| -> Vec<(f64, [f64; 3])> {
            states
                .iter()
                .filter(|(_, s)| s.mission == mission && s.agent == AgentId(id) && s.step % 10 == 0)
                .map(|(_, s)| (s.time_s, position(s)))
                .collect()
        };
        let (leader, follower) = (track(1), track(2));
        let min_m = Failsafe::DEFAULT.min_separation_m;
        let violated = leader.iter().find_map(|(t, p)| {
            let q = follower.iter().find(|(u, _)| (u - t).abs() < 1e-9)?.1;
            let d = ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt();
            (d < min_m).then_some((*t, d))
        });
        let closest = leader
            .iter()
            .filter_map(|(t, p)| {
                let q = follower.iter().find(|(u, _)| (u - t).abs() < 1e-9)?.1;
                Some(((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt())
            })
            .fold(f64::INFINITY, f64::min);
        println!(
            "separation event at t = {} s ({:?}); closest {closest:.3} m; violated {violated:?}",
            first.time_s, first.kind
        );
        if let Some((t, d)) = violated {
            assert!(
                first.time_s < t,
                "the event ({} s) came after the violation ({d} m at {t} s)",
                first.time_s
            );
        }
        assert!(
            states.iter().any(|(_, s)| s.mode == Mode::Hold && s.time_s >= first.time_s),
            "someone holds after the event"
        );
    });
}
