//! One test per transition of the ladder, named as the rule it checks.

use super::*;

const ME: AgentId = AgentId(2);

fn at(x: f64, y: f64, z: f64) -> State {
    State::at_rest(Vector3::new(x, y, z), 0.25)
}

fn fence(on_breach: BreachAction) -> Geofence {
    Geofence { min_m: [-5.0, -5.0, -1.0], max_m: [5.0, 5.0, 4.0], on_breach }
}

fn params(on_breach: BreachAction) -> Failsafe {
    Failsafe { land_after_ms: 1000, geofence: Some(fence(on_breach)), ..Failsafe::DEFAULT }
}

fn flying(on_breach: BreachAction) -> ModeMachine {
    let mut m = ModeMachine::new(ME, params(on_breach));
    m.handle_start();
    assert_eq!(m.mode(), Mode::Flying);
    m
}

fn target(x: f64, y: f64, z: f64) -> Target {
    Target::hold(Vector3::new(x, y, z), 0.0)
}

fn events(m: &mut ModeMachine) -> Vec<EventKind> {
    std::iter::from_fn(|| m.poll_event()).collect()
}

fn fly_target(g: Guidance) -> Target {
    match g {
        Guidance::Fly(t) => t,
        Guidance::Idle => panic!("rotors idle, expected a target"),
    }
}

#[test]
fn waiting_starts_flying_and_tracks_the_target_unchanged() {
    let mut m = ModeMachine::new(ME, params(BreachAction::Hold));
    assert_eq!(m.mode(), Mode::Waiting);
    m.handle_start();
    let t = Target { v: Vector3::new(0.1, 0.2, 0.3), ..target(1.0, 2.0, 3.0) };
    assert_eq!(m.guide(0.0, &at(0.0, 0.0, 1.0), t), Guidance::Fly(t), "bit for bit the flight target");
    assert!(events(&mut m).is_empty());
}

#[test]
fn stale_leader_holds_where_it_is() {
    let mut m = flying(BreachAction::Hold);
    m.handle_leader(3.0, &at(1.0, 1.0, 2.0), true);
    assert_eq!(m.mode(), Mode::Hold);
    assert_eq!(m.hold_reason(), Some(HoldReason::LeaderStale));
    assert_eq!(events(&mut m), [EventKind::Hold(ME)]);
    let g = fly_target(m.guide(3.1, &at(1.1, 1.0, 2.0), target(4.0, 4.0, 3.0)));
    assert_eq!(g.p, Vector3::new(1.0, 1.0, 2.0));
    assert_eq!(g.psi_rad, 0.25);
}

#[test]
fn fresh_leader_resumes() {
    let mut m = flying(BreachAction::Hold);
    m.handle_leader(3.0, &at(1.0, 1.0, 2.0), true);
    events(&mut m);
    m.handle_leader(3.2, &at(1.0, 1.0, 2.0), false);
    assert_eq!(m.mode(), Mode::Flying);
    assert_eq!(events(&mut m), [EventKind::Resumed(ME)]);
}

#[test]
fn hold_too_long_lands() {
    let mut m = flying(BreachAction::Hold);
    let here = at(1.0, 1.0, 2.0);
    m.handle_leader(3.0, &here, true);
    events(&mut m);
    m.guide(3.999, &here, target(0.0, 0.0, 0.0));
    assert_eq!(m.mode(), Mode::Hold, "not before land_after_ms");
    let g = fly_target(m.guide(4.0, &here, target(0.0, 0.0, 0.0)));
    assert_eq!(m.mode(), Mode::Landing);
    assert_eq!(events(&mut m), [EventKind::Landing { agent: ME, reason: LandReason::HoldTimeout }]);
    assert_eq!((g.p, g.v), (here.p, Vector3::new(0.0, 0.0, -0.5)), "descends from where it held");
}

