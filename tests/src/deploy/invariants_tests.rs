//! The checks on hand-made logs: each invariant holds on a clean log and fails on one that
//! breaks it; each measurement reads the time it names.

use wire::{
    AgentId, AgentState, Assignment, ClockMode, ControllerSpec, Event, EventKind, Failsafe, Health,
    Lifecycle, Mode, Role,
};

use super::super::record::{Payload, Record};
use super::*;

const MS: u64 = 1000;

fn state(t_ms: u64, agent: u32, epoch: u64, role: Role, mode: Mode) -> Record {
    let step = t_ms / 10 * 10;
    Record {
        t_us: t_ms * MS,
        what: Payload::State(AgentState {
            agent: AgentId(agent),
            mission: 1,
            seq: t_ms,
            step,
            #[allow(clippy::cast_precision_loss)]
            time_s: step as f64 * 0.001,
            state: [f64::from(agent), 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            accel_mps2: [0.0; 3],
            yaw_rate_rad_s: 0.0,
            yaw_accel_rad_s2: 0.0,
            thrust_n: 4.0,
            torque_nm: [0.0; 3],
            mode,
            health: Health::default(),
            role,
            epoch,
            formation_error_m: (role == Role::Follower).then_some(0.05),
        }),
    }
}

fn assignment(t_ms: u64, agent: u32, epoch: u64, role: Role) -> Record {
    Record {
        t_us: t_ms * MS,
        what: Payload::Assignment(Assignment {
            mission: 1,
            epoch,
            agent: AgentId(agent),
            leader: AgentId(1),
            role,
            geometry: None,
            controller: ControllerSpec::Hinf {
                k_p: [4.0; 3],
                k_v: [4.0; 3],
                k_zeta: [2.0; 3],
                k_eta: [0.2; 3],
            },
            scenario: "path1".into(),
            start_position_m: [0.0; 3],
            start_yaw_rad: 0.0,
            duration_s: 30.0,
            dt_s: 0.001,
            clock: ClockMode::Realtime,
            publish_every_steps: 10,
            circumstance: "nominal".into(),
            leader_timeout_ms: 200,
            reference: None,
            transition: None,
            failsafe: Failsafe::DEFAULT,
        }),
    }
}

fn event(t_ms: u64, epoch: u64, kind: EventKind) -> Record {
    Record { t_us: t_ms * MS, what: Payload::Event(Event { mission: 1, epoch, time_s: 0.0, kind }) }
}

/// Leader 1 and follower 2 flying epoch 1 from 0 to `to_ms`, every 10 ms.
fn flight(to_ms: u64) -> Vec<Record> {
    let mut log = vec![assignment(0, 1, 1, Role::Leader), assignment(0, 2, 1, Role::Follower)];
    for t in (10..to_ms).step_by(10) {
        log.push(state(t, 1, 1, Role::Leader, Mode::Flying));
        log.push(state(t, 2, 1, Role::Follower, Mode::Flying));
    }
    log
}

#[test]
fn a_clean_flight_breaks_no_invariant() {
    let log = flight(1000);
    assert_eq!(one_leader_per_epoch(&log), []);
    assert_eq!(never_two_leading(&log, 500 * MS), []);
    assert_eq!(commands_applied(&log, &[(0, Command::Start { mission: 1 })]), []);
}

#[test]
fn two_leaders_assigned_in_one_epoch_is_a_violation() {
    let mut log = flight(100);
    log.push(assignment(100, 2, 1, Role::Leader));
    let v = one_leader_per_epoch(&log);
    assert_eq!(v.len(), 1, "{v:?}");
    assert!(v[0].what.contains("epoch 1") && v[0].what.contains("assigned"), "{v:?}");
    assert_eq!(v[0].at_us, 100 * MS);
}

#[test]
fn two_agents_leading_one_epoch_at_once_is_a_violation() {
    let mut log = flight(100);
    log.push(state(105, 2, 1, Role::Leader, Mode::Flying));
    assert_eq!(one_leader_per_epoch(&log).len(), 1);
    let v = never_two_leading(&log, 500 * MS);
    assert_eq!(v.len(), 1, "{v:?}");
    assert!(v[0].what.contains("agents 1 and 2 lead at once"), "{v:?}");
}

#[test]
fn a_stopped_leaders_last_state_does_not_lead_forever() {
    // Leader 1 stops at 100 ms; 2 is elected under epoch 2 and leads from 1.2 s.
    let mut log = flight(100);
    log.push(assignment(1200, 2, 2, Role::Leader));
    log.extend((1210..1500).step_by(10).map(|t| state(t, 2, 2, Role::Leader, Mode::Flying)));
    assert_eq!(never_two_leading(&log, 0), []);
    assert_eq!(one_leader_per_epoch(&log), []);
}

#[test]
fn an_old_leader_may_lead_a_superseded_epoch_only_briefly() {
    let mut log = flight(100);
    log.push(assignment(1200, 2, 2, Role::Leader));
    log.extend((1210..3000).step_by(10).map(|t| state(t, 2, 2, Role::Leader, Mode::Flying)));
    // Resumed at 2 s, old leader 1 leads epoch 1 for 300 ms, then follows under epoch 2.
    let mut brief = log.clone();
    brief.extend((2000..2300).step_by(10).map(|t| state(t, 1, 1, Role::Leader, Mode::Flying)));
    brief.push(state(2300, 1, 2, Role::Follower, Mode::Flying));
    brief.sort_by_key(|r| r.t_us);
    assert_eq!(never_two_leading(&brief, 500 * MS), []);
    assert_eq!(took_epoch(&brief, AgentId(1), 2, 2000 * MS), Some(2300 * MS));
    // For 800 ms: too long.
    log.extend((2000..2800).step_by(10).map(|t| state(t, 1, 1, Role::Leader, Mode::Flying)));
    log.sort_by_key(|r| r.t_us);
    let v = never_two_leading(&log, 500 * MS);
    assert_eq!(v.len(), 1, "{v:?}");
    assert!(v[0].what.contains("superseded epoch 1"), "{v:?}");
}

#[test]
fn acknowledged_commands_must_take_effect_and_no_mission_flies_unasked() {
    let mut log = flight(200);
    assert_eq!(commands_applied(&log, &[(0, Command::Start { mission: 1 })]), []);
    let v = commands_applied(&log, &[]);
    assert_eq!(v.len(), 1, "a mission nobody started: {v:?}");
    let stop = (150 * MS, Command::Stop { mission: 1 });
    assert_eq!(commands_applied(&log, &[(0, Command::Start { mission: 1 }), stop.clone()]).len(), 1);
    log.push(event(190, 1, EventKind::MissionState(Lifecycle::Aborted)));
    assert_eq!(commands_applied(&log, &[(0, Command::Start { mission: 1 }), stop]), []);
    let reform = (100 * MS, Command::Reform { mission: 1 });
    assert_eq!(commands_applied(&log, &[(0, Command::Start { mission: 1 }), reform]).len(), 1);
}

#[test]
fn separation_is_the_closest_pair_at_one_step() {
    let log = flight(100);
    let (d, _, a, b) = min_separation(&log).expect("pairs");
    assert!((d - 1.0).abs() < 1e-12 && (a, b) == (AgentId(1), AgentId(2)), "{d} {a} {b}");
    let mut close = log;
    let Payload::State(s) = &mut close[5].what else { panic!("a state") };
    s.state[0] = 1.7; // agent 2 -> 1.7 m, 0.7 m from agent 1 at that step
    let (d, ..) = min_separation(&close).expect("pairs");
    assert!((d - 0.7).abs() < 1e-12, "{d}");
}

#[test]
fn the_timings_read_the_times_they_name() {
    // Leader 1 stops at 1000 ms (last state 990), lost at 2100, 2 elected at 2150 under epoch 2,
    // follower 2 holds at 1400.
    let mut log = flight(1000);
    log.push(state(1400, 2, 1, Role::Follower, Mode::Hold));
    log.push(event(2100, 1, EventKind::AgentLost(AgentId(1))));
    log.push(event(2150, 2, EventKind::LeaderChanged { old: Some(AgentId(1)), new: AgentId(2) }));
    log.push(assignment(2150, 2, 2, Role::Leader));
    log.push(state(2200, 2, 2, Role::Leader, Mode::Flying));
    log.push(state(2300, 1, 1, Role::Leader, Mode::Flying));
    log.push(state(2400, 1, 2, Role::Follower, Mode::Flying));
    log.push(state(2500, 2, 2, Role::Leader, Mode::Flying));
    log.push(event(2600, 2, EventKind::AgentJoined(AgentId(1))));
    let at = 1000 * MS;
    assert_eq!(last_state_before(&log, AgentId(1), at), Some(990 * MS));
    assert_eq!(lost_at(&log, AgentId(1), at), Some(2100 * MS));
    assert_eq!(leader_changed(&log, at), Some((2150 * MS, AgentId(2), 2)));
    assert_eq!(all_held(&log, &[AgentId(2)], at), Some(1400 * MS));
    assert_eq!(all_held(&log, &[AgentId(2), AgentId(3)], at), None);
    assert_eq!(took_epoch(&log, AgentId(1), 2, 2250 * MS), Some(2400 * MS));
    assert_eq!(gave_up_lead(&log, AgentId(1), 2, 2250 * MS), Some(2400 * MS));
    assert_eq!(one_epoch_from(&log, 1, 2000 * MS, 3000 * MS), Some(2300 * MS + 1));
    assert_eq!(all_joined(&log, &[AgentId(1)], at), Some(2600 * MS));
    // Leader 1 sits at x = 1: 1 m off a reference at the origin, on a reference at x = 1.
    assert_eq!(leader_path_error(&log, 0, 1000 * MS, |_| [0.0, 0.0, 1.0]), Some(1.0));
    assert_eq!(leader_path_error(&log, 0, 1000 * MS, |_| [1.0, 0.0, 1.0]), Some(0.0));
    assert_eq!(leader_path_error(&log, 5000 * MS, 6000 * MS, |_| [0.0; 3]), None);
    let e = formation_error(&log, 0, 3000 * MS).expect("samples");
    assert!((e.max_m - 0.05).abs() < 1e-12 && e.samples == 99 + 1, "{e:?}");
}

#[test]
fn percentiles_by_nearest_rank() {
    let v: Vec<f64> = (1..=10).map(f64::from).collect();
    assert_eq!(percentile(&v, 50.0), Some(5.0));
    assert_eq!(percentile(&v, 99.0), Some(10.0));
    assert_eq!(percentile(&[], 50.0), None);
}

#[test]
fn records_round_trip_through_their_json_lines() {
    let log = [state(10, 1, 1, Role::Leader, Mode::Flying), assignment(0, 2, 1, Role::Follower)];
    let mut lines: Vec<String> = log.iter().map(Record::to_line).collect();
    lines.push("a log line, not a record".into());
    let parsed = super::super::record::parse(&lines);
    assert_eq!(parsed, vec![log[1].clone(), log[0].clone()], "sorted by arrival");
}

#[test]
fn a_cut_off_leader_that_holds_or_lands_no_longer_leads() {
    let mut log = flight(100);
    log.push(assignment(1200, 2, 2, Role::Leader));
    log.extend((1210..3000).step_by(10).map(|t| state(t, 2, 2, Role::Leader, Mode::Flying)));
    // Old leader 1, cut off, holds and then lands still under epoch 1 for 1.5 s.
    log.extend((1300..2800).step_by(10).map(|t| state(t, 1, 1, Role::Leader, Mode::Hold)));
    log.push(state(2900, 1, 1, Role::Leader, Mode::Landed));
    log.sort_by_key(|r| r.t_us);
    assert_eq!(never_two_leading(&log, 500 * MS), []);
    assert_eq!(gave_up_lead(&log, AgentId(1), 2, 1300 * MS), Some(1300 * MS));
    assert_eq!(took_epoch(&log, AgentId(1), 2, 1300 * MS), None, "it never took epoch 2");
    // The landed one is out of the flight: epoch 2 alone is in force.
    assert_eq!(one_epoch_from(&log, 1, 2850 * MS, 3000 * MS), Some(2850 * MS));
}
