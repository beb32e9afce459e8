use super::*;
use wire::ClockMode;

pub(crate) fn spec() -> MissionSpec {
    MissionSpec {
        scenario: "path1".into(),
        controller: "hinf".into(),
        gamma: None,
        formation: FormationSpec::Shape { name: SCENARIO_SHAPE.into(), spacing_m: 1.0 },
        followers: 3,
        leader: None,
        clock: ClockMode::Lockstep,
        duration_s: Some(2.0),
        circumstance: "nominal".into(),
        publish_every_steps: 10,
        reference: None,
        weights: None,
        hinf_gains: None,
        ibs_gains: None,
        failsafe: None,
        observer_rad_s: None,
    }
}

fn ids(n: u32) -> Vec<AgentId> {
    (1..=n).map(AgentId).collect()
}

#[test]
fn the_scenario_formation_matches_the_offline_runner() {
    let plan = plan(&spec(), &ids(5)).expect("plan");
    let offline = Scenario::named("path1").expect("path1").followers(3);
    assert_eq!(plan.leader, AgentId(1));
    assert_eq!(plan.followers, ids(4)[1..].to_vec());
    for (i, (g, p)) in offline.iter().enumerate() {
        assert_eq!(plan.geometries[i], Geometry::from(*g));
        assert_eq!(plan.starts[i + 1], <[f64; 3]>::from(*p));
    }
}

#[test]
fn invalid_requests_are_refused_with_a_reason() {
    let refuse = |f: &dyn Fn(&mut MissionSpec), live: u32, word: &str| {
        let mut s = spec();
        f(&mut s);
        let reason = plan(&s, &ids(live)).expect_err("refused");
        assert!(reason.contains(word), "{reason:?} should mention {word:?}");
    };
    refuse(&|s| s.scenario = "path9".into(), 4, "path9");
    refuse(&|s| s.circumstance = "windy".into(), 4, "windy");
    refuse(&|s| s.controller = "pid".into(), 4, "pid");
    refuse(&|s| s.gamma = Some(0.9), 4, "gamma: must be a finite number in [1.01, 1000]");
    refuse(&|s| s.gamma = Some(1.0), 4, "gamma");
    refuse(
        &|s| {
            let g = Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: 0.0 };
            s.formation = FormationSpec::Explicit(vec![g, g, g]);
        },
        4,
        "apart",
    );
    refuse(&|s| s.formation = FormationSpec::Shape { name: "star".into(), spacing_m: 1.0 }, 4, "star");
    refuse(&|_| {}, 3, "not enough agents");
    refuse(&|s| s.leader = Some(AgentId(9)), 4, "not live");
}

#[test]
fn a_waypoint_mission_flies_the_waypoint_path() {
    let mut s = spec();
    s.scenario = WAYPOINTS.into();
    s.reference =
        Some(wire::WaypointReference { points_m: vec![[0.0, 0.0, 1.0], [3.0, 0.0, 1.0]], cruise_mps: 1.0 });
    s.duration_s = None;
    let p = plan(&s, &ids(4)).expect("plan");
    assert_eq!(p.scenario.name, WAYPOINTS);
    assert_eq!(p.starts[0], [0.0, 0.0, 1.0], "the leader starts on the first point");
    // 2 s hold, 1.875 * 3 m / 1 m/s, plus the 4 s the waypoint scenario adds.
    assert!((p.duration_s - (2.0 + 5.625 + 4.0)).abs() < 1e-9, "{}", p.duration_s);
    assert!((p.scenario.reference.sample(100.0).p - Vector3::new(3.0, 0.0, 1.0)).norm() < 1e-12);
    let refuse = |f: &dyn Fn(&mut MissionSpec), word: &str| {
        let mut t = s.clone();
        f(&mut t);
        let reason = plan(&t, &ids(4)).expect_err("refused");
        assert!(reason.contains(word), "{reason:?} should mention {word:?}");
    };
    refuse(&|t| t.scenario = "path1".into(), "needs scenario \"waypoints\"");
    refuse(
        &|t| t.reference = Some(wire::WaypointReference { points_m: vec![[0.0; 3]], cruise_mps: 1.0 }),
        "reference.points_m: must be between 2 and 1000, got 1",
    );
    refuse(
        &|t| {
            t.reference = Some(wire::WaypointReference {
                points_m: vec![[0.0; 3], [f64::NAN, 0.0, 0.0]],
                cruise_mps: 1.0,
            })
        },
        "reference.points_m[1][0]: must be a finite number",
    );
    refuse(
        &|t| {
            t.reference =
                Some(wire::WaypointReference { points_m: vec![[0.0; 3], [1.0; 3]], cruise_mps: 0.0 })
        },
        "reference.cruise_mps",
    );
    s.reference = None;
    assert!(plan(&s, &ids(4)).expect_err("no such scenario").contains("waypoints"));
}

