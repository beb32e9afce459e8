use super::*;

#[test]
fn the_default_body_flies_path1_in_the_scenarios_own_geometry() {
    let spec = mission(&MissionBody::default(), &[]).unwrap();
    assert_eq!(spec.scenario, "path1");
    assert_eq!(spec.controller, "hinf");
    assert_eq!(spec.followers, 1);
    assert_eq!(spec.clock, ClockMode::Realtime);
    assert_eq!(spec.publish_every_steps, DEFAULT_PUBLISH_EVERY_STEPS);
    let FormationSpec::Explicit(gs) = spec.formation else { panic!("explicit expected") };
    let s = Scenario::named("path1").unwrap();
    assert_eq!(
        gs,
        vec![wire::Geometry {
            d_m: s.geometry.d_m,
            rho_rad: s.geometry.rho_rad,
            sigma_rad: s.geometry.sigma_rad
        }]
    );
}

#[test]
fn the_core_messages_come_through_unchanged() {
    let body = MissionBody { gamma: Some(1.0), ..MissionBody::default() };
    let AppError::Invalid { field, reason } = mission(&body, &[]).unwrap_err() else { panic!() };
    assert_eq!(field, "gamma");
    assert_eq!(reason, GainError::Gamma(1.0).to_string());
}

#[test]
fn a_known_leader_and_a_named_shape_pass() {
    let body = MissionBody {
        leader: Some(3),
        followers: Some(4),
        formation: Some(FormationBody { shape: Some("ring".into()), spacing_m: Some(3.0), geometry: None }),
        clock: Some(ClockBody::Lockstep),
        ..MissionBody::default()
    };
    let spec = mission(&body, &[AgentId(3)]).unwrap();
    assert_eq!(spec.leader, Some(AgentId(3)));
    assert_eq!(spec.formation, FormationSpec::Shape { name: "ring".into(), spacing_m: 3.0 });
    assert_eq!(spec.clock, ClockMode::Lockstep);
}

#[test]
fn parse_names_nested_unknown_fields() {
    let e = parse::<MissionBody>(br#"{"formation":{"shape":"v","spacng_m":1}}"#).unwrap_err();
    let AppError::Malformed { field, .. } = e else { panic!() };
    assert_eq!(field, "formation.spacng_m");
}

#[test]
fn a_campaign_takes_integral_numbers_where_it_counts() {
    use sim::campaign::CampaignConfig;
    // Schemathesis found `"samples": 2654.0` (an `integer` to JSON Schema) answered 400.
    let body = br#"{"samples": 2654.0, "seed": 8217.0, "mission": {"followers": 2.0, "duration_s": 30, "dt_s": 0.001}}"#;
    let c: CampaignConfig = parse_integral(body).expect("integral numbers");
    assert_eq!((c.samples, c.seed, c.mission.followers), (Some(2654), Some(8217), Some(2)));
    assert_eq!((c.mission.duration_s, c.mission.dt_s), (Some(30.0), Some(0.001)), "floats stay floats");
    let e = parse_integral::<CampaignConfig>(br#"{"samples": 2654.5}"#).unwrap_err();
    assert!(matches!(e, AppError::Malformed { ref field, .. } if field == "samples"), "{e:?}");
    for beyond in ["1e300", "-1.0", "9007199254740994.0"] {
        let body = format!(r#"{{"samples": {beyond}}}"#);
        assert!(parse_integral::<CampaignConfig>(body.as_bytes()).is_err(), "{beyond}");
    }
    let e = parse_integral::<CampaignConfig>(br#"{"sample": 1}"#).unwrap_err();
    assert!(matches!(e, AppError::Malformed { ref field, .. } if field == "sample"), "{e:?}");
    let mut zero = serde_json::json!([-0.0, 0.0]);
    integral(&mut zero);
    assert!(zero[0].as_f64().is_some_and(|x| x.is_sign_negative()) && zero[1].is_i64(), "{zero}");
}

#[test]
fn a_body_must_be_a_json_object() {
    for body in [&b"[]"[..], b"  [1, 2]", b"null", b"3", b""] {
        let e = parse::<MissionBody>(body).unwrap_err();
        assert!(matches!(e, AppError::Malformed { ref field, .. } if field == "body"), "{body:?}: {e:?}");
    }
    assert!(parse::<MissionBody>(b" {}").is_ok());
}
