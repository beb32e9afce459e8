//! Adoption with the members' assignments, and readmission of a returning follower.

use super::*;

/// A mission flown by an old coordinator: its number, epoch and the assignments it made.
fn flown(followers: u32, clock: ClockMode) -> (u64, u64, Vec<Assignment>) {
    let mut old = Harness::new(followers + 1, config());
    let (reply, actions) = old.ask(MissionRequest::Start(spec(followers, clock)));
    let MissionReply::Accepted { mission, epoch, .. } = reply else { panic!("{reply:?}") };
    (mission, epoch, assignments(&actions))
}

/// A restarted coordinator with agents `1..=n`, 60 s after the old one started.
fn restarted(n: u32) -> (Core, Instant) {
    let now = Instant::now();
    let mut core = Core::new(config(), now, T0_MS + 60_000);
    for id in 1..=n {
        core.handle_presence(now, AgentId(id), true);
    }
    (core, now)
}

fn drain(core: &mut Core) -> Vec<Action> {
    std::iter::from_fn(|| core.poll_action()).collect()
}

fn asked(actions: &[Action]) -> Vec<AgentId> {
    actions.iter().filter_map(|a| if let Action::Ask(id) = a { Some(*id) } else { None }).collect()
}

/// Every member reports a flying state of `step`, at `now` and after the settle time; the
/// actions of the second round (the asks).
fn report(core: &mut Core, now: Instant, assigned: &[Assignment], step: u64) -> Vec<Action> {
    for at in [now, now + ADOPT_SETTLE] {
        for a in assigned {
            core.handle_state(at, &state(a.agent.get(), a.mission, a.epoch, Mode::Flying, a.role, step));
        }
    }
    drain(core)
}

#[test]
fn a_restarted_coordinator_asks_every_member_and_adopts_the_plan_their_assignments_make() {
    let (mission, epoch, assigned) = flown(2, ClockMode::Realtime);
    let (mut core, now) = restarted(3);
    let actions = report(&mut core, now, &assigned, 8000);
    assert_eq!(asked(&actions), vec![AgentId(1), AgentId(2), AgentId(3)]);
    assert!(core.mission().is_none(), "not before the answers");
    let later = now + ADOPT_SETTLE;
    for a in &assigned[..2] {
        core.handle_current(later, a.clone());
    }
    // An answer of another epoch or a non-member changes nothing.
    core.handle_current(later, Assignment { epoch: epoch + 1, ..assigned[2].clone() });
    core.handle_current(later, Assignment { agent: AgentId(9), ..assigned[2].clone() });
    assert!(core.mission().is_none(), "agent 3 has not answered");
    core.handle_current(later, assigned[2].clone());
    let actions = drain(&mut core);
    assert_eq!(events(&actions), vec![EventKind::MissionState(Lifecycle::Running)]);
    let m = core.mission().expect("adopted");
    assert!(m.plan.is_some(), "with its plan");
    assert_eq!((m.id, m.epoch, m.clock()), (mission, epoch, ClockMode::Realtime));
    for a in &assigned {
        let again = m.assignment(a.agent).expect("a member");
        assert_eq!(again, *a, "the adopted plan assigns what the old coordinator did");
    }
    // It can be reformed: a new leader and a new formation, under a new epoch.
    let ring = FormationSpec::Shape { name: "line".into(), spacing_m: 2.0 };
    let at = later + STARTUP;
    core.handle_request(
        at,
        1,
        Ok(MissionRequest::Reform { mission, formation: Some(ring), leader: Some(AgentId(3)) }),
    );
    let actions = drain(&mut core);
    let Some(MissionReply::Reformed { epoch: reformed, leader, .. }) = Harness::reply(&actions, 1) else {
        panic!("{actions:?}")
    };
    assert_eq!(leader, AgentId(3));
    assert!(reformed > epoch);
    let a = assignments(&actions);
    assert_eq!(a.len(), 3);
    assert!(a.iter().all(|a| a.epoch == reformed && a.leader == AgentId(3)), "{a:?}");
}