fn hinf(k_p: f64, k_v: [f64; 3]) -> wire::HinfGainSet {
    wire::HinfGainSet { k_p: [k_p; 3], k_v, k_zeta: [2.0; 3], k_eta: [0.2, 0.2, 0.25] }
}

#[test]
fn explicit_gains_are_checked_by_theorem_2_and_carried_as_given() {
    let mut s = spec();
    s.hinf_gains = Some(hinf(4.0, [4.5; 3]));
    let ControllerSpec::Hinf { k_v, k_eta, .. } = controller(&s).expect("admissible") else { panic!("hinf") };
    assert_eq!((k_v, k_eta), ([4.5; 3], [0.2, 0.2, 0.25]));
    s.hinf_gains = Some(hinf(4.0, [4.0, 3.1, 4.0]));
    assert_eq!(
        controller(&s).expect_err("violates (17)"),
        "gains fail Theorem 2: K_v on y: 3.1 < 4 required by (17)"
    );
    // A larger gamma needs less; a smaller one more: the same gains fail (15) at gamma 1.2.
    s.hinf_gains = Some(hinf(4.0, [4.5; 3]));
    s.gamma = Some(1.2);
    assert!(controller(&s).expect_err("violates (15)").contains("K_p on x: 4 < 6.27 required by (15)"));
}

#[test]
fn weights_shape_the_design_and_ibs_gains_are_validated() {
    let mut s = spec();
    s.weights = Some(wire::HinfWeights { w1: [27.0; 3], w2: [3.0; 3], w3: [4.0; 3], w4: [0.01; 3] });
    let ControllerSpec::Hinf { k_p, .. } = controller(&s).expect("design") else { panic!("hinf") };
    assert!((k_p[0] - 6.0).abs() < 1e-12, "sqrt(4/3 * 27) = 6, got {}", k_p[0]);
    s.weights = Some(wire::HinfWeights { w1: [12.0; 3], w2: [3.0; 3], w3: [4.0, 0.0, 4.0], w4: [0.01; 3] });
    assert!(controller(&s).expect_err("W3").contains("W3 on y must be > 0"));
    s.weights = None;
    s.controller = "ibs".into();
    s.ibs_gains = Some(wire::IbsGainSet { b: [3.0; 3], c: [2.0; 3], k: [1.0; 3] });
    let ControllerSpec::Ibs { b, k_zeta, .. } = controller(&s).expect("ibs") else { panic!("ibs") };
    assert_eq!((b, k_zeta), ([3.0; 3], [2.0; 3]));
    s.ibs_gains = Some(wire::IbsGainSet { b: [3.0; 3], c: [2.0, -1.0, 2.0], k: [1.0; 3] });
    assert!(controller(&s).expect_err("c").contains("IBS gains: c on y must be > 0"));
}

#[test]
fn hinf_i_is_designed_from_gamma_and_refused_by_its_named_conditions() {
    let mut s = spec();
    s.controller = "hinf-i".into();
    let ControllerSpec::HinfI { k_p, observer_rad_s, .. } = controller(&s).expect("design") else {
        panic!("hinf-i")
    };
    // Theorem 2 at gamma_T = sqrt 3: K_p = sqrt(3/2 * 12).
    assert!((k_p[0] - 18f64.sqrt()).abs() < 1e-12, "{}", k_p[0]);
    assert_eq!(observer_rad_s, [20.0; 3]);
    s.gamma = Some(1.3);
    assert!(controller(&s).expect_err("gamma").contains("(D1)"));
    s.gamma = None;
    s.hinf_gains =
        Some(wire::HinfGainSet { k_p: [5.0; 3], k_v: [5.0; 3], k_zeta: [3.0; 3], k_eta: [1.0; 3] });
    assert!(controller(&s).expect_err("explicit").contains("explicit gains are for hinf"));
    s.hinf_gains = None;
    s.controller = "ibs-unprotected".into();
    assert!(controller(&s).expect_err("offline").contains("offline comparison only"));
}

