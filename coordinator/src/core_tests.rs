//! The coordinator core, transition by transition: events and `now` in, actions out.

use super::*;
use crate::transition;
use wire::WaypointReference;

const T0_MS: u64 = 1_700_000_000_000;

fn config() -> Config {
    Config { window_steps: 1000, transition_speed_mps: transition::TRANSITION_SPEED_MPS }
}

fn spec(followers: u32, clock: ClockMode) -> MissionSpec {
    MissionSpec {
        scenario: "path1".into(),
        controller: "hinf".into(),
        gamma: None,
        formation: FormationSpec::Shape { name: "v".into(), spacing_m: 2.0 },
        followers,
        leader: None,
        clock,
        duration_s: Some(3.0),
        circumstance: "nominal".into(),
        publish_every_steps: 10,
        reference: None::<WaypointReference>,
        weights: None,
        hinf_gains: None,
        ibs_gains: None,
        failsafe: None,
        observer_rad_s: None,
    }
}

fn state(agent: u32, mission: u64, epoch: u64, mode: Mode, role: Role, step: u64) -> AgentState {
    let mut s = AgentState { mode, role, epoch, ..AgentState::at_rest(AgentId(agent), mission, step) };
    s.time_s = step as f64 * DT_S;
    s.state[0] = agent as f64 * 2.0;
    s.state[2] = 1.0;
    s
}

/// A core with agents `1..=n` joined, past its startup window.
struct Harness {
    core: Core,
    now: Instant,
    next_request: RequestId,
}

impl Harness {
    fn new(n: u32, config: Config) -> Self {
        let now = Instant::now();
        let mut core = Core::new(config, now, T0_MS);
        for id in 1..=n {
            core.handle_presence(now, AgentId(id), true);
        }
        let mut h = Self { core, now, next_request: 0 };
        h.advance(STARTUP);
        h.actions();
        h
    }

    fn advance(&mut self, d: Duration) {
        self.now += d;
        self.core.handle_timeout(self.now);
    }

    fn actions(&mut self) -> Vec<Action> {
        std::iter::from_fn(|| self.core.poll_action()).collect()
    }

    fn request(&mut self, r: MissionRequest) -> RequestId {
        self.next_request += 1;
        self.core.handle_request(self.now, self.next_request, Ok(r));
        self.next_request
    }

    /// The reply to `id` among `actions`.
    fn reply(actions: &[Action], id: RequestId) -> Option<MissionReply> {
        actions.iter().find_map(|a| match a {
            Action::Reply { request, reply } if *request == id => Some(reply.clone()),
            _ => None,
        })
    }

    fn ask(&mut self, r: MissionRequest) -> (MissionReply, Vec<Action>) {
        let id = self.request(r);
        let actions = self.actions();
        (Self::reply(&actions, id).expect("answered at once"), actions)
    }

    /// Starts a mission and brings every member to `Running`; the mission's number.
    fn running(&mut self, followers: u32, clock: ClockMode) -> u64 {
        let (reply, _) = self.ask(MissionRequest::Start(spec(followers, clock)));
        let MissionReply::Accepted { mission, epoch, .. } = reply else { panic!("{reply:?}") };
        for id in 1..=followers + 1 {
            let role = if id == 1 { Role::Leader } else { Role::Follower };
            self.core.handle_state(self.now, &state(id, mission, epoch, Mode::Waiting, role, 0));
        }
        mission
    }

    fn status(&mut self) -> StatusReport {
        match self.ask(MissionRequest::Status { mission: None }).0 {
            MissionReply::Status(r) => r,
            other => panic!("{other:?}"),
        }
    }
}

fn events(actions: &[Action]) -> Vec<EventKind> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Event(e) => Some(e.kind.clone()),
            _ => None,
        })
        .collect()
}

fn assignments(actions: &[Action]) -> Vec<Assignment> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Assign(a) => Some((**a).clone()),
            _ => None,
        })
        .collect()
}

fn ticks(actions: &[Action]) -> Vec<u64> {
    actions
        .iter()
        .filter_map(|a| match a {
            Action::Tick(t) => Some(t.step),
            _ => None,
        })
        .collect()
}

