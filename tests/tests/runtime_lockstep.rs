//! (b) A lockstep run equals the offline runner with a one-step communication delay and the
//! same exchange period, bit for bit: every published sample's step and all 12 state
//! components are `==` the offline run's, whatever the coordinator's tick window (the default
//! 1000 steps, and 7, which ends windows between exchanges), also across a mesh of two routers.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use integration_tests::lockstep::{assert_equals_offline, offline, Flight, Track, HINF_NOMINAL};
use integration_tests::{block_on, last_published_step, serial, spec, Probe, Proc, Swarm};
use sim::{Circumstance, ControllerKind};
use wire::{
    AgentId, ClockMode, EventKind, FormationSpec, Lifecycle, MissionReply, MissionRequest, Mode, Role,
};

/// Every agent published exactly the offline run's exchange steps, each with the offline state.
fn check(probe: &Probe, mission: u64, expected: &[Track]) {
    assert_equals_offline(probe.states().iter().map(|(_, s)| s), mission, expected);
}

fn fly_and_compare(flight: Flight, window: Option<&str>, runs: &[(f64, u32)]) {
    block_on(async {
        let mut swarm = Swarm::new("lockstep");
        swarm.start_coordinator_with(&window.map_or(Vec::new(), |w| vec!["--lockstep-window-steps", w]));
        for id in 1..=4 {
            swarm.start_agent(id);
        }
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        for &(duration_s, every) in runs {
            let mut mission_spec = spec(3, ClockMode::Lockstep, duration_s, every);
            mission_spec.controller = flight.controller.to_string();
            mission_spec.circumstance = flight.circumstance.to_string();
            let mission = probe.start(mission_spec).await;
            probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(60)).await;
            probe.until_published(mission, &[1, 2, 3, 4], last_published_step(duration_s, every)).await;
            check(&probe, mission, &offline(flight, 3, duration_s, u64::from(every)));
        }
    });
}

#[test]
fn lockstep_equals_offline_with_one_step_delay() {
    let _serial = serial();
    fly_and_compare(HINF_NOMINAL, None, &[(3.0, 10), (1.0, 1)]);
}

/// hinf-i carries an observer state across steps; under +30 % mass it is busy from the start.
#[test]
fn lockstep_equals_offline_for_hinf_i_under_model_error() {
    let _serial = serial();
    let flight = Flight { controller: ControllerKind::HinfI, circumstance: Circumstance::Plus30 };
    fly_and_compare(flight, None, &[(2.0, 10)]);
}

#[test]
fn lockstep_equals_offline_with_windows_ending_between_exchanges() {
    let _serial = serial();
    fly_and_compare(HINF_NOMINAL, Some("7"), &[(1.0, 10)]);
}

/// A routed mesh (issue 12): the coordinator's router and a second router (`swarm router`,
/// connected to the first), the leader and one follower on the first, two followers and the
/// recording probe on the second. Ticks, acks and the leader's states cross between the
/// routers, and the run still equals the offline one bit for bit: the ordering lockstep relies
/// on (a follower waits for exactly the sample of its step, whatever route it takes) holds for
/// more than one router.
#[test]
fn lockstep_equals_offline_across_a_mesh_of_two_routers() {
    let _serial = serial();
    block_on(async {
        let mut swarm = Swarm::new("lockstep-mesh");
        swarm.start_coordinator();
        let second = format!("tcp/127.0.0.1:{}", integration_tests::free_port());
        let _router = Proc::spawn(
            "swarm",
            &["router", "--listen", second.as_str(), "--connect", swarm.endpoint.as_str()].map(String::from),
        );
        for id in 1..=4u32 {
            let router = if id % 2 == 1 { swarm.endpoint.clone() } else { second.clone() };
            let args = wire::launch::agent_args(wire::AgentId(id), &swarm.prefix, &router);
            swarm.agents.insert(id, Proc::spawn("agent", &args));
        }
        let config = wire::session::client_config(std::slice::from_ref(&second)).expect("client config");
        let probe = Probe::connect_with(config, &swarm.prefix).await;
        probe.wait_roster(4, Duration::from_secs(30)).await;
        let (duration_s, every) = (3.0, 10);
        let mission = probe.start(spec(3, ClockMode::Lockstep, duration_s, every)).await;
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(60)).await;
        probe.until_published(mission, &[1, 2, 3, 4], last_published_step(duration_s, every)).await;
        check(&probe, mission, &offline(HINF_NOMINAL, 3, duration_s, u64::from(every)));
    });
}