#[test]
fn an_isolated_leader_holds_for_its_own_reason_resumes_when_heard_and_lands_when_not() {
    let mut m = flying(BreachAction::Hold);
    let here = at(1.0, 1.0, 2.0);
    m.handle_isolation(3.0, &here, true);
    assert_eq!(m.hold_reason(), Some(HoldReason::Isolated));
    assert_eq!(events(&mut m), [EventKind::Hold(ME)]);
    m.handle_leader(3.1, &here, false);
    assert_eq!(m.hold_reason(), Some(HoldReason::Isolated), "a fresh leader sample does not end isolation");
    m.handle_isolation(3.2, &here, false);
    assert_eq!((m.mode(), events(&mut m)), (Mode::Flying, vec![EventKind::Resumed(ME)]));
    m.handle_isolation(5.0, &here, true);
    events(&mut m);
    m.guide(6.0, &here, target(0.0, 0.0, 0.0));
    assert_eq!(m.mode(), Mode::Landing, "after land_after_ms, as for a stale leader");
    assert_eq!(events(&mut m), [EventKind::Landing { agent: ME, reason: LandReason::HoldTimeout }]);
}

#[test]
fn landing_descends_at_the_land_speed_to_below_the_ground() {
    let mut m = flying(BreachAction::Hold);
    m.handle_estop(10.0, &at(1.0, 2.0, 2.0), EStopAction::Land);
    let g = fly_target(m.guide(11.0, &at(1.0, 2.0, 1.6), target(0.0, 0.0, 0.0)));
    assert_eq!(g.p, Vector3::new(1.0, 2.0, 1.5), "0.5 m/s for 1 s");
    assert_eq!(g.psi_rad, 0.25, "keeps its heading");
    let g = fly_target(m.guide(20.0, &at(1.0, 2.0, 0.05), target(0.0, 0.0, 0.0)));
    assert_eq!((g.p[2], g.v[2]), (-LAND_BELOW_M, 0.0), "the ramp stops under the ground");
}

#[test]
fn touchdown_is_landed_with_rotors_idle() {
    let mut m = flying(BreachAction::Hold);
    m.handle_estop(10.0, &at(1.0, 2.0, 2.0), EStopAction::Land);
    events(&mut m);
    assert_eq!(m.guide(14.0, &at(1.0, 2.0, 0.0), target(0.0, 0.0, 0.0)), Guidance::Idle);
    assert_eq!(m.mode(), Mode::Landed);
    assert_eq!(events(&mut m), [EventKind::Landed(ME)]);
    assert_eq!(m.guide(15.0, &at(1.0, 2.0, 0.0), target(0.0, 0.0, 3.0)), Guidance::Idle, "stays down");
}

#[test]
fn estop_lands_from_any_flying_mode() {
    for setup in [
        (|m: &mut ModeMachine| m.handle_leader(1.0, &at(0.0, 0.0, 1.0), true)) as fn(&mut ModeMachine),
        |_| {},
        |m| {
            m.guide(1.0, &at(0.0, 0.0, 1.0), target(9.0, 0.0, 1.0));
        },
    ] {
        let mut m = flying(BreachAction::Hold);
        setup(&mut m);
        events(&mut m);
        m.handle_estop(2.0, &at(0.0, 0.0, 1.0), EStopAction::Land);
        assert_eq!(m.mode(), Mode::Landing);
        assert_eq!(events(&mut m), [EventKind::Landing { agent: ME, reason: LandReason::EStop }]);
    }
}

#[test]
fn estop_before_the_start_lands_instead_of_taking_off() {
    let mut m = ModeMachine::new(ME, params(BreachAction::Hold));
    m.handle_estop(0.0, &at(0.0, 0.0, 0.0), EStopAction::Land);
    m.handle_start();
    assert_eq!(m.mode(), Mode::Landing, "the start does not lift it off again");
    assert_eq!(m.guide(0.0, &at(0.0, 0.0, 0.0), target(0.0, 0.0, 2.0)), Guidance::Idle);
    assert_eq!(m.mode(), Mode::Landed);
}

#[test]
fn estop_cut_idles_the_rotors_at_once_and_overrides_a_landing() {
    let mut m = flying(BreachAction::Hold);
    m.handle_estop(1.0, &at(0.0, 0.0, 2.0), EStopAction::Land);
    m.handle_estop(1.1, &at(0.0, 0.0, 1.9), EStopAction::Cut);
    assert_eq!(
        events(&mut m),
        [
            EventKind::Landing { agent: ME, reason: LandReason::EStop },
            EventKind::Landing { agent: ME, reason: LandReason::Cut }
        ]
    );
    assert_eq!(m.guide(1.2, &at(0.0, 0.0, 1.8), target(0.0, 0.0, 2.0)), Guidance::Idle);
    assert_eq!(m.mode(), Mode::Landing, "falling");
    m.handle_estop(1.3, &at(0.0, 0.0, 1.5), EStopAction::Land);
    assert_eq!(m.guide(1.3, &at(0.0, 0.0, 1.5), target(0.0, 0.0, 2.0)), Guidance::Idle, "a cut stays cut");
    assert!(events(&mut m).is_empty());
    m.guide(2.0, &at(0.0, 0.0, 0.0), target(0.0, 0.0, 2.0));
    assert_eq!(m.mode(), Mode::Landed);
}