#[test]
fn a_join_is_announced_once_and_a_loss_once() {
    let now = Instant::now();
    let mut core = Core::new(config(), now, T0_MS);
    core.handle_presence(now, AgentId(3), true);
    core.handle_presence(now, AgentId(3), true);
    core.handle_presence(now, AgentId(3), false);
    core.handle_presence(now, AgentId(3), false);
    let kinds: Vec<EventKind> = std::iter::from_fn(|| core.poll_action())
        .filter_map(|a| if let Action::Event(e) = a { Some(e.kind) } else { None })
        .collect();
    assert_eq!(kinds, vec![EventKind::AgentJoined(AgentId(3)), EventKind::AgentLost(AgentId(3))]);
}

#[test]
fn a_start_assigns_every_member_and_runs_once_all_are_waiting() {
    let mut h = Harness::new(4, config());
    let (reply, actions) = h.ask(MissionRequest::Start(spec(3, ClockMode::Realtime)));
    let MissionReply::Accepted { mission, epoch, leader } = reply else { panic!("{reply:?}") };
    assert_eq!(leader, AgentId(1));
    assert!(mission >= T0_MS + STARTUP.as_millis() as u64, "numbers follow the wall clock");
    assert_eq!(
        events(&actions),
        vec![
            EventKind::MissionState(Lifecycle::Created),
            EventKind::LeaderChanged { old: None, new: AgentId(1) },
            EventKind::MissionState(Lifecycle::Assigning),
        ]
    );
    let a = assignments(&actions);
    assert_eq!(a.iter().map(|a| a.agent.get()).collect::<Vec<_>>(), vec![1, 2, 3, 4]);
    assert!(a.iter().all(|a| a.transition.is_none() && a.epoch == epoch));
    for id in 1..=3 {
        h.core.handle_state(h.now, &state(id, mission, epoch, Mode::Waiting, Role::Follower, 0));
    }
    assert!(events(&h.actions()).is_empty(), "agent 4 has not reported");
    // Another start while this one is active (the same one again is a retry: its answer).
    let (again, _) = h.ask(MissionRequest::Start(spec(2, ClockMode::Realtime)));
    assert!(matches!(again, MissionReply::Refused { reason } if reason.contains("stop it first")));
    h.core.handle_state(h.now, &state(4, mission, epoch, Mode::Waiting, Role::Follower, 0));
    assert_eq!(events(&h.actions()), vec![EventKind::MissionState(Lifecycle::Running)]);
}

#[test]
fn unconfirmed_assignments_are_re_sent_and_a_silent_agent_aborts_the_mission() {
    let mut h = Harness::new(2, config());
    let (reply, _) = h.ask(MissionRequest::Start(spec(1, ClockMode::Realtime)));
    let MissionReply::Accepted { mission, epoch, .. } = reply else { panic!("{reply:?}") };
    h.core.handle_state(h.now, &state(1, mission, epoch, Mode::Waiting, Role::Leader, 0));
    h.advance(RESEND + Duration::from_millis(1));
    let resent = assignments(&h.actions());
    assert_eq!(resent.iter().map(|a| a.agent).collect::<Vec<_>>(), vec![AgentId(2)], "only the silent one");
    h.advance(ASSIGN_TIMEOUT);
    assert!(events(&h.actions()).contains(&EventKind::MissionState(Lifecycle::Aborted)));
}