/// (b') Killing the leader mid-lockstep: a new leader takes over, the followers waiting for the
/// lost leader's next sample take their new assignment at once (no wait timeout: their health
/// reports no missed deadline), and the run completes in formation.
#[test]
fn killing_the_leader_mid_lockstep_hands_over_without_stalling() {
    let _serial = serial();
    block_on(async {
        let mut swarm = Swarm::start("lockstep-kill", 4);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let duration_s = 300.0;
        let mission = probe.start(spec(3, ClockMode::Lockstep, duration_s, 10)).await;
        probe.wait_lifecycle(mission, Lifecycle::Running, Duration::from_secs(20)).await;
        probe.until_mission_time(mission, 5.0).await;
        if let Some(leader) = swarm.agents.get_mut(&1) {
            leader.kill();
        }
        let killed = Instant::now();
        let (_, change) = probe
            .wait_event(Duration::from_secs(5), "a new leader", |e| {
                e.mission == mission && matches!(e.kind, EventKind::LeaderChanged { old: Some(_), .. })
            })
            .await;
        assert_eq!(change.kind, EventKind::LeaderChanged { old: Some(AgentId(1)), new: AgentId(2) });
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(120)).await;
        let completed_after = killed.elapsed();
        probe.until_published(mission, &[2, 3, 4], last_published_step(duration_s, 10)).await;
        let states = probe.states();
        let mine = |id: u32| {
            states.iter().map(|(_, s)| s).filter(move |s| s.mission == mission && s.agent == AgentId(id))
        };
        let killed_at_s = mine(1).map(|s| s.time_s).fold(0.0, f64::max);
        assert!(
            killed_at_s < duration_s - 10.0,
            "the leader was killed mid-run (last state at {killed_at_s} s)"
        );
        assert!(
            mine(2).any(|s| s.role == Role::Leader && s.epoch == change.epoch && s.mode == Mode::Flying),
            "agent 2 leads"
        );
        for id in [3u32, 4] {
            let last_s = mine(id).filter(|s| s.epoch == change.epoch).map(|s| s.time_s).fold(0.0, f64::max);
            let worst = mine(id)
                .filter(|s| s.epoch == change.epoch && s.time_s >= last_s - 10.0)
                .filter_map(|s| s.formation_error_m)
                .fold(0.0, f64::max);
            assert!(worst < 0.1, "follower {id}: {worst} m over the last 10 s");
            let missed = mine(id).map(|s| s.health.missed_deadlines).max().unwrap_or(0);
            assert_eq!(missed, 0, "follower {id} timed out waiting for a leader sample");
        }
        println!("leader killed at t = {killed_at_s:.1} s of {duration_s} s; the run completed {completed_after:?} later");
    });
}

/// One lockstep run whose leader leaves: every follower state by `(agent, step)`, the step of
/// each agent's first state of the new epoch, and the leader change.
struct Leaving {
    states: BTreeMap<(u32, u64), [f64; 12]>,
    took_epoch_at: BTreeMap<u32, u64>,
    change: EventKind,
}

