use super::*;
use crate::samples;
use crate::samples::{agent_states, assignments, events, golden_state, mission_replies, mission_requests};
use crate::{encode, DecodeStats, Key, Prefix};

#[test]
fn the_plausible_sample_messages_are_within_bounds() {
    // The other sample states carry codec extremes (f64::MAX positions) on purpose.
    assert_eq!(golden_state().check_bounds(), Ok(()));
    assert!(agent_states().iter().any(|s| s.check_bounds().is_err()));
    for a in assignments() {
        assert_eq!(a.check_bounds(), Ok(()), "{a:?}");
    }
    for r in mission_requests() {
        assert_eq!(r.check_bounds(), Ok(()), "{r:?}");
    }
    for r in mission_replies() {
        assert_eq!(r.check_bounds(), Ok(()), "{r:?}");
    }
    for e in events() {
        assert_eq!(e.check_bounds(), Ok(()), "{e:?}");
    }
}

/// Every extreme a float field can take over postcard.
const EXTREMES: [f64; 6] = [1e300, -1e300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX];

#[test]
fn extreme_mission_numbers_are_refused_naming_the_field() {
    let refused = |f: &dyn Fn(&mut MissionSpec), field: &str| {
        let mut s = samples::mission_spec();
        f(&mut s);
        let e = mission_spec(&s).expect_err("refused");
        assert!(e.field.starts_with(field), "{e} should name {field}");
    };
    for x in EXTREMES {
        refused(&|s| s.duration_s = Some(x), "duration_s");
        refused(&|s| s.gamma = Some(x), "gamma");
        refused(&|s| s.formation = FormationSpec::Shape { name: "line".into(), spacing_m: x }, "formation");
        refused(
            &|s| {
                s.formation = FormationSpec::Explicit(vec![Geometry { d_m: 2.0, rho_rad: x, sigma_rad: 0.0 }])
            },
            "formation.Explicit[0].rho_rad",
        );
        refused(
            &|s| {
                s.reference =
                    Some(WaypointReference { points_m: vec![[0.0; 3], [x, 0.0, 0.0]], cruise_mps: 1.0 })
            },
            "reference.points_m[1][0]",
        );
        refused(
            &|s| {
                s.hinf_gains =
                    Some(HinfGainSet { k_p: [x; 3], k_v: [1.0; 3], k_zeta: [1.0; 3], k_eta: [1.0; 3] })
            },
            "hinf_gains.k_p[0]",
        );
    }
    refused(&|s| s.duration_s = Some(0.0), "duration_s");
    refused(&|s| s.duration_s = Some(-0.0), "duration_s");
    refused(&|s| s.duration_s = Some(MAX_DURATION_S * 1.001), "duration_s");
    refused(&|s| s.followers = 0, "followers");
    refused(&|s| s.followers = u32::MAX, "followers");
    refused(&|s| s.publish_every_steps = 0, "publish_every_steps");
    refused(&|s| s.publish_every_steps = u32::MAX, "publish_every_steps");
    refused(&|s| s.scenario = "x".repeat(MAX_NAME_LEN + 1), "scenario");
    let g = Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: 0.0 };
    refused(&|s| s.formation = FormationSpec::Explicit(vec![g; 100_000]), "formation.Explicit");
    refused(
        &|s| s.reference = Some(WaypointReference { points_m: vec![[0.0; 3]; 100_000], cruise_mps: 1.0 }),
        "reference.points_m",
    );
    refused(&|s| s.reference = Some(WaypointReference { points_m: vec![], cruise_mps: 1.0 }), "reference");
    refused(
        &|s| s.reference = Some(WaypointReference { points_m: vec![[0.0; 3]; 2], cruise_mps: 0.0 }),
        "reference.cruise_mps",
    );
}

#[test]
fn absurd_states_are_implausible() {
    let absurd = |f: &dyn Fn(&mut AgentState), field: &str| {
        let mut s = golden_state();
        f(&mut s);
        let e = agent_state(&s).expect_err("implausible");
        assert!(e.field.starts_with(field), "{e} should name {field}");
    };
    for x in EXTREMES {
        absurd(&|s| s.state[0] = x, "state.p_m[0]");
        absurd(&|s| s.state[4] = x, "state.v_mps[1]");
        absurd(&|s| s.state[8] = x, "state.zeta_rad[2]");
        absurd(&|s| s.state[11] = x, "state.eta_rad_s[2]");
        absurd(&|s| s.accel_mps2[2] = x, "accel_mps2[2]");
        absurd(&|s| s.thrust_n = x, "thrust_n");
        absurd(&|s| s.time_s = x, "time_s");
        absurd(&|s| s.formation_error_m = Some(x), "formation_error_m");
    }
    absurd(&|s| s.state[6] = 4.0, "state.zeta_rad[0]");
    absurd(&|s| s.thrust_n = -1.0, "thrust_n");
    let mut turning = golden_state();
    turning.state[8] = 500.0;
    assert_eq!(agent_state(&turning), Ok(()), "yaw is not wrapped: many turns are plausible");
}

