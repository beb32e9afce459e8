//! Proptest strategies over the wire types (feature `strategies`), for property tests of every
//! receiver: values mix the plausible (so that planning goes deep) with the extreme (NaN,
//! infinities, 1e300, negative zero, `u32::MAX`, long lists, unknown names).

use proptest::collection::vec;
use proptest::prelude::*;

use crate::agent_to_all::{AgentState, Health, Mode};
use crate::client_to_coordinator::{
    FormationSpec, HinfGainSet, HinfWeights, IbsGainSet, MissionRequest, MissionSpec,
};
use crate::common::{BreachAction, ClockMode, Failsafe, Geofence, Geometry, Role, WaypointReference};
use crate::coordinator_to_agent::{Assignment, ControllerSpec};
use crate::ids::AgentId;

/// A float: usually in `[-range, range]`, sometimes any bit pattern or a named extreme.
pub fn float(range: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => -range..=range,
        1 => any::<f64>(),
        1 => prop::sample::select(vec![0.0, -0.0, 1e300, -1e300, f64::NAN, f64::INFINITY, f64::NEG_INFINITY]),
    ]
}

/// A positive float, usually in `(0, max]`.
pub fn positive(max: f64) -> impl Strategy<Value = f64> {
    prop_oneof![6 => 1e-3..=max, 1 => float(max)]
}

fn axes(max: f64) -> impl Strategy<Value = [f64; 3]> {
    prop_oneof![
        3 => positive(max).prop_map(|x| [x; 3]),
        1 => [positive(max), positive(max), positive(max)],
    ]
}

/// Mostly a name of `known`, sometimes any short string.
pub fn name(known: &'static [&'static str]) -> impl Strategy<Value = String> {
    prop_oneof![4 => prop::sample::select(known).prop_map(str::to_owned), 1 => "[a-z0-9-]{0,80}"]
}

/// A small count, sometimes a huge one.
pub fn count(small: u32) -> impl Strategy<Value = u32> {
    prop_oneof![8 => 0..=small, 1 => any::<u32>(), 1 => Just(u32::MAX)]
}

pub fn agent_id() -> impl Strategy<Value = AgentId> {
    prop_oneof![8 => 0u32..12, 1 => any::<u32>()].prop_map(AgentId)
}

pub fn geometry() -> impl Strategy<Value = Geometry> {
    (positive(20.0), float(4.0), float(7.0)).prop_map(|(d_m, rho_rad, sigma_rad)| Geometry {
        d_m,
        rho_rad,
        sigma_rad,
    })
}

pub fn formation() -> impl Strategy<Value = FormationSpec> {
    prop_oneof![
        (name(&["line", "v", "column", "ring", "scenario", "star"]), positive(10.0))
            .prop_map(|(name, spacing_m)| FormationSpec::Shape { name, spacing_m }),
        vec(geometry(), 0..8).prop_map(FormationSpec::Explicit),
    ]
}

pub fn waypoints() -> impl Strategy<Value = WaypointReference> {
    (vec([float(50.0), float(50.0), float(50.0)], 0..6), positive(6.0))
        .prop_map(|(points_m, cruise_mps)| WaypointReference { points_m, cruise_mps })
}

fn clock() -> impl Strategy<Value = ClockMode> {
    prop_oneof![Just(ClockMode::Lockstep), Just(ClockMode::Realtime)]
}