#[test]
fn members_that_do_not_answer_leave_the_mission_adopted_without_a_plan() {
    let (mission, _, assigned) = flown(1, ClockMode::Realtime);
    let (mut core, now) = restarted(2);
    report(&mut core, now, &assigned, 8000);
    core.handle_current(now + ADOPT_SETTLE, assigned[0].clone());
    core.handle_timeout(now + ADOPT_SETTLE + ADOPT_ASK_TIMEOUT - Duration::from_millis(1));
    assert!(core.mission().is_none());
    core.handle_timeout(now + ADOPT_SETTLE + ADOPT_ASK_TIMEOUT);
    let m = core.mission().expect("adopted");
    assert_eq!((m.id, m.lifecycle, m.plan.is_none()), (mission, Lifecycle::Running, true));
}

#[test]
fn an_adopted_lockstep_mission_ticks_on_from_the_newest_reported_step_and_completes() {
    let (mission, _, assigned) = flown(2, ClockMode::Lockstep);
    let (mut core, now) = restarted(3);
    // The old coordinator died with tick 1999 in flight: the members computed it and repeat
    // their last exchange state (step 1990) while they wait.
    report(&mut core, now, &assigned, 1990);
    for a in &assigned {
        core.handle_current(now + ADOPT_SETTLE, a.clone());
    }
    let actions = drain(&mut core);
    assert_eq!(core.mission().map(Mission::clock), Some(ClockMode::Lockstep));
    assert_eq!(ticks(&actions), vec![1990], "the clock resumes where the members stand");
    for (step, next) in [(1990, Some(2990)), (2990, Some(2999)), (2999, None)] {
        for agent in 1..=3 {
            core.handle_ack(now + ADOPT_SETTLE, TickAck { mission, agent: AgentId(agent), step });
        }
        let actions = drain(&mut core);
        assert_eq!(ticks(&actions).first().copied(), next, "after {step}");
    }
    assert_eq!(core.mission().map(|m| m.lifecycle), Some(Lifecycle::Completed));
}

#[test]
fn a_dropped_follower_that_comes_back_takes_its_free_slot_and_nobody_else_moves() {
    let mut h = Harness::new(4, config());
    let mission = h.running(3, ClockMode::Realtime);
    h.actions();
    let first: Vec<Assignment> =
        (2..=4).filter_map(|id| h.core.mission().and_then(|m| m.assignment(AgentId(id)))).collect();
    h.core.handle_presence(h.now, AgentId(3), false);
    h.core.handle_presence(h.now, AgentId(3), true);
    h.actions();
    // It reports the epoch it was dropped in (the current one: a follower's loss makes none).
    h.core.handle_state(h.now, &state(3, mission, 1, Mode::Hold, Role::Follower, 6000));
    let actions = h.actions();
    let changed = events(&actions);
    let [EventKind::FormationChanged { followers, .. }] = changed.as_slice() else { panic!("{actions:?}") };
    assert_eq!(followers, &vec![AgentId(2), AgentId(4), AgentId(3)], "the last follower");
    let a = assignments(&actions);
    assert_eq!(a.len(), 4);
    assert!(a.iter().all(|a| a.epoch == 2));
    let m = h.core.mission().expect("running");
    let slot = |id: u32| m.geometries[m.followers.iter().position(|f| *f == AgentId(id)).expect("member")];
    let was = |id: u32| first.iter().find(|a| a.agent == AgentId(id)).and_then(|a| a.geometry);
    for id in [2, 3, 4] {
        assert_eq!(Some(slot(id)), was(id), "agent {id} keeps its slot");
    }
}

#[test]
fn the_free_slot_is_the_one_no_member_holds_or_the_formation_is_laid_out_again() {
    let g = |d_m: f64| wire::Geometry { d_m, rho_rad: 0.0, sigma_rad: 0.0 };
    assert_eq!(
        epochs::free_slot(&[g(1.0), g(3.0)], vec![g(1.0), g(2.0), g(3.0)]),
        vec![g(1.0), g(3.0), g(2.0)]
    );
    // A held slot the new layout does not have: the new layout, in order.
    assert_eq!(
        epochs::free_slot(&[g(1.5), g(3.0)], vec![g(1.0), g(2.0), g(3.0)]),
        vec![g(1.0), g(2.0), g(3.0)]
    );
}