#[test]
fn assignments_with_absurd_timing_are_refused() {
    let refused = |f: &dyn Fn(&mut Assignment), field: &str| {
        let mut a = assignments().remove(0);
        f(&mut a);
        let e = assignment(&a).expect_err("refused");
        assert!(e.field.starts_with(field), "{e} should name {field}");
    };
    refused(&|a| a.duration_s = 1e300, "duration_s");
    refused(&|a| a.dt_s = 0.0, "dt_s");
    refused(&|a| a.dt_s = f64::NAN, "dt_s");
    refused(&|a| a.publish_every_steps = 0, "publish_every_steps");
    refused(&|a| a.leader_timeout_ms = u32::MAX, "leader_timeout_ms");
    refused(&|a| a.start_position_m = [f64::INFINITY, 0.0, 0.0], "start_position_m[0]");
    refused(
        &|a| {
            a.controller =
                ControllerSpec::Hinf { k_p: [f64::NAN; 3], k_v: [1.0; 3], k_zeta: [1.0; 3], k_eta: [1.0; 3] }
        },
        "controller.Hinf.k_p[0]",
    );
}

#[test]
fn accept_counts_out_of_bounds_and_forged_ids_as_rejected() {
    let stats = DecodeStats::new();
    let prefix: Prefix = "p".parse().expect("prefix");
    let state = golden_state();
    let own = Key::state(&prefix, state.agent).to_string();
    let other = Key::state(&prefix, AgentId(state.agent.0 + 1)).to_string();
    assert_eq!(stats.accept::<AgentState>(&own, &encode(&state)), Some(state.clone()));
    assert_eq!(stats.accept::<AgentState>(&other, &encode(&state)), None, "forged id");
    let mut absurd = state.clone();
    absurd.state[0] = f64::NAN;
    assert_eq!(stats.accept::<AgentState>(&own, &encode(&absurd)), None, "NaN position");
    assert_eq!(stats.accept::<AgentState>(&own, &[]), None);
    let counts = stats.snapshot();
    assert_eq!((counts.rejected, counts.empty, counts.total()), (2, 1, 3));
}

#[test]
fn key_agent_only_compares_keys_that_name_an_agent() {
    assert_eq!(key_agent("swarm/p/agent/3/ack", Some(AgentId(3))), Ok(()));
    assert!(key_agent("swarm/p/agent/3/ack", Some(AgentId(4))).is_err());
    assert_eq!(key_agent("swarm/p/event", Some(AgentId(4))), Ok(()));
    assert_eq!(key_agent("swarm/p/agent/3/state", None), Ok(()));
}

#[test]
fn an_event_arrives_only_on_the_key_of_whoever_may_say_it() {
    use crate::common::Lifecycle;
    let stats = DecodeStats::new();
    let event = |kind| encode(&Event { mission: 1, epoch: 1, time_s: 2.0, kind });
    let (hold, running) =
        (event(EventKind::Hold(AgentId(3))), event(EventKind::MissionState(Lifecycle::Running)));
    assert!(stats.accept::<Event>("swarm/p/agent/3/event", &hold).is_some(), "its own hold on its key");
    assert!(
        stats.accept::<Event>("swarm/p/event", &running).is_some(),
        "the coordinator's on the shared key"
    );
    assert!(
        stats.accept::<Event>("swarm/p/agent/4/event", &hold).is_none(),
        "agent 3's hold on agent 4's key"
    );
    assert!(stats.accept::<Event>("swarm/p/event", &hold).is_none(), "an agent's kind on the shared key");
    assert!(stats.accept::<Event>("swarm/p/agent/3/event", &running).is_none(), "a lifecycle from an agent");
    assert_eq!(stats.snapshot().rejected, 3);
}

mod properties {
    use proptest::prelude::*;

    use super::*;
    use crate::strategies;

    proptest! {
        /// What passes the assignment bound has a step count an agent can hold and iterate.
        #[test]
        fn an_assignment_in_bounds_has_a_bounded_step_count(a in strategies::assignment()) {
            if assignment(&a).is_ok() {
                let steps = a.duration_s / a.dt_s;
                prop_assert!(steps.is_finite() && steps <= MAX_STEPS as f64, "{steps}");
            }
        }

        #[test]
        fn random_messages_are_checked_without_panicking(
            r in strategies::mission_request(),
            s in strategies::agent_state(),
        ) {
            let _ = r.check_bounds();
            if s.check_bounds().is_ok() {
                prop_assert!(s.state.iter().all(|x| x.is_finite()));
            }
        }
    }
}

#[test]
fn refused_numbers_read_as_written() {
    let reason = |x: f64| positive("duration_s", x, MAX_DURATION_S).expect_err("refused").reason;
    assert_eq!(reason(1e300), "must be a finite number in (0, 86400], got 1e300");
    assert_eq!(reason(-1e-20), "must be a finite number in (0, 86400], got -1e-20");
    assert_eq!(reason(-0.0), "must be a finite number in (0, 86400], got -0");
    assert_eq!(reason(f64::NAN), "must be a finite number in (0, 86400], got NaN");
    assert_eq!(reason(100_000.5), "must be a finite number in (0, 86400], got 100000.5");
}

#[test]
fn a_mission_number_a_day_ahead_of_the_clock_is_refused() {
    let now = 1_765_000_000_000;
    assert!(mission_number("mission", 1, now).is_ok());
    assert!(mission_number("mission", now + MAX_MISSION_AHEAD_MS, now).is_ok());
    let e = mission_number("mission", u64::MAX, now).expect_err("u64::MAX is refused");
    assert_eq!(e.field, "mission");
    assert!(mission_number("mission", now + MAX_MISSION_AHEAD_MS + 1, now).is_err());
    // A clock near the end of time saturates instead of wrapping.
    assert!(mission_number("mission", u64::MAX, u64::MAX - 5).is_ok());
}
