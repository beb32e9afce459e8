use super::*;
use wire::{encode, ClockMode, ControllerSpec, EventKind, Failsafe, Health, Lifecycle, Mode};

const T0: u64 = 1_700_000_000_000_000_000;

fn prefix() -> Prefix {
    "rec".parse().expect("prefix")
}

fn state(agent: u32, role: Role, time_s: f64, x: f64) -> AgentState {
    let mut s = [0.0; 12];
    (s[0], s[1], s[2], s[8]) = (x, 1.0, 2.0, 0.5);
    AgentState {
        agent: AgentId(agent),
        mission: 5,
        seq: (time_s * 100.0) as u64,
        step: (time_s * 1000.0) as u64,
        time_s,
        state: s,
        accel_mps2: [0.0; 3],
        yaw_rate_rad_s: 0.0,
        yaw_accel_rad_s2: 0.0,
        thrust_n: 4.9,
        torque_nm: [0.0; 3],
        mode: Mode::Flying,
        health: Health { leader_age_ms: (role == Role::Follower).then_some(20), ..Health::default() },
        role,
        epoch: 1,
        formation_error_m: (role == Role::Follower).then_some(0.01),
    }
}

fn assignment(agent: u32, role: Role, geometry: Option<wire::Geometry>) -> Assignment {
    Assignment {
        mission: 5,
        epoch: 1,
        agent: AgentId(agent),
        leader: AgentId(1),
        role,
        geometry,
        controller: ControllerSpec::Hinf { k_p: [4.0; 3], k_v: [4.0; 3], k_zeta: [2.0; 3], k_eta: [0.2; 3] },
        scenario: "path1".into(),
        start_position_m: [0.0; 3],
        start_yaw_rad: 0.0,
        duration_s: 20.0,
        dt_s: 0.001,
        clock: ClockMode::Lockstep,
        publish_every_steps: 10,
        circumstance: "nominal".into(),
        leader_timeout_ms: 200,
        reference: None,
        failsafe: Failsafe::DEFAULT,
        transition: None,
    }
}

fn on<'a>(out: &'a [Message], topic: &str) -> Vec<&'a Message> {
    out.iter().filter(|m| m.channel.topic == topic).collect()
}

fn json(m: &Message) -> serde_json::Value {
    serde_json::from_slice(&m.data).expect("json")
}

#[test]
fn a_state_is_recorded_raw_and_decoded_with_receipt_and_mission_times() {
    let mut d = Decoder::new(prefix(), DecoderConfig::default());
    let s = state(1, Role::Leader, 2.5, 3.0);
    let mut out = Vec::new();
    d.sample("swarm/rec/agent/1/state", &encode(&s), T0, &mut out);
    let raw = on(&out, "swarm/rec/agent/1/state");
    assert_eq!(raw.len(), 1);
    assert_eq!(raw[0].data, encode(&s), "the raw channel holds the payload as received");
    assert_eq!((raw[0].log_time_ns, raw[0].publish_time_ns), (T0, 2_500_000_000));
    assert_eq!(raw[0].channel.message_encoding, format!("x-swarm-wire-v{}", wire::SCHEMA_VERSION));
    assert_eq!(raw[0].channel.schema.name, format!("swarm.wire.v{}.AgentState", wire::SCHEMA_VERSION));
    let tf = json(on(&out, channels::TF_TOPIC)[0]);
    let t = &tf["transforms"][0];
    assert_eq!(
        (t["parent_frame_id"].as_str(), t["child_frame_id"].as_str()),
        (Some("world"), Some("agent-1"))
    );
    assert_eq!([&t["translation"]["x"], &t["translation"]["y"], &t["translation"]["z"]], [3.0, 1.0, 2.0]);
    let telemetry = json(on(&out, "/agent/1/telemetry")[0]);
    assert_eq!(telemetry["thrust_n"], 4.9);
    assert_eq!(telemetry["mode"], "Flying");
    assert_eq!(telemetry["role"], "Leader");
    assert!(telemetry["distance_to_leader_m"].is_null() && telemetry["formation_error_m"].is_null());
    assert_eq!(on(&out, channels::VEHICLES_TOPIC).len(), 1, "the first state draws its vehicle");
    for m in &out {
        assert!(!m.channel.schema.data.is_empty(), "{} has a schema", m.channel.topic);
        assert_eq!(m.sequence, 0);
    }
}