pub fn mission_spec() -> impl Strategy<Value = MissionSpec> {
    let names = (
        name(&["path1", "path2", "square", "helix", "eight", "waypoints"]),
        name(&["hinf", "ibs"]),
        name(&["nominal", "disturbed", "plus30", "minus30", "leader-only", "mass20"]),
    );
    let numbers = (
        proptest::option::of(positive(5.0)),
        count(6),
        proptest::option::of(positive(30.0)),
        count(50),
        proptest::option::of(agent_id()),
        clock(),
    );
    let shape = (
        formation(),
        proptest::option::of(waypoints()),
        proptest::option::of((axes(30.0), axes(5.0), axes(5.0), axes(0.1))),
        proptest::option::of((axes(8.0), axes(8.0), axes(4.0), axes(0.5))),
        proptest::option::of((axes(4.0), axes(4.0), axes(2.0))),
    );
    // Boxed parts: the value tree of one flat tuple this wide overflows a test thread's stack.
    let safety = (proptest::option::of(failsafe()), proptest::option::of(axes(100.0)));
    (names.boxed(), numbers.boxed(), shape.boxed(), safety.boxed()).prop_map(
        |(
            (scenario, controller, circumstance),
            (gamma, followers, duration_s, publish_every_steps, leader, clock),
            (formation, reference, weights, gains, ibs),
            (failsafe, observer_rad_s),
        )| MissionSpec {
            scenario,
            controller,
            gamma: gamma.map(|g| 1.0 + g),
            formation,
            followers,
            leader,
            clock,
            duration_s,
            circumstance,
            publish_every_steps,
            reference,
            weights: weights.map(|(w1, w2, w3, w4)| HinfWeights { w1, w2, w3, w4 }),
            hinf_gains: gains.map(|(k_p, k_v, k_zeta, k_eta)| HinfGainSet { k_p, k_v, k_zeta, k_eta }),
            ibs_gains: ibs.map(|(b, c, k)| IbsGainSet { b, c, k }),
            failsafe,
            observer_rad_s,
        },
    )
}

fn breach_action() -> impl Strategy<Value = BreachAction> {
    prop_oneof![Just(BreachAction::Hold), Just(BreachAction::Land), Just(BreachAction::Abort)]
}

pub fn failsafe() -> impl Strategy<Value = Failsafe> {
    let fence = (
        [float(200.0), float(200.0), float(50.0)],
        [float(200.0), float(200.0), float(50.0)],
        breach_action(),
    )
        .prop_map(|(min_m, max_m, on_breach)| Geofence { min_m, max_m, on_breach });
    (0u32..20_000, positive(2.0), positive(5.0), proptest::option::of(fence)).prop_map(
        |(land_after_ms, min_separation_m, land_speed_mps, geofence)| Failsafe {
            land_after_ms,
            min_separation_m,
            land_speed_mps,
            geofence,
        },
    )
}

pub fn mission_request() -> impl Strategy<Value = MissionRequest> {
    prop_oneof![
        4 => mission_spec().prop_map(MissionRequest::Start),
        1 => any::<u64>().prop_map(|mission| MissionRequest::Stop { mission }),
        1 => proptest::option::of(any::<u64>()).prop_map(|mission| MissionRequest::Status { mission }),
        2 => (any::<u64>(), proptest::option::of(formation()), proptest::option::of(agent_id()))
            .prop_map(|(mission, formation, leader)| MissionRequest::Reform { mission, formation, leader }),
    ]
}

fn role() -> impl Strategy<Value = Role> {
    prop_oneof![Just(Role::Leader), Just(Role::Follower), Just(Role::Unassigned)]
}

fn mode() -> impl Strategy<Value = Mode> {
    prop_oneof![
        Just(Mode::Idle),
        Just(Mode::Waiting),
        Just(Mode::Flying),
        Just(Mode::Hold),
        Just(Mode::Done),
        Just(Mode::Landing),
        Just(Mode::Landed)
    ]
}