#[test]
fn lockstep_ticks_advance_on_every_ack_and_the_last_completes_with_metrics() {
    let mut h = Harness::new(2, config());
    let mission = h.running(1, ClockMode::Lockstep);
    assert_eq!(ticks(&h.actions()), vec![999]);
    h.core.handle_ack(h.now, TickAck { mission, agent: AgentId(1), step: 999 });
    assert!(ticks(&h.actions()).is_empty(), "agent 2 has not acknowledged");
    h.core.handle_ack(h.now, TickAck { mission, agent: AgentId(2), step: 998 });
    assert!(ticks(&h.actions()).is_empty(), "an ack of another step does not count");
    h.core.handle_ack(h.now, TickAck { mission, agent: AgentId(2), step: 999 });
    assert_eq!(ticks(&h.actions()), vec![1999]);
    h.advance(TICK_RESEND + Duration::from_millis(1));
    assert_eq!(ticks(&h.actions()), vec![1999], "a lost tick is re-sent");
    for step in [1999, 2999] {
        for agent in [1, 2] {
            h.core.handle_ack(h.now, TickAck { mission, agent: AgentId(agent), step });
        }
    }
    let kinds = events(&h.actions());
    assert_eq!(kinds[0], EventKind::MissionState(Lifecycle::Completed));
    assert!(
        matches!(&kinds[1], EventKind::Completed { metrics_json } if metrics_json.contains("\"transitions\":[]"))
    );
}

#[test]
fn realtime_completes_when_every_member_is_done_or_after_the_grace() {
    let mut h = Harness::new(3, config());
    let mission = h.running(2, ClockMode::Realtime);
    h.actions();
    for id in [1, 2] {
        h.core.handle_state(h.now, &state(id, mission, 1, Mode::Done, Role::Follower, 3000));
    }
    assert!(events(&h.actions()).is_empty());
    h.core.handle_state(h.now, &state(3, mission, 1, Mode::Done, Role::Follower, 3000));
    assert_eq!(events(&h.actions())[0], EventKind::MissionState(Lifecycle::Completed));

    let mut h = Harness::new(2, config());
    h.running(1, ClockMode::Realtime);
    h.actions();
    h.advance(Duration::from_secs(3) + COMPLETION_GRACE - Duration::from_millis(10));
    assert!(events(&h.actions()).is_empty());
    h.advance(Duration::from_millis(20));
    assert_eq!(events(&h.actions())[0], EventKind::MissionState(Lifecycle::Completed));
}

#[test]
fn a_lost_follower_is_dropped_and_a_lost_leader_is_replaced_by_the_lowest_follower() {
    let mut h = Harness::new(4, config());
    let mission = h.running(3, ClockMode::Realtime);
    h.actions();
    h.core.handle_presence(h.now, AgentId(3), false);
    assert_eq!(events(&h.actions()), vec![EventKind::AgentLost(AgentId(3))]);
    assert_eq!(h.core.mission().map(|m| m.followers.clone()), Some(vec![AgentId(2), AgentId(4)]));
    h.core.handle_presence(h.now, AgentId(1), false);
    let actions = h.actions();
    assert_eq!(
        events(&actions),
        vec![
            EventKind::AgentLost(AgentId(1)),
            EventKind::LeaderChanged { old: Some(AgentId(1)), new: AgentId(2) }
        ]
    );
    let a = assignments(&actions);
    assert_eq!(a.len(), 2);
    let leader = a.iter().find(|a| a.agent == AgentId(2)).expect("the new leader");
    assert_eq!((leader.role, leader.epoch), (Role::Leader, 2));
    let t = leader.transition.expect("the new leader moves to the reference");
    assert!(t.duration_s > 0.0);
    let status = h.status();
    assert_eq!((status.mission, status.epoch, status.leader), (mission, 2, Some(AgentId(2))));
    h.core.handle_presence(h.now, AgentId(2), false);
    h.core.handle_presence(h.now, AgentId(4), false);
    assert!(events(&h.actions()).contains(&EventKind::MissionState(Lifecycle::Aborted)), "nobody left");
}

