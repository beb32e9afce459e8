use super::*;

fn state(agent: u32, mission: u64, role: Role, x: f64, t: f64) -> AgentState {
    let mut s = [0.0; 12];
    s[0] = x;
    AgentState {
        time_s: t,
        state: s,
        role,
        formation_error_m: (role == Role::Follower).then_some(0.25),
        ..AgentState::at_rest(AgentId(agent), mission, 0)
    }
}

#[test]
fn a_batch_is_built_only_when_something_changed() {
    let mut t = TelemetryState::new();
    let now = Instant::now();
    assert!(t.build(now).is_none());
    t.on_state(state(0, 1, Role::Leader, 3.0, 0.0), now);
    t.on_state(state(1, 1, Role::Follower, 1.0, 0.0), now);
    t.on_state(state(5, 2, Role::Leader, 0.0, 0.0), now);
    let b = t.build(now).unwrap();
    assert_eq!(b.all.agents.len(), 3);
    assert_eq!(b.missions.len(), 2);
    let m1 = b.for_stream(Some(1)).unwrap();
    assert_eq!(m1.agents.len(), 2);
    assert_eq!(m1.agents[1].leader_distance_m, Some(2.0));
    assert!(b.all.oldest_sample_unix_ms.is_some());
    assert!(t.build(now).is_none());
    t.on_event(&Event { mission: 2, epoch: 1, time_s: 0.0, kind: EventKind::Hold(AgentId(5)) });
    let b = t.build(now).unwrap();
    assert!(b.for_stream(Some(1)).is_none());
    assert_eq!(b.for_stream(Some(2)).unwrap().events[0].kind, "hold");
    assert_eq!(b.all.events.len(), 1);
}

#[test]
fn history_is_decimated_and_bounded() {
    let mut t = TelemetryState::new();
    let now = Instant::now();
    for k in 0..(HISTORY_CAP as u64 * 12) {
        t.on_state(state(0, 1, Role::Leader, 0.0, k as f64 * 0.01), now);
    }
    let h = &t.mission(1).unwrap().history[&AgentId(0)];
    assert!(h.samples.len() < HISTORY_CAP);
    assert!(h.samples.len() > HISTORY_CAP / 4);
    assert!(h.samples.windows(2).all(|w| w[1].t_s > w[0].t_s));
}

#[test]
fn completion_sets_lifecycle_and_metrics() {
    let mut t = TelemetryState::new();
    t.on_event(&Event {
        mission: 3,
        epoch: 2,
        time_s: 9.0,
        kind: EventKind::Completed { metrics_json: r#"{"a":1}"#.into() },
    });
    let m = t.mission(3).unwrap();
    assert!(m.finished());
    assert_eq!(m.final_metrics, Some(serde_json::json!({"a": 1})));
    assert_eq!(t.lifecycle(3), Some("completed"));
}

#[test]
fn each_agent_frame_carries_its_link_health_from_seq_gaps_and_its_leader_age() {
    let mut t = TelemetryState::new();
    let now = Instant::now();
    // Every fourth lost, the last received one being 200.
    for seq in (0..=200).filter(|s| s % 4 != 3) {
        let mut s = state(1, 1, Role::Follower, 1.0, seq as f64 * 0.01);
        s.seq = seq;
        s.health.leader_age_ms = Some(12);
        t.on_state(s, now);
    }
    let b = t.build(now).unwrap();
    let a = &b.all.agents[0];
    assert_eq!((a.link.received, a.link.lost), (151, 50));
    let rate = a.link.loss_rate.unwrap();
    assert!((rate - 0.25).abs() < 0.01, "{rate}");
    assert_eq!(a.health.leader_age_ms, Some(12));
    let json = serde_json::to_value(a).unwrap();
    assert_eq!(json["link"]["lost"], 50, "{json}");
}