#[test]
fn a_new_epoch_ends_a_hold_but_not_a_landing() {
    let mut m = flying(BreachAction::Hold);
    m.handle_leader(1.0, &at(0.0, 0.0, 1.0), true);
    m.handle_reassigned(params(BreachAction::Hold));
    assert_eq!(m.mode(), Mode::Flying);
    m.handle_estop(2.0, &at(0.0, 0.0, 1.0), EStopAction::Land);
    m.handle_reassigned(params(BreachAction::Hold));
    assert_eq!(m.mode(), Mode::Landing);
}

#[test]
fn target_outside_the_fence_holds_at_the_boundary_in_the_same_step() {
    let mut m = flying(BreachAction::Hold);
    let g = fly_target(m.guide(1.0, &at(4.9, 0.0, 1.0), target(5.2, 0.5, 1.0)));
    assert_eq!(g.p, Vector3::new(5.0, 0.5, 1.0), "the boundary point of the target");
    assert_eq!((m.mode(), m.hold_reason()), (Mode::Hold, Some(HoldReason::Geofence)));
    assert_eq!(
        events(&mut m),
        [EventKind::GeofenceBreach { agent: ME, position_m: [5.0, 0.5, 1.0], action: BreachAction::Hold }]
    );
    let g = fly_target(m.guide(1.001, &at(4.9, 0.0, 1.0), target(5.3, 0.6, 1.0)));
    assert_eq!(g.p, Vector3::new(5.0, 0.5, 1.0), "holds there");
    assert!(events(&mut m).is_empty(), "one event per breach");
}

#[test]
fn fast_toward_the_fence_stops_where_it_can_brake() {
    let mut m = flying(BreachAction::Hold);
    let mut here = at(4.5, 0.0, 1.0);
    here.v = Vector3::new(2.0, 0.0, 0.0);
    let g = fly_target(m.guide(1.0, &here, target(4.6, 0.0, 1.0)));
    assert_eq!(m.hold_reason(), Some(HoldReason::Geofence), "4.5 + 2 x 0.3 m is beyond x = 5");
    assert_eq!(g.p, Vector3::new(5.0, 0.0, 1.0), "the boundary, before the target got there");
    here.v = Vector3::new(1.0, 0.0, 0.0);
    let mut m = flying(BreachAction::Hold);
    let t = target(4.6, 0.0, 1.0);
    assert_eq!(m.guide(1.0, &here, t), Guidance::Fly(t), "braking at 4.8 m: no breach");
}

#[test]
fn target_back_inside_the_fence_resumes() {
    let mut m = flying(BreachAction::Hold);
    m.guide(1.0, &at(4.9, 0.0, 1.0), target(5.2, 0.5, 1.0));
    events(&mut m);
    let t = target(4.0, 0.0, 1.0);
    assert_eq!(m.guide(2.0, &at(4.99, 0.0, 1.0), t), Guidance::Fly(t));
    assert_eq!(events(&mut m), [EventKind::Resumed(ME)]);
}

#[test]
fn pushed_outside_the_fence_flies_back_to_the_boundary() {
    let mut m = flying(BreachAction::Hold);
    let g = fly_target(m.guide(1.0, &at(0.0, -5.5, 1.0), target(0.0, -4.0, 1.0)));
    assert_eq!(g.p, Vector3::new(0.0, -5.0, 1.0));
    let g = fly_target(m.guide(1.1, &at(0.0, -5.2, 1.0), target(0.0, -4.0, 1.0)));
    assert_eq!(g.p, Vector3::new(0.0, -5.0, 1.0), "no resume while still outside");
}