#[test]
fn a_reform_assigns_the_nearest_slots_and_carries_a_bounded_speed_move() {
    let mut h = Harness::new(4, config());
    let mission = h.running(3, ClockMode::Realtime);
    h.actions();
    let ring = FormationSpec::Shape { name: "ring".into(), spacing_m: 2.0 };
    let (reply, actions) =
        h.ask(MissionRequest::Reform { mission, formation: Some(ring), leader: Some(AgentId(3)) });
    assert_eq!(reply, MissionReply::Reformed { mission, epoch: 2, leader: AgentId(3) });
    let kinds = events(&actions);
    assert_eq!(kinds[0], EventKind::LeaderChanged { old: Some(AgentId(1)), new: AgentId(3) });
    let EventKind::FormationChanged { leader, followers } = &kinds[1] else { panic!("{kinds:?}") };
    assert_eq!(*leader, AgentId(3));
    let mut sorted = followers.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, vec![AgentId(1), AgentId(2), AgentId(4)]);
    let m = h.core.mission().expect("mission");
    let t = m.transition.as_ref().expect("a transition");
    assert_eq!(&t.followers, followers, "the event lists the assigned order");
    let longest = t.moves.values().map(|m| (m.to_m - m.from_m).norm()).fold(0.0, f64::max);
    assert!((1.875 * longest / t.duration_s - transition::TRANSITION_SPEED_MPS).abs() < 1e-9);
    let a = assignments(&actions);
    assert_eq!(a.len(), 4);
    assert!(a.iter().all(|a| a.transition.map(|t| t.duration_s) == Some(t.duration_s)));
    // The same reform with transitions off: the old order (old leader in the new one's slot).
    let mut h = Harness::new(4, Config { transition_speed_mps: 0.0, ..config() });
    let mission = h.running(3, ClockMode::Realtime);
    let ring = FormationSpec::Shape { name: "ring".into(), spacing_m: 2.0 };
    let (_, actions) =
        h.ask(MissionRequest::Reform { mission, formation: Some(ring), leader: Some(AgentId(3)) });
    assert!(assignments(&actions).iter().all(|a| a.transition.is_none()));
    assert_eq!(h.core.mission().map(|m| m.followers.clone()), Some(vec![AgentId(2), AgentId(1), AgentId(4)]));
}

#[test]
fn a_lockstep_reform_takes_effect_between_windows_and_a_later_one_replaces_it() {
    let mut h = Harness::new(3, config());
    let mission = h.running(2, ClockMode::Lockstep);
    h.actions();
    let first = h.request(MissionRequest::Reform { mission, formation: None, leader: Some(AgentId(2)) });
    assert!(h.actions().is_empty(), "waits for the window");
    let second = h.request(MissionRequest::Reform { mission, formation: None, leader: Some(AgentId(3)) });
    let actions = h.actions();
    assert!(
        matches!(Harness::reply(&actions, first), Some(MissionReply::Refused { reason }) if reason.contains("replaced"))
    );
    for agent in 1..=3 {
        h.core.handle_ack(h.now, TickAck { mission, agent: AgentId(agent), step: 999 });
    }
    let actions = h.actions();
    let reply_at =
        actions.iter().position(|a| matches!(a, Action::Reply { request, .. } if *request == second));
    let tick_at = actions.iter().position(|a| matches!(a, Action::Tick(_)));
    let assign_at = actions.iter().position(|a| matches!(a, Action::Assign(_)));
    assert!(assign_at < reply_at && reply_at < tick_at, "assign, answer, then the next tick: {actions:?}");
    let m = h.core.mission().expect("mission");
    let report = &m.separation.transitions()[0];
    assert!((report.start_s - 1.0).abs() < 1e-12, "starts at step 1000: {}", report.start_s);
}

#[test]
fn a_stop_aborts_once() {
    let mut h = Harness::new(2, config());
    let mission = h.running(1, ClockMode::Realtime);
    h.actions();
    let (reply, actions) = h.ask(MissionRequest::Stop { mission });
    assert_eq!(reply, MissionReply::Stopped { mission });
    assert_eq!(events(&actions), vec![EventKind::MissionState(Lifecycle::Aborted)]);
    let (reply, actions) = h.ask(MissionRequest::Stop { mission });
    assert_eq!(reply, MissionReply::Stopped { mission }, "a retried stop: the stop holds");
    assert!(events(&actions).is_empty(), "aborted once");
    let (reply, _) = h.ask(MissionRequest::Stop { mission: 7 });
    assert!(matches!(reply, MissionReply::Refused { reason } if reason.contains("unknown mission 7")));
    let id = h.request(MissionRequest::Status { mission: Some(7) });
    assert!(matches!(Harness::reply(&h.actions(), id), Some(MissionReply::Refused { .. })));
    h.next_request += 1;
    h.core.handle_request(h.now, h.next_request, Err("bad bytes".into()));
    assert_eq!(
        Harness::reply(&h.actions(), h.next_request),
        Some(MissionReply::Refused { reason: "bad bytes".into() })
    );
}