#[test]
fn a_follower_gets_its_target_point_and_its_distance_to_the_leader() {
    let mut d = Decoder::new(prefix(), DecoderConfig::default());
    let geometry = wire::Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: 0.0 };
    let mut out = Vec::new();
    for (id, role, g) in [(1, Role::Leader, None), (2, Role::Follower, Some(geometry))] {
        d.sample(
            &format!("swarm/rec/agent/{id}/assignment"),
            &encode(&assignment(id, role, g)),
            T0,
            &mut out,
        );
    }
    d.sample("swarm/rec/agent/1/state", &encode(&state(1, Role::Leader, 1.0, 3.0)), T0, &mut out);
    // The leader's state passed the targets tick: the follower's target is drawn from it.
    let targets = json(on(&out, channels::TARGETS_TOPIC)[0]);
    d.sample("swarm/rec/agent/2/state", &encode(&state(2, Role::Follower, 1.05, 0.0)), T0 + 1, &mut out);
    let telemetry = json(on(&out, "/agent/2/telemetry")[0]);
    assert_eq!(telemetry["distance_to_leader_m"], 3.0);
    assert_eq!(telemetry["formation_error_m"], 0.01);
    assert_eq!(telemetry["leader_sample_age_ms"], 20);
    let p = &targets["entities"][0]["spheres"][0]["pose"]["position"];
    // delta = (2, 0, 0) in the leader's heading frame (psi = 0.5): p_Fd = p_L - Rz(psi) delta.
    let want = [3.0 - 2.0 * 0.5f64.cos(), 1.0 - 2.0 * 0.5f64.sin(), 2.0];
    for (axis, w) in ["x", "y", "z"].iter().zip(want) {
        // To the micrometre the decoded channels keep.
        assert!((p[axis].as_f64().expect("number") - w).abs() <= 5e-7 + 1e-12, "{axis}: {p}");
    }
    assert_eq!(targets["entities"][0]["id"], "target-2");
    assert!(!on(&out, channels::REFERENCE_TOPIC).is_empty(), "path1's reference from the assignment");
}

#[test]
fn scene_topics_follow_their_ticks_and_a_role_change() {
    let mut d = Decoder::new(prefix(), DecoderConfig::default());
    let count = |d: &mut Decoder, s: &AgentState| {
        let mut out = Vec::new();
        d.state(s, T0, &mut out);
        (on(&out, channels::VEHICLES_TOPIC).len(), on(&out, channels::TF_TOPIC).len())
    };
    assert_eq!(count(&mut d, &state(1, Role::Follower, 0.0, 0.0)), (1, 1));
    assert_eq!(count(&mut d, &state(1, Role::Follower, 0.5, 0.0)), (0, 1));
    assert_eq!(count(&mut d, &state(1, Role::Leader, 0.6, 0.0)), (1, 1), "a new role redraws");
    assert_eq!(count(&mut d, &state(1, Role::Leader, 1.0, 0.0)), (1, 1), "the 1 s tick");
}