#[test]
fn breach_with_land_or_abort_lands_at_the_boundary() {
    for action in [BreachAction::Land, BreachAction::Abort] {
        let mut m = flying(action);
        let g = fly_target(m.guide(1.0, &at(4.9, 0.0, 2.0), target(6.0, 0.0, 2.0)));
        assert_eq!(m.mode(), Mode::Landing);
        assert_eq!(g.p, Vector3::new(5.0, 0.0, 2.0));
        assert_eq!(
            events(&mut m),
            [
                EventKind::GeofenceBreach { agent: ME, position_m: [5.0, 0.0, 2.0], action },
                EventKind::Landing { agent: ME, reason: LandReason::Geofence }
            ]
        );
    }
}

#[test]
fn no_fence_no_breach() {
    let mut m = ModeMachine::new(ME, Failsafe::DEFAULT);
    m.handle_start();
    let t = target(1e6, 0.0, 1.0);
    assert_eq!(m.guide(1.0, &at(0.0, 0.0, 1.0), t), Guidance::Fly(t));
}

#[test]
fn approaching_neighbour_holds_before_the_separation_is_violated() {
    let mut m = flying(BreachAction::Hold);
    let here = at(0.0, 0.0, 1.0);
    let far =
        Neighbour { agent: AgentId(5), p: Vector3::new(1.0, 0.0, 1.0), v: Vector3::zeros(), silent: false };
    m.handle_neighbours(1.0, &here, &[far]);
    assert_eq!(m.mode(), Mode::Flying, "1 m away and still");
    // 0.6 m away, closing at 1 m/s: 0.1 m in 0.5 s.
    let closing = Neighbour { v: Vector3::new(-1.0, 0.0, 0.0), p: Vector3::new(0.6, 0.0, 1.0), ..far };
    m.handle_neighbours(1.1, &here, &[far, closing]);
    assert_eq!(m.hold_reason(), Some(HoldReason::Separation { neighbour: AgentId(5) }));
    assert_eq!(
        events(&mut m),
        [EventKind::SeparationViolation { agent: ME, neighbour: AgentId(5), distance_m: 0.6 }]
    );
    assert_eq!(fly_target(m.guide(1.2, &here, target(3.0, 0.0, 1.0))).p, here.p, "stops approaching");
}

/// Agent 5, still, at `x` on the x axis 1 m up.
fn still_neighbour_at_x(x: f64) -> Neighbour {
    Neighbour { agent: AgentId(5), p: Vector3::new(x, 0.0, 1.0), v: Vector3::zeros(), silent: false }
}

#[test]
fn separation_hold_resumes_once_clear_by_the_hysteresis() {
    let mut m = flying(BreachAction::Hold);
    let here = at(0.0, 0.0, 1.0);
    let n = still_neighbour_at_x;
    m.handle_neighbours(1.0, &here, &[n(0.25)]);
    events(&mut m);
    m.handle_neighbours(1.5, &here, &[n(0.5)]);
    assert_eq!(m.mode(), Mode::Hold, "0.5 m < 2 x 0.3 m");
    m.handle_neighbours(2.0, &here, &[n(0.7)]);
    assert_eq!(m.mode(), Mode::Flying);
    assert_eq!(events(&mut m), [EventKind::Resumed(ME)]);
}

#[test]
fn receding_neighbour_is_no_violation() {
    let mut m = flying(BreachAction::Hold);
    let n = Neighbour {
        agent: AgentId(5),
        p: Vector3::new(0.35, 0.0, 1.0),
        v: Vector3::new(2.0, 0.0, 0.0),
        silent: false,
    };
    m.handle_neighbours(1.0, &at(0.0, 0.0, 1.0), &[n]);
    assert_eq!(m.mode(), Mode::Flying);
}