#[test]
fn retried_commands_get_their_first_answer_and_never_a_second_mission_or_epoch() {
    let mut h = Harness::new(3, config());
    let (first, _) = h.ask(MissionRequest::Start(spec(2, ClockMode::Realtime)));
    let MissionReply::Accepted { mission, .. } = first else { panic!("{first:?}") };
    let (again, actions) = h.ask(MissionRequest::Start(spec(2, ClockMode::Realtime)));
    assert_eq!(again, first, "the retried start");
    assert!(assignments(&actions).is_empty() && events(&actions).is_empty(), "{actions:?}");
    let (other, _) = h.ask(MissionRequest::Start(spec(1, ClockMode::Realtime)));
    assert!(matches!(other, MissionReply::Refused { reason } if reason.contains("stop it first")));
    let line = FormationSpec::Shape { name: "line".into(), spacing_m: 2.0 };
    let reform = MissionRequest::Reform { mission, formation: Some(line.clone()), leader: None };
    let (reformed, _) = h.ask(reform.clone());
    let MissionReply::Reformed { epoch, .. } = reformed else { panic!("{reformed:?}") };
    let (again, actions) = h.ask(reform.clone());
    assert_eq!(again, reformed, "the retried reform");
    assert!(assignments(&actions).is_empty() && events(&actions).is_empty(), "no new epoch: {actions:?}");
    assert_eq!(h.core.mission().map(|m| m.epoch), Some(epoch));
    // A different reform is a new one, and the first asked again after it is new again.
    let (moved, _) = h.ask(MissionRequest::Reform { mission, formation: None, leader: Some(AgentId(2)) });
    assert!(matches!(moved, MissionReply::Reformed { epoch: e, .. } if e > epoch), "{moved:?}");
    let (back, _) = h.ask(reform);
    assert!(matches!(back, MissionReply::Reformed { epoch: e, .. } if e > epoch + 1), "{back:?}");
}

#[test]
fn a_restarted_coordinator_adopts_the_running_mission_and_a_retried_start_finds_it() {
    let now = Instant::now();
    let mut core = Core::new(config(), now, T0_MS);
    for id in 1..=3 {
        core.handle_presence(now, AgentId(id), true);
    }
    let mission = T0_MS - 60_000;
    // A client retries the start the old coordinator accepted: it waits.
    core.handle_request(now, 1, Ok(MissionRequest::Start(spec(2, ClockMode::Realtime))));
    let flying = |core: &mut Core, at: Instant, step: u64| {
        core.handle_state(at, &state(2, mission, 5, Mode::Flying, Role::Follower, step));
        core.handle_state(at, &state(1, mission, 5, Mode::Flying, Role::Leader, step));
        core.handle_state(at, &state(3, mission, 5, Mode::Hold, Role::Follower, step));
    };
    flying(&mut core, now, 8000);
    let at = now + ADOPT_SETTLE;
    flying(&mut core, at, 8300);
    let actions: Vec<Action> = std::iter::from_fn(|| core.poll_action()).collect();
    assert!(actions.iter().all(|a| !matches!(a, Action::Reply { .. })), "still learning");
    assert!(core.mission().is_none(), "the members are asked for their assignments first");
    // Nobody answers (agents of an older version): adopted as reported, without a plan.
    let later = at + ADOPT_ASK_TIMEOUT;
    core.handle_timeout(later);
    let actions: Vec<Action> = std::iter::from_fn(|| core.poll_action()).collect();
    assert!(events(&actions).contains(&EventKind::MissionState(Lifecycle::Running)));
    let m = core.mission().expect("adopted");
    assert_eq!(
        (m.id, m.epoch, m.leader, m.followers.clone()),
        (mission, 5, AgentId(1), vec![AgentId(2), AgentId(3)])
    );
    assert!(
        matches!(
            Harness::reply(&actions, 1),
            Some(MissionReply::Refused { reason }) if reason.contains(&format!("mission {mission} is Running"))
        ),
        "no second mission: {actions:?}"
    );
    core.handle_request(later, 2, Ok(MissionRequest::Status { mission: None }));
    core.handle_request(
        later,
        3,
        Ok(MissionRequest::Reform { mission, formation: None, leader: Some(AgentId(2)) }),
    );
    core.handle_request(later, 4, Ok(MissionRequest::Stop { mission }));
    let actions: Vec<Action> = std::iter::from_fn(|| core.poll_action()).collect();
    let Some(MissionReply::Status(report)) = Harness::reply(&actions, 2) else { panic!("{actions:?}") };
    assert_eq!(
        (report.mission, report.lifecycle, report.epoch, report.leader),
        (mission, Lifecycle::Running, 5, Some(AgentId(1)))
    );
    assert!(
        matches!(Harness::reply(&actions, 3), Some(MissionReply::Refused { reason }) if reason.contains("adopted"))
    );
    assert_eq!(Harness::reply(&actions, 4), Some(MissionReply::Stopped { mission }));
    let aborted = EventKind::MissionState(Lifecycle::Aborted);
    assert!(actions
        .iter()
        .any(|a| matches!(a, Action::Event(e) if e.mission == mission && e.kind == aborted)));
    // States of the stopped mission do not bring it back.
    flying(&mut core, later + STARTUP, 9000);
    core.handle_timeout(later + STARTUP * 2);
    assert_eq!(core.mission().map(|m| m.lifecycle), Some(Lifecycle::Aborted));
}