#[test]
fn reform_swaps_the_new_leader_with_the_old_and_lays_out_the_formation() {
    let scenario = Scenario::named("path1").expect("path1");
    let line = FormationSpec::Shape { name: "line".into(), spacing_m: 1.5 };
    let followers = [AgentId(2), AgentId(3), AgentId(4)];
    let current = (&line, AgentId(1), &followers[..]);
    let all_live = |_| true;
    let r = reform(current, &scenario, all_live, None, Some(AgentId(3))).expect("reform");
    assert_eq!(r.leader, AgentId(3));
    assert_eq!(
        r.followers,
        vec![AgentId(2), AgentId(1), AgentId(4)],
        "the old leader takes the new one's slot"
    );
    assert_eq!(r.geometries, geometries_for(&line, &scenario, 3).expect("line"));
    let ring = FormationSpec::Shape { name: "ring".into(), spacing_m: 2.0 };
    let r = reform(current, &scenario, all_live, Some(&ring), None).expect("new shape");
    assert_eq!((r.leader, r.followers.as_slice(), &r.formation), (AgentId(1), &followers[..], &ring));
    assert_eq!(
        reform(current, &scenario, all_live, None, Some(AgentId(1))).expect("same leader").followers,
        followers.to_vec()
    );
    let refuse = |formation: Option<&FormationSpec>,
                  leader: Option<AgentId>,
                  live: &dyn Fn(AgentId) -> bool,
                  word: &str| {
        let reason = reform(current, &scenario, live, formation, leader).expect_err("refused");
        assert!(reason.contains(word), "{reason:?} should mention {word:?}");
    };
    refuse(
        None,
        Some(AgentId(9)),
        &all_live,
        "leader 9 is not a member of the mission (members: 1, 2, 3, 4)",
    );
    refuse(None, Some(AgentId(3)), &|id| id != AgentId(3), "leader 3 is not live");
    let g = |sigma_rad| Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad };
    refuse(
        Some(&FormationSpec::Explicit(vec![g(0.0), g(1.0)])),
        None,
        &all_live,
        "2 geometries for 3 followers",
    );
    refuse(Some(&FormationSpec::Explicit(vec![g(0.0), g(1.0), g(1.01)])), None, &all_live, "apart");
    refuse(
        Some(&FormationSpec::Explicit(vec![g(0.0), g(1.0), Geometry { d_m: -1.0, ..g(2.0) }])),
        None,
        &all_live,
        "geometry 2: d must be",
    );
    refuse(Some(&FormationSpec::Shape { name: "line".into(), spacing_m: 0.1 }), None, &all_live, "apart");
    refuse(Some(&FormationSpec::Shape { name: "star".into(), spacing_m: 1.0 }), None, &all_live, "star");
}

#[test]
fn replanning_keeps_the_shape_for_fewer_followers() {
    let scenario = Scenario::named("path1").expect("path1");
    let line = FormationSpec::Shape { name: "line".into(), spacing_m: 1.0 };
    assert_eq!(geometries_for(&line, &scenario, 2).expect("line").len(), 2);
    let two = geometries_for(&spec().formation, &scenario, 2).expect("spread");
    assert_eq!(two, spread(&scenario.geometry, 2).into_iter().map(Geometry::from).collect::<Vec<_>>());
}

#[test]
fn hinf_i_takes_its_observer_bandwidth_and_only_hinf_i_has_one() {
    let live: Vec<AgentId> = (0..4).map(AgentId).collect();
    let with = |controller: &str, l: [f64; 3]| MissionSpec {
        controller: controller.into(),
        observer_rad_s: Some(l),
        ..spec()
    };
    let planned = plan(&with("hinf-i", [10.0, 20.0, 40.0]), &live).expect("a valid observer");
    let ControllerSpec::HinfI { observer_rad_s, .. } = planned.controller else { panic!("{planned:?}") };
    assert_eq!(observer_rad_s, [10.0, 20.0, 40.0]);
    // Over Zenoh the entry bound refuses it first (the REST layer names (D2), web tests).
    let refused = plan(&with("hinf-i", [10.0, 0.0, 10.0]), &live).expect_err("L = 0 on y");
    assert!(refused.contains("observer_rad_s.y"), "{refused}");
    let refused = plan(&with("hinf", [10.0; 3]), &live).expect_err("hinf has no observer");
    assert!(refused.contains("no observer"), "{refused}");
}
