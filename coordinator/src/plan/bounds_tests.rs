//! Extreme values at the coordinator's entry point (the command queryable's `Start` and
//! `Reform`): each is refused with a reason naming the field, before anything is sized by it;
//! random requests never panic the planner, and what it accepts only produces assignments
//! within the bounds every agent checks.

use proptest::prelude::*;
use wire::bounds::{self, MAX_DURATION_S};
use wire::{strategies, AgentId, FormationSpec, Geometry, MissionRequest, MissionSpec, WaypointReference};

use super::tests::spec;
use super::*;
use crate::mission::Mission;

fn ids(n: u32) -> Vec<AgentId> {
    (1..=n).map(AgentId).collect()
}

#[test]
fn extreme_values_are_refused_naming_the_field() {
    let refuse = |f: &dyn Fn(&mut MissionSpec), word: &str| {
        let mut s = spec();
        f(&mut s);
        let reason = plan(&s, &ids(4)).expect_err("refused");
        assert!(reason.contains(word), "{reason:?} should mention {word:?}");
    };
    for x in [1e300, -1e300, -0.0, 0.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        refuse(&|s| s.duration_s = Some(x), "duration_s");
        refuse(&|s| s.formation = FormationSpec::Shape { name: "line".into(), spacing_m: x }, "spacing_m");
        refuse(
            &|s| {
                s.formation =
                    FormationSpec::Explicit(vec![Geometry { d_m: x, rho_rad: 0.0, sigma_rad: 0.0 }; 3])
            },
            "formation.Explicit[0].d_m",
        );
    }
    refuse(&|s| s.gamma = Some(1e300), "gamma");
    refuse(&|s| s.followers = u32::MAX, "followers");
    refuse(&|s| s.followers = 0, "followers");
    refuse(&|s| s.publish_every_steps = u32::MAX, "publish_every_steps");
    refuse(&|s| s.publish_every_steps = 0, "publish_every_steps");
    let g = Geometry { d_m: 2.0, rho_rad: 0.0, sigma_rad: 0.0 };
    refuse(&|s| s.formation = FormationSpec::Explicit(vec![g; 100_000]), "formation.Explicit");
    refuse(
        &|s| {
            s.scenario = "waypoints".into();
            s.reference = Some(WaypointReference { points_m: vec![[0.0; 3]; 100_000], cruise_mps: 1.0 });
        },
        "reference.points_m",
    );
    refuse(&|s| s.scenario = "p".repeat(100_000), "scenario");
}

#[test]
fn followers_beyond_the_live_roster_are_refused_before_the_formation_is_laid_out() {
    let mut s = spec();
    s.followers = bounds::MAX_FOLLOWERS;
    s.formation = FormationSpec::Shape { name: "line".into(), spacing_m: 1.0 };
    assert!(plan(&s, &ids(4)).expect_err("refused").contains("not enough agents"));
}

#[test]
fn a_waypoint_path_longer_than_the_maximum_duration_is_refused() {
    let mut s = spec();
    s.scenario = "waypoints".into();
    s.duration_s = None;
    // 1000 legs of 17 km at 1 cm/s: years of flight.
    let far = |i: usize| if i.is_multiple_of(2) { [-1e4; 3] } else { [1e4; 3] };
    s.reference = Some(WaypointReference { points_m: (0..1000).map(far).collect(), cruise_mps: 0.01 });
    let reason = plan(&s, &ids(4)).expect_err("refused");
    assert!(
        reason.contains(&format!("duration_s: must be a finite number in (0, {MAX_DURATION_S}]")),
        "{reason}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn random_requests_plan_without_panicking_and_yield_assignments_in_bounds(
        request in strategies::mission_request(),
        live in 0u32..8,
    ) {
        let live = ids(live);
        match request {
            MissionRequest::Start(s) => {
                if let Ok(p) = plan(&s, &live) {
                    prop_assert_eq!(p.followers.len(), s.followers as usize);
                    prop_assert_eq!(p.geometries.len(), p.followers.len());
                    prop_assert_eq!(p.starts.len(), p.followers.len() + 1);
                    let mission = Mission::new(1, 1, p, std::time::Instant::now());
                    prop_assert!(mission.next_tick(None).is_some());
                    for agent in mission.members() {
                        let a = mission.assignment(agent).expect("a planned mission");
                        prop_assert_eq!(bounds::assignment(&a), Ok(()), "{:?}", a);
                    }
                }
            }
            MissionRequest::Reform { formation, leader, .. } => {
                let scenario = Scenario::named("path1").expect("path1");
                let current = FormationSpec::Shape { name: "line".into(), spacing_m: 2.0 };
                let followers = [AgentId(2), AgentId(3), AgentId(4)];
                if formation.as_ref().is_none_or(|f| bounds::formation("formation", f).is_ok()) {
                    let _ = reform((&current, AgentId(1), &followers), &scenario, |_| true, formation.as_ref(), leader);
                }
            }
            MissionRequest::Stop { .. } | MissionRequest::Status { .. } => {}
        }
    }

    #[test]
    fn metrics_track_only_the_missions_members(states in proptest::collection::vec(strategies::agent_state(), 1..40)) {
        let mut mission = Mission::new(7, 1, plan(&spec(), &ids(4)).expect("plan"), std::time::Instant::now());
        for mut s in states {
            s.mission = 7;
            mission.observe(&s);
        }
        let members = mission.members();
        prop_assert!(mission.metrics.agents.keys().all(|id| members.contains(id)));
        prop_assert!(serde_json::from_str::<serde_json::Value>(&mission.metrics_json()).is_ok());
    }
}