#[test]
fn an_adopted_mission_completes_when_its_members_are_done() {
    let now = Instant::now();
    let mut core = Core::new(config(), now, T0_MS);
    for id in 1..=2 {
        core.handle_presence(now, AgentId(id), true);
    }
    core.handle_state(now, &state(1, 42, 3, Mode::Flying, Role::Leader, 100));
    core.handle_state(now, &state(2, 42, 3, Mode::Flying, Role::Follower, 100));
    core.handle_timeout(now + ADOPT_SETTLE);
    core.handle_timeout(now + ADOPT_SETTLE + ADOPT_ASK_TIMEOUT);
    assert_eq!(core.mission().map(|m| (m.id, m.lifecycle)), Some((42, Lifecycle::Running)));
    let done = now + ADOPT_SETTLE + ADOPT_ASK_TIMEOUT;
    core.handle_state(done, &state(1, 42, 3, Mode::Done, Role::Leader, 3000));
    core.handle_state(done, &state(2, 42, 3, Mode::Done, Role::Follower, 3000));
    assert_eq!(core.mission().map(|m| m.lifecycle), Some(Lifecycle::Completed));
    // An unknown mission without a leader is not adopted.
    let mut core = Core::new(config(), now, T0_MS);
    core.handle_presence(now, AgentId(2), true);
    core.handle_state(now, &state(2, 43, 3, Mode::Hold, Role::Follower, 100));
    core.handle_timeout(now + ADOPT_GIVE_UP);
    assert!(core.mission().is_none());
    core.handle_state(now + ADOPT_GIVE_UP, &state(2, 43, 3, Mode::Hold, Role::Follower, 200));
    assert!(core.mission().is_none(), "and not tried again");
}

#[test]
fn a_mission_number_from_the_future_is_never_adopted() {
    let now = Instant::now();
    let mut core = Core::new(config(), now, T0_MS);
    for id in 1..=2 {
        core.handle_presence(now, AgentId(id), true);
    }
    let forged = u64::MAX;
    for at in [now, now + ADOPT_SETTLE, now + ADOPT_GIVE_UP] {
        core.handle_state(at, &state(1, forged, 5, Mode::Flying, Role::Leader, 8000));
        core.handle_state(at, &state(2, forged, 5, Mode::Flying, Role::Follower, 8000));
    }
    assert!(core.mission().is_none(), "adopted a forged mission");
    // A real start goes through once the startup window is over.
    core.handle_timeout(now + STARTUP);
    core.handle_request(now + STARTUP, 1, Ok(MissionRequest::Start(spec(1, ClockMode::Realtime))));
    let actions: Vec<Action> = std::iter::from_fn(|| core.poll_action()).collect();
    assert!(
        matches!(Harness::reply(&actions, 1), Some(MissionReply::Accepted { mission, .. }) if mission < forged),
        "{actions:?}"
    );
}