/// A lockstep run whose leader leaves after step `leave_after`.
fn run_with_leader_leaving(leave_after: u64) -> Leaving {
    block_on(async {
        let mut swarm = Swarm::new("lockstep-leave");
        swarm.start_coordinator();
        let leave = leave_after.to_string();
        swarm.start_agent_with(1, &["--exit-after-step", &leave]);
        for id in 2..=4 {
            swarm.start_agent(id);
        }
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let duration_s = 40.0;
        let mission = probe.start(spec(3, ClockMode::Lockstep, duration_s, 10)).await;
        let (_, change) = probe
            .wait_event(Duration::from_secs(30), "a new leader", |e| {
                e.mission == mission && matches!(e.kind, EventKind::LeaderChanged { old: Some(_), .. })
            })
            .await;
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(60)).await;
        probe.until_published(mission, &[2, 3, 4], last_published_step(duration_s, 10)).await;
        let states: Vec<_> = probe
            .states()
            .into_iter()
            .map(|(_, s)| s)
            .filter(|s| s.mission == mission && s.mode == Mode::Flying && s.agent != AgentId(1))
            .collect();
        let mut took_epoch_at = BTreeMap::new();
        for s in states.iter().filter(|s| s.epoch == change.epoch) {
            let first = took_epoch_at.entry(s.agent.get()).or_insert(s.step);
            *first = (*first).min(s.step);
        }
        Leaving {
            states: states.iter().map(|s| ((s.agent.get(), s.step), s.state)).collect(),
            took_epoch_at,
            change: change.kind,
        }
    })
}

/// (b'') A lockstep run with a leader change is deterministic: the leader leaves after a
/// fixed step (between two exchanges), twice, and every follower state of both runs, before
/// and after the hand-over, is bit-identical.
#[test]
fn a_lockstep_leader_change_is_deterministic() {
    let _serial = serial();
    let one = run_with_leader_leaving(20_005);
    let two = run_with_leader_leaving(20_005);
    assert_eq!(one.change, EventKind::LeaderChanged { old: Some(AgentId(1)), new: AgentId(2) });
    assert_eq!(two.change, one.change);
    // The leader's last sample is of step 20000, so every follower needs the new leader from
    // step 20011 on and takes the epoch there; its first exchange state in it is of 20020.
    let at = BTreeMap::from([(2, 20_020), (3, 20_020), (4, 20_020)]);
    assert_eq!(one.took_epoch_at, at, "the first run's first states of the new epoch");
    assert_eq!(two.took_epoch_at, at, "the second run's first states of the new epoch");
    let (first, second) = (&one.states, &two.states);
    assert_eq!(first.len(), 3 * 4000, "three agents published every exchange step of 40 s");
    assert_eq!(second.len(), first.len(), "both runs published the same steps");
    let differing: Vec<_> =
        first.iter().filter(|(key, state)| second.get(key) != Some(state)).map(|(key, _)| *key).collect();
    assert!(
        differing.is_empty(),
        "{} samples differ between the runs, first {:?}",
        differing.len(),
        differing.first()
    );
    for id in [3u32, 4] {
        let last = first.range((id, 0)..(id + 1, 0)).last().map(|(_, s)| *s).expect("follower states");
        assert!(last.iter().all(|x| x.is_finite()), "follower {id} flew to the end");
    }
}

/// (b''') A reform in lockstep (new shape and new leader) takes effect between two tick
/// windows: every agent's first state of the new epoch is at the same step, the first of a
/// window, and the run completes in the new formation.
#[test]
fn a_lockstep_reform_takes_effect_between_windows() {
    let _serial = serial();
    block_on(async {
        let swarm = Swarm::start("lockstep-reform", 4);
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(20)).await;
        let duration_s = 300.0;
        let mission = probe.start(spec(3, ClockMode::Lockstep, duration_s, 10)).await;
        probe.wait_lifecycle(mission, Lifecycle::Running, Duration::from_secs(20)).await;
        probe.until_mission_time(mission, 5.0).await;
        let v = FormationSpec::Shape { name: "v".into(), spacing_m: 2.0 };
        let MissionReply::Reformed { epoch, leader, .. } = probe
            .request(&MissionRequest::Reform { mission, formation: Some(v), leader: Some(AgentId(3)) })
            .await
        else {
            panic!("reform refused")
        };
        assert_eq!(leader, AgentId(3));
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(120)).await;
        probe.until_published(mission, &[1, 2, 3, 4], last_published_step(duration_s, 10)).await;
        let states = probe.states();
        let firsts: Vec<u64> = (1..=4u32)
            .map(|id| {
                states
                    .iter()
                    .map(|(_, s)| s)
                    .filter(|s| {
                        s.mission == mission
                            && s.agent == AgentId(id)
                            && s.epoch == epoch
                            && s.mode == Mode::Flying
                    })
                    .map(|s| s.step)
                    .min()
                    .expect("states of the new epoch")
            })
            .collect();
        assert!(firsts.iter().all(|k| *k == firsts[0]), "agents switched at different steps: {firsts:?}");
        assert_eq!(firsts[0] % 1000, 0, "the switch is at the first step of a window");
        for id in [1u32, 2, 4] {
            let worst = states
                .iter()
                .map(|(_, s)| s)
                .filter(|s| {
                    s.mission == mission && s.agent == AgentId(id) && s.epoch == epoch && s.time_s >= 290.0
                })
                .filter_map(|s| s.formation_error_m)
                .fold(f64::NAN, f64::max);
            assert!(worst < 0.1, "follower {id}: {worst} m at the end");
        }
        println!("reform took effect at step {}", firsts[0]);
    });
}