/// The soak's bug: a new leader flew into the place of a stopped (silent) old leader. A silent
/// neighbour is the column from where it was last seen to the ground.
#[test]
fn a_silent_neighbour_is_an_obstacle_down_to_the_ground() {
    let silent =
        Neighbour { agent: AgentId(5), p: Vector3::new(0.0, 0.0, 2.0), v: Vector3::zeros(), silent: true };
    // 1 m below it and 0.2 m to the side: 0.2 m from the column it may be descending along.
    let mut m = flying(BreachAction::Hold);
    m.handle_neighbours(1.0, &at(0.2, 0.0, 1.0), &[silent]);
    assert_eq!(m.hold_reason(), Some(HoldReason::Separation { neighbour: AgentId(5) }));
    let [EventKind::SeparationViolation { distance_m, .. }] = events(&mut m)[..] else { panic!("one event") };
    assert!((distance_m - 0.2).abs() < 1e-12, "{distance_m}");
    // Approaching its top from the side at 1 m/s: held 0.4 m off, before the 0.3 m.
    let mut m = flying(BreachAction::Hold);
    let mut here = at(-0.4, 0.0, 2.0);
    here.v = Vector3::new(1.0, 0.0, 0.0);
    m.handle_neighbours(1.0, &here, &[silent]);
    assert_eq!(m.mode(), Mode::Hold);
    // Above it, clear by 0.7 m: no obstacle (it is not climbing).
    let mut m = flying(BreachAction::Hold);
    m.handle_neighbours(1.0, &at(0.0, 0.0, 2.7), &[silent]);
    assert_eq!(m.mode(), Mode::Flying);
    // The same neighbour, not silent, is a point: 1 m below it is clear.
    let mut m = flying(BreachAction::Hold);
    m.handle_neighbours(1.0, &at(0.2, 0.0, 1.0), &[Neighbour { silent: false, ..silent }]);
    assert_eq!(m.mode(), Mode::Flying);
}

/// Two agents holding closer than the hysteresis would hold for ever: each backs off until it
/// is clear, then resumes.
#[test]
fn a_separation_hold_backs_off_from_a_neighbour_too_near_to_clear() {
    let mut m = flying(BreachAction::Hold);
    let here = at(0.0, 0.0, 1.0);
    let n = still_neighbour_at_x;
    m.handle_neighbours(1.0, &here, &[n(0.18)]);
    assert_eq!(fly_target(m.guide(1.0, &here, target(3.0, 0.0, 1.0))).p, here.p, "first it stops");
    m.handle_neighbours(1.01, &here, &[n(0.18)]);
    let back = fly_target(m.guide(1.01, &here, target(3.0, 0.0, 1.0))).p;
    assert!((back - Vector3::new(-0.42, 0.0, 1.0)).norm() < 1e-12, "away from it to 2 x 0.3 m: {back}");
    // Backed off and still: clear, it resumes.
    m.handle_neighbours(2.0, &at(-0.42, 0.0, 1.0), &[n(0.18)]);
    assert_eq!(m.mode(), Mode::Flying);
}

#[test]
fn a_silent_vehicle_is_aloft_for_its_own_ladder_and_its_descent() {
    let params = Failsafe { land_after_ms: 5000, land_speed_mps: 0.5, ..Failsafe::DEFAULT };
    let aloft = Aloft::new(&params, 500);
    // 0.5 s until it holds, 5 s until it lands, 2 m at 0.5 m/s, and the margin.
    assert!((aloft.bound_s(2.0) - (0.5 + 5.0 + 4.0 + ALOFT_MARGIN_S)).abs() < 1e-12);
    assert!((aloft.bound_s(-1.0) - (5.5 + ALOFT_MARGIN_S)).abs() < 1e-12, "on (or below) the ground");
}

#[test]
fn non_finite_command_holds_then_lands() {
    let mut m = flying(BreachAction::Hold);
    m.handle_fault(1.0, &at(0.0, 0.0, 1.0));
    assert_eq!(m.hold_reason(), Some(HoldReason::Fault));
    assert_eq!(events(&mut m), [EventKind::Hold(ME)]);
    m.guide(2.0, &at(0.0, 0.0, 1.0), target(0.0, 0.0, 1.0));
    assert_eq!(m.mode(), Mode::Landing);
}

#[test]
fn mission_end_is_done_unless_landing() {
    let mut m = flying(BreachAction::Hold);
    m.handle_finished();
    assert_eq!(m.mode(), Mode::Done);
    let mut m = flying(BreachAction::Hold);
    m.handle_estop(1.0, &at(0.0, 0.0, 1.0), EStopAction::Land);
    m.handle_finished();
    assert_eq!(m.mode(), Mode::Landing, "a landing goes on to the ground");
    m.handle_estop(1.0, &at(0.0, 0.0, 1.0), EStopAction::Cut);
}