#[test]
fn a_breach_with_on_breach_abort_lands_every_member_then_aborts_and_hold_or_land_do_not() {
    let mut h = Harness::new(3, config());
    let mission = h.running(2, ClockMode::Realtime);
    h.actions();
    for action in [BreachAction::Hold, BreachAction::Land] {
        h.core.handle_breach(h.now, mission, AgentId(2), action);
        assert!(h.actions().is_empty(), "{action:?} is the agent's own business");
    }
    // Not a member, or another mission: ignored.
    h.core.handle_breach(h.now, mission + 1, AgentId(2), BreachAction::Abort);
    h.core.handle_breach(h.now, mission, AgentId(9), BreachAction::Abort);
    assert!(h.actions().is_empty());

    h.core.handle_breach(h.now, mission, AgentId(2), BreachAction::Abort);
    let actions = h.actions();
    let land = EStop { agents: Some(vec![AgentId(1), AgentId(2), AgentId(3)]), action: EStopAction::Land };
    assert_eq!(actions.first(), Some(&Action::EStop(land)), "{actions:?}");
    assert_eq!(events(&actions), vec![EventKind::MissionState(Lifecycle::Aborted)]);
    assert_eq!(h.core.mission().map(|m| m.lifecycle), Some(Lifecycle::Aborted));
    // A second report of the same breach finds the mission over.
    h.core.handle_breach(h.now, mission, AgentId(2), BreachAction::Abort);
    assert!(h.actions().is_empty());
}

#[test]
fn a_replaced_leader_that_comes_back_is_readmitted_as_a_follower_under_a_new_epoch() {
    let mut h = Harness::new(4, config());
    let mission = h.running(3, ClockMode::Realtime);
    h.actions();
    h.core.handle_presence(h.now, AgentId(1), false);
    h.actions();
    // Back: its liveliness returns, then its state of the old epoch, still leading.
    h.core.handle_presence(h.now, AgentId(1), true);
    assert_eq!(
        events(&h.actions()),
        vec![EventKind::AgentJoined(AgentId(1))],
        "joining alone changes nothing"
    );
    h.core.handle_state(h.now, &state(1, mission, 1, Mode::Flying, Role::Leader, 9000));
    let actions = h.actions();
    let a = assignments(&actions);
    assert_eq!(a.len(), 4, "every member, the returning one included: {a:?}");
    assert!(a.iter().all(|a| a.epoch == 3), "{a:?}");
    let back = a.iter().find(|a| a.agent == AgentId(1)).expect("the returning agent");
    assert_eq!((back.role, back.leader), (Role::Follower, AgentId(2)));
    let changed = events(&actions);
    let [EventKind::FormationChanged { leader, followers }] = changed.as_slice() else {
        panic!("one FormationChanged: {actions:?}")
    };
    assert_eq!(
        (*leader, followers.len(), followers.last()),
        (AgentId(2), 3, Some(&AgentId(1))),
        "the last follower"
    );
    // Once readmitted, its states of the old epoch (until it takes the new one) change nothing.
    h.core.handle_state(h.now, &state(1, mission, 1, Mode::Flying, Role::Leader, 9010));
    assert!(assignments(&h.actions()).is_empty());
    // A lockstep member is not readmitted: its clock went on without it.
    let mut h = Harness::new(3, config());
    let mission = h.running(2, ClockMode::Lockstep);
    h.actions();
    h.core.handle_presence(h.now, AgentId(1), false);
    h.core.handle_presence(h.now, AgentId(1), true);
    h.actions();
    h.core.handle_state(h.now, &state(1, mission, 1, Mode::Flying, Role::Leader, 9000));
    assert!(assignments(&h.actions()).is_empty());
}

#[path = "core_adopt_tests.rs"]
mod adopt;