/// (b'''') Coordinator loss mid-lockstep (issue 11): the coordinator runs as a client of a
/// separate router, is SIGKILLed mid-mission and restarted. The agents wait for the next tick
/// and repeat their last state meanwhile; the new coordinator adopts the mission from those
/// states and the assignments the agents tell it, resumes the clock where they stand, and the
/// mission completes: every exchange step published (repeats only of identical states) and
/// bit for bit the offline run.
#[test]
fn a_restarted_coordinator_resumes_a_lockstep_mission_and_it_still_equals_offline() {
    let _serial = serial();
    block_on(async {
        let mut swarm = Swarm::new("lockstep-restart");
        let _router =
            Proc::spawn("swarm", &["router", "--listen", swarm.endpoint.as_str()].map(String::from));
        let coordinator = |swarm: &Swarm| {
            let args = ["--prefix", swarm.prefix.as_str(), "--connect", swarm.endpoint.as_str()];
            Proc::spawn("coordinator", &args.map(String::from))
        };
        swarm.coordinator = Some(coordinator(&swarm));
        for id in 1..=4 {
            swarm.start_agent(id);
        }
        let probe = Probe::connect(&swarm).await;
        probe.wait_roster(4, Duration::from_secs(30)).await;
        let (duration_s, every) = (60.0, 10);
        let mission = probe.start(spec(3, ClockMode::Lockstep, duration_s, every)).await;
        probe.until_mission_time(mission, 10.0).await;
        if let Some(mut c) = swarm.coordinator.take() {
            c.kill();
        }
        let killed_at_s = probe.states().iter().map(|(_, s)| s.time_s).fold(0.0, f64::max);
        assert!(killed_at_s < duration_s - 5.0, "killed mid-mission (t = {killed_at_s} s)");
        // The agents wait for a tick and say where they stand: repeated states, no progress.
        let waiting = Instant::now();
        loop {
            let states = probe.states();
            let repeated = |id: u32| {
                let mine: Vec<_> =
                    states.iter().filter(|(t, s)| *t > waiting && s.agent == AgentId(id)).collect();
                let [.., (t0, a), (t1, b)] = mine.as_slice() else { return false };
                (a.mission, a.step, a.state) == (b.mission, b.step, b.state)
                    && *t1 > *t0 + Duration::from_millis(100)
            };
            if (1..=4).all(repeated) {
                break;
            }
            assert!(waiting.elapsed() < Duration::from_secs(10), "waiting agents repeat their last state");
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        swarm.coordinator = Some(coordinator(&swarm));
        probe.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(90)).await;
        probe.until_published(mission, &[1, 2, 3, 4], last_published_step(duration_s, every)).await;
        let MissionReply::Status(report) = probe.request(&MissionRequest::Status { mission: None }).await
        else {
            panic!("no status")
        };
        assert_eq!((report.mission, report.lifecycle), (mission, Lifecycle::Completed));
        check(&probe, mission, &offline(HINF_NOMINAL, 3, duration_s, u64::from(every)));
        println!("lockstep mission {mission}: coordinator killed at t = {killed_at_s:.1} s, adopted, equal to offline");
    });
}