pub fn controller() -> impl Strategy<Value = ControllerSpec> {
    prop_oneof![
        (axes(8.0), axes(8.0), axes(4.0), axes(0.5))
            .prop_map(|(k_p, k_v, k_zeta, k_eta)| ControllerSpec::Hinf { k_p, k_v, k_zeta, k_eta }),
        (axes(4.0), axes(4.0), axes(2.0), axes(4.0), axes(0.5))
            .prop_map(|(b, c, k, k_zeta, k_eta)| ControllerSpec::Ibs { b, c, k, k_zeta, k_eta }),
        (axes(8.0), axes(8.0), axes(4.0), axes(0.5), axes(50.0)).prop_map(
            |(k_p, k_v, k_zeta, k_eta, observer_rad_s)| ControllerSpec::HinfI {
                k_p,
                k_v,
                k_zeta,
                k_eta,
                observer_rad_s
            }
        ),
    ]
}

pub fn assignment() -> impl Strategy<Value = Assignment> {
    let who = (any::<u64>(), any::<u64>(), agent_id(), agent_id(), role(), proptest::option::of(geometry()));
    let what = (
        controller(),
        name(&["path1", "path2", "square", "helix", "eight", "waypoints"]),
        [float(20.0), float(20.0), float(5.0)],
        float(4.0),
        positive(60.0),
        prop_oneof![4 => Just(1e-3), 1 => positive(0.05)],
    );
    let how = (
        clock(),
        count(50),
        name(&["nominal", "disturbed", "plus30", "minus30", "leader-only", "mass20"]),
        count(1000),
        proptest::option::of(waypoints()),
        proptest::option::of(([float(10.0), float(10.0), float(10.0)], positive(30.0))),
    );
    (who.boxed(), what.boxed(), how.boxed(), failsafe().boxed()).prop_map(
        |(
            (mission, epoch, agent, leader, role, geometry),
            (controller, scenario, start_position_m, start_yaw_rad, duration_s, dt_s),
            (clock, publish_every_steps, circumstance, leader_timeout_ms, reference, transition),
            failsafe,
        )| Assignment {
            mission,
            epoch,
            agent,
            leader,
            role,
            geometry,
            controller,
            scenario,
            start_position_m,
            start_yaw_rad,
            duration_s,
            dt_s,
            clock,
            publish_every_steps,
            circumstance,
            leader_timeout_ms,
            reference,
            failsafe,
            transition: transition
                .map(|(from_delta_m, duration_s)| crate::Transition { from_delta_m, duration_s }),
        },
    )
}

pub fn agent_state() -> impl Strategy<Value = AgentState> {
    let ids = (agent_id(), any::<u64>(), any::<u64>(), 0u64..200_000, float(200.0));
    let motion = (
        [float(50.0), float(50.0), float(50.0), float(5.0), float(5.0), float(5.0)],
        [float(0.5), float(0.5), float(10.0), float(3.0), float(3.0), float(3.0)],
        [float(20.0), float(20.0), float(20.0)],
        float(3.0),
        float(30.0),
    );
    let actuation = (positive(20.0), [float(0.5), float(0.5), float(0.5)], mode(), role(), any::<u64>());
    let rest =
        (any::<u64>(), any::<u64>(), proptest::option::of(any::<u32>()), proptest::option::of(float(10.0)));
    (ids, motion, actuation, rest).prop_map(
        |(
            (agent, mission, seq, step, time_s),
            (p_v, zeta_eta, accel_mps2, yaw_rate_rad_s, yaw_accel_rad_s2),
            (thrust_n, torque_nm, mode, role, epoch),
            (decode_errors, missed_deadlines, leader_age_ms, formation_error_m),
        )| {
            let mut state = [0.0; 12];
            state[..6].copy_from_slice(&p_v);
            state[6..].copy_from_slice(&zeta_eta);
            AgentState {
                agent,
                mission,
                seq,
                step,
                time_s,
                state,
                accel_mps2,
                yaw_rate_rad_s,
                yaw_accel_rad_s2,
                thrust_n,
                torque_nm,
                mode,
                health: Health {
                    decode_errors,
                    missed_deadlines,
                    leader_age_ms,
                    rejected_payloads: 0,
                    dropped_commands: 0,
                },
                role,
                epoch,
                formation_error_m,
            }
        },
    )
}