#[test]
fn foreign_keys_oversized_payloads_and_undecodable_ones_are_told_apart() {
    let mut d = Decoder::new(prefix(), DecoderConfig::default());
    let mut out = Vec::new();
    let s = encode(&state(1, Role::Leader, 1.0, 0.0));
    d.sample("swarm/other/agent/1/state", &s, T0, &mut out);
    d.sample("swarm/rec/presence/agent/1", &[], T0, &mut out);
    d.sample("swarm/rec/agent/1/state", &vec![3; MAX_PAYLOAD_BYTES + 1], T0, &mut out);
    assert!(out.is_empty());
    assert_eq!(d.refused(), Refused { foreign_keys: 2, oversized: 1, agents_over_bound: 0 });
    d.sample("swarm/rec/agent/1/state", &[9, 9], T0, &mut out);
    assert_eq!(out.len(), 1, "raw only");
    assert_eq!(out[0].publish_time_ns, T0, "no mission time: publish time = log time");
    assert_eq!(d.decode_counts().total(), 1);
}

#[test]
fn no_more_agents_than_the_roster_bound_are_tracked() {
    let mut d = Decoder::new(prefix(), DecoderConfig::default());
    let mut out = Vec::new();
    for id in 0..=wire::bounds::MAX_AGENTS as u32 {
        d.state(&state(id, Role::Follower, 0.0, 0.0), T0, &mut out);
    }
    assert_eq!(d.refused().agents_over_bound, 1);
    assert_eq!(d.channels().len(), wire::bounds::MAX_AGENTS + 2, "tf, vehicles, one telemetry each");
}

#[test]
fn events_are_readable() {
    let mut d = Decoder::new(prefix(), DecoderConfig::default());
    let e = Event { mission: 5, epoch: 1, time_s: 0.0, kind: EventKind::MissionState(Lifecycle::Running) };
    let mut out = Vec::new();
    d.sample("swarm/rec/event", &encode(&e), T0, &mut out);
    let decoded = json(on(&out, channels::EVENTS_TOPIC)[0]);
    assert_eq!(decoded["kind"], "MissionState");
    assert_eq!(decoded["text"], "MissionState(Running)");
}

#[test]
fn transforms_and_telemetry_are_decoded_at_their_rate_raw_at_every_state() {
    let mut d = Decoder::new(prefix(), DecoderConfig::default());
    let mut out = Vec::new();
    for k in 0..100 {
        let s = state(1, Role::Leader, k as f64 * 0.01, 0.0);
        d.sample("swarm/rec/agent/1/state", &encode(&s), T0 + k, &mut out);
    }
    assert_eq!(on(&out, "swarm/rec/agent/1/state").len(), 100);
    assert_eq!(on(&out, channels::TF_TOPIC).len(), 20, "every 0.05 s");
    assert_eq!(on(&out, "/agent/1/telemetry").len(), 10, "every 0.1 s");
    let times: Vec<u64> = on(&out, channels::TF_TOPIC).iter().map(|m| m.publish_time_ns).collect();
    assert_eq!(times.iter().step_by(2).take(3).copied().collect::<Vec<_>>(), [0, 100_000_000, 200_000_000]);
    let telemetry: Vec<u64> = on(&out, "/agent/1/telemetry").iter().map(|m| m.publish_time_ns).collect();
    assert_eq!(telemetry[..3], [0, 100_000_000, 200_000_000]);
}

#[test]
fn a_large_swarm_is_decoded_within_the_bound_on_decoded_states() {
    let mut d = Decoder::new(prefix(), DecoderConfig::default());
    let mut out = Vec::new();
    // 100 agents at 100 Hz for 1 s of mission time: 1000 decoded states at most, 10 Hz each.
    for k in 0..100 {
        for agent in 1..=100 {
            let s = state(agent, Role::Follower, k as f64 * 0.01, 0.0);
            d.sample(&format!("swarm/rec/agent/{agent}/state"), &encode(&s), T0 + k, &mut out);
        }
    }
    assert_eq!(out.iter().filter(|m| m.channel.topic.ends_with("/state")).count(), 10_000, "raw: all");
    assert_eq!(on(&out, "/agent/100/telemetry").len(), 10, "every 0.1 s");
    let tf = on(&out, channels::TF_TOPIC).len();
    assert!((1000..=1100).contains(&tf), "{tf} transforms: the first agents joined when the swarm was small");
}
