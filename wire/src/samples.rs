//! Test fixtures: one representative value of every message (and variant).

use crate::*;

/// The `AgentState` whose encoding is the worked example of `WIRE.md`. Values are chosen to be
/// exact in binary so the hex reads easily; `seq` and `step` need two varint bytes.
pub fn golden_state() -> AgentState {
    AgentState {
        agent: AgentId(7),
        mission: 1,
        seq: 300,
        step: 1000,
        time_s: 1.0,
        state: [2.0, 0.0, 1.5, 0.5, 0.0, 0.25, 0.0, 0.0, -0.5, 0.0, 0.0, 0.125],
        accel_mps2: [0.0, 0.0, -9.75],
        yaw_rate_rad_s: 0.125,
        yaw_accel_rad_s2: 0.0,
        thrust_n: 4.875,
        torque_nm: [0.0, 0.0, 0.0],
        mode: Mode::Flying,
        health: Health {
            decode_errors: 0,
            missed_deadlines: 2,
            leader_age_ms: Some(20),
            rejected_payloads: 0,
            dropped_commands: 0,
        },
        role: Role::Follower,
        epoch: 1,
        formation_error_m: Some(0.125),
    }
}

pub fn agent_states() -> Vec<AgentState> {
    let leader = AgentState {
        agent: AgentId(u32::MAX),
        mission: u64::MAX,
        seq: 0,
        step: 0,
        time_s: 0.0,
        state: [f64::MAX, f64::MIN_POSITIVE, -0.0, 1e-300, 3.0, -4.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
        accel_mps2: [1.0, 2.0, 3.0],
        yaw_rate_rad_s: -0.1,
        yaw_accel_rad_s2: 0.01,
        thrust_n: 0.0,
        torque_nm: [1e-3, -1e-3, 0.0],
        mode: Mode::Idle,
        health: Health {
            decode_errors: u64::MAX,
            missed_deadlines: 0,
            leader_age_ms: None,
            rejected_payloads: 3,
            dropped_commands: u64::MAX,
        },
        role: Role::Leader,
        epoch: 0,
        formation_error_m: None,
    };
    let modes = [Mode::Waiting, Mode::Hold, Mode::Done, Mode::Landing, Mode::Landed];
    let mut all = vec![golden_state(), leader];
    all.extend(modes.into_iter().map(|mode| AgentState { mode, role: Role::Unassigned, ..golden_state() }));
    all
}

pub fn tick_acks() -> Vec<TickAck> {
    vec![
        TickAck { mission: 0, agent: AgentId(0), step: 0 },
        TickAck { mission: 9, agent: AgentId(300), step: u64::MAX },
    ]
}

pub fn assignments() -> Vec<Assignment> {
    let follower = Assignment {
        mission: 3,
        epoch: 2,
        agent: AgentId(1),
        leader: AgentId(0),
        role: Role::Follower,
        geometry: Some(Geometry {
            d_m: 2.0,
            rho_rad: -std::f64::consts::FRAC_PI_6,
            sigma_rad: std::f64::consts::FRAC_PI_6,
        }),
        controller: ControllerSpec::Hinf {
            k_p: [4.0; 3],
            k_v: [4.0; 3],
            k_zeta: [2.0; 3],
            k_eta: [0.1918, 0.1918, 0.2455],
        },
        scenario: "path1".into(),
        start_position_m: [0.5, 0.0, 0.0],
        start_yaw_rad: 0.0,
        duration_s: 160.0,
        dt_s: 0.001,
        clock: ClockMode::Lockstep,
        publish_every_steps: 1,
        circumstance: "nominal".into(),
        leader_timeout_ms: 200,
        reference: None,
        transition: None,
        failsafe: Failsafe {
            geofence: Some(Geofence {
                min_m: [-20.0, -20.0, -1.0],
                max_m: [20.0, 20.0, 15.0],
                on_breach: BreachAction::Hold,
            }),
            ..Failsafe::DEFAULT
        },
    };
    let leader = Assignment {
        agent: AgentId(0),
        role: Role::Leader,
        geometry: None,
        controller: ControllerSpec::Ibs {
            b: [2.0; 3],
            c: [2.0; 3],
            k: [1.0; 3],
            k_zeta: [2.0; 3],
            k_eta: [0.2; 3],
        },
        scenario: "path2 \u{1F681}".into(),
        clock: ClockMode::Realtime,
        publish_every_steps: 10,
        circumstance: String::new(),
        failsafe: Failsafe {
            land_after_ms: 100,
            min_separation_m: 0.5,
            land_speed_mps: 1.0,
            geofence: Some(Geofence { min_m: [0.0; 3], max_m: [1.0; 3], on_breach: BreachAction::Abort }),
        },
        ..follower.clone()
    };
    let waypoints = Assignment {
        scenario: "waypoints".into(),
        reference: Some(waypoint_reference()),
        transition: Some(Transition { from_delta_m: [1.5, -0.5, 0.0], duration_s: 5.625 }),
        failsafe: Failsafe {
            geofence: Some(Geofence { min_m: [0.0; 3], max_m: [1.0; 3], on_breach: BreachAction::Land }),
            ..Failsafe::DEFAULT
        },
        ..follower.clone()
    };
    let unfenced = Assignment { failsafe: Failsafe::DEFAULT, ..follower.clone() };
    let hinf_i = Assignment {
        controller: ControllerSpec::HinfI {
            k_p: [4.2426; 3],
            k_v: [4.3276; 3],
            k_zeta: [2.1213; 3],
            k_eta: [0.2074, 0.2074, 0.2665],
            observer_rad_s: [20.0; 3],
        },
        ..follower.clone()
    };
    vec![follower, leader, waypoints, unfenced, hinf_i]
}

pub fn clock_ticks() -> Vec<ClockTick> {
    vec![ClockTick { mission: 1, epoch: 1, step: 0 }, ClockTick { mission: 1, epoch: 4, step: 160_000 }]
}

pub fn events() -> Vec<Event> {
    let kinds = vec![
        EventKind::MissionState(Lifecycle::Created),
        EventKind::MissionState(Lifecycle::Assigning),
        EventKind::MissionState(Lifecycle::Running),
        EventKind::MissionState(Lifecycle::Completed),
        EventKind::MissionState(Lifecycle::Aborted),
        EventKind::LeaderChanged { old: None, new: AgentId(0) },
        EventKind::LeaderChanged { old: Some(AgentId(0)), new: AgentId(2) },
        EventKind::AgentJoined(AgentId(1)),
        EventKind::AgentLost(AgentId(1)),
        EventKind::Hold(AgentId(3)),
        EventKind::Resumed(AgentId(3)),
        EventKind::Completed { metrics_json: r#"{"leader_rmse":0.01}"#.into() },
        EventKind::FormationChanged { leader: AgentId(3), followers: vec![AgentId(1), AgentId(2)] },
        EventKind::FormationChanged { leader: AgentId(1), followers: vec![] },
        EventKind::GeofenceBreach {
            agent: AgentId(2),
            position_m: [20.0, -1.5, 3.0],
            action: BreachAction::Hold,
        },
        EventKind::GeofenceBreach { agent: AgentId(2), position_m: [0.0; 3], action: BreachAction::Land },
        EventKind::GeofenceBreach { agent: AgentId(2), position_m: [0.0; 3], action: BreachAction::Abort },
        EventKind::SeparationViolation { agent: AgentId(1), neighbour: AgentId(4), distance_m: 0.41 },
        EventKind::Landing { agent: AgentId(1), reason: LandReason::HoldTimeout },
        EventKind::Landing { agent: AgentId(1), reason: LandReason::EStop },
        EventKind::Landing { agent: AgentId(1), reason: LandReason::Cut },
        EventKind::Landing { agent: AgentId(1), reason: LandReason::Geofence },
        EventKind::Landing { agent: AgentId(1), reason: LandReason::Fault },
        EventKind::Landed(AgentId(1)),
    ];
    kinds.into_iter().map(|kind| Event { mission: 5, epoch: 1, time_s: 12.5, kind }).collect()
}

pub fn mission_spec() -> MissionSpec {
    MissionSpec {
        scenario: "path1".into(),
        controller: "hinf".into(),
        gamma: Some(2.0),
        formation: FormationSpec::Shape { name: "v".into(), spacing_m: 2.0 },
        followers: 4,
        leader: Some(AgentId(0)),
        clock: ClockMode::Lockstep,
        duration_s: Some(20.0),
        circumstance: "disturbed".into(),
        publish_every_steps: 5,
        reference: None,
        weights: None,
        hinf_gains: None,
        ibs_gains: None,
        failsafe: None,
        observer_rad_s: None,
    }
}

pub fn waypoint_reference() -> WaypointReference {
    WaypointReference { points_m: vec![[0.0, 0.0, 1.0], [2.0, 0.0, 1.5], [2.0, 2.0, 1.5]], cruise_mps: 0.5 }
}

pub fn mission_requests() -> Vec<MissionRequest> {
    let explicit = MissionSpec {
        controller: "ibs".into(),
        gamma: None,
        formation: FormationSpec::Explicit(vec![
            Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: 0.5 },
            Geometry { d_m: 3.0, rho_rad: -0.5, sigma_rad: -0.5 },
        ]),
        leader: None,
        clock: ClockMode::Realtime,
        duration_s: None,
        ..mission_spec()
    };
    let tuned = MissionSpec {
        scenario: "waypoints".into(),
        reference: Some(waypoint_reference()),
        weights: Some(HinfWeights { w1: [12.0; 3], w2: [3.0; 3], w3: [4.0, 5.0, 6.0], w4: [0.01; 3] }),
        hinf_gains: Some(HinfGainSet {
            k_p: [4.0; 3],
            k_v: [4.5; 3],
            k_zeta: [2.0; 3],
            k_eta: [0.2, 0.2, 0.25],
        }),
        ibs_gains: Some(IbsGainSet { b: [2.0; 3], c: [3.0; 3], k: [1.0; 3] }),
        failsafe: Some(Failsafe { land_after_ms: 2000, ..Failsafe::DEFAULT }),
        observer_rad_s: Some([20.0, 20.0, 40.0]),
        ..mission_spec()
    };
    vec![
        MissionRequest::Start(mission_spec()),
        MissionRequest::Start(explicit),
        MissionRequest::Start(tuned),
        MissionRequest::Stop { mission: 7 },
        MissionRequest::Status { mission: None },
        MissionRequest::Status { mission: Some(7) },
        MissionRequest::Reform {
            mission: 7,
            formation: Some(FormationSpec::Shape { name: "line".into(), spacing_m: 1.5 }),
            leader: Some(AgentId(3)),
        },
        MissionRequest::Reform { mission: 7, formation: None, leader: None },
    ]
}

pub fn mission_replies() -> Vec<MissionReply> {
    let agents = vec![
        AgentStatus { agent: AgentId(0), role: Role::Leader, mode: Mode::Flying, last_seen_ms: 3 },
        AgentStatus { agent: AgentId(1), role: Role::Follower, mode: Mode::Hold, last_seen_ms: 250 },
    ];
    vec![
        MissionReply::Accepted { mission: 7, epoch: 1, leader: AgentId(0) },
        MissionReply::Refused { reason: "unknown scenario \"path9\"".into() },
        MissionReply::Status(StatusReport {
            mission: 7,
            lifecycle: Lifecycle::Running,
            epoch: 2,
            leader: Some(AgentId(0)),
            agents,
        }),
        MissionReply::Status(StatusReport {
            mission: 8,
            lifecycle: Lifecycle::Created,
            epoch: 0,
            leader: None,
            agents: vec![],
        }),
        MissionReply::Stopped { mission: 7 },
        MissionReply::Reformed { mission: 7, epoch: 3, leader: AgentId(2) },
    ]
}

pub fn estops() -> Vec<EStop> {
    vec![
        EStop { agents: None, action: EStopAction::Land },
        EStop { agents: Some(vec![AgentId(1), AgentId(u32::MAX)]), action: EStopAction::Cut },
        EStop { agents: Some(vec![]), action: EStopAction::Land },
    ]
}
