//! Extreme values at every entry point of real processes (issue 10): the web's REST bodies and
//! query strings, and the coordinator's command queryable straight over Zenoh. Each value
//! (1e300, negative zero, NaN and infinity where the encoding allows, `u32::MAX`, `u64::MAX`,
//! empty and 100,000-element arrays) gets a 4xx or a refusal, each process answers the next
//! request, and a mission still flies to completion at the end.

#[path = "../src/web.rs"]
mod web_harness;

use std::time::Duration;

use integration_tests::{spec, Probe, Swarm};
use web_harness::WebProcess;
use wire::{
    AgentId, ClockMode, FormationSpec, Geometry, MissionReply, MissionRequest, MissionSpec, WaypointReference,
};

/// `{"reference":{"waypoints":[...n points...],"speed_mps":1}}`.
fn waypoints_body(n: usize) -> String {
    let points: Vec<String> = (0..n).map(|i| format!("[{i},0,1]")).collect();
    format!(r#"{{"reference":{{"waypoints":[{}],"speed_mps":1}}}}"#, points.join(","))
}

/// REST: (method, path, body) that must be answered 4xx.
fn rest_cases() -> Vec<(&'static str, String, String)> {
    let post = |body: &str| ("POST", "/api/missions".to_owned(), body.to_owned());
    let mut cases = vec![
        post(r#"{"duration_s":1e300}"#),
        post(r#"{"duration_s":-0.0}"#),
        post(r#"{"duration_s":1e400}"#),
        post(r#"{"gamma":-0.0}"#),
        post(r#"{"gamma":1e300}"#),
        post(r#"{"followers":4294967295}"#),
        post(r#"{"followers":4294967296}"#),
        post(r#"{"leader":4294967295}"#),
        post(r#"{"publish_every_steps":4294967295}"#),
        post(r#"{"formation":{"shape":"v","spacing_m":1e300}}"#),
        post(r#"{"formation":{"geometry":[]}}"#),
        post(r#"{"gains":{"k_p":1e300,"k_v":1,"k_zeta":1,"k_eta":1}}"#),
        post(r#"{"reference":{"waypoints":[],"speed_mps":1}}"#),
        post(&waypoints_body(100_000)),
        ("POST", "/api/missions/18446744073709551615/stop".into(), String::new()),
        ("POST", "/api/missions/18446744073709551616/stop".into(), String::new()),
        ("POST", "/api/missions/1/formation".into(), r#"{"leader":-0.0}"#.into()),
        ("POST", "/api/estop".into(), r#"{"agents":[4294967296]}"#.into()),
        ("GET", "/api/missions/-0".into(), String::new()),
        ("GET", "/api/telemetry?hz=1e-20".into(), String::new()),
        ("GET", "/api/telemetry?hz=1e300".into(), String::new()),
        ("GET", "/api/telemetry?hz=NaN".into(), String::new()),
    ];
    let long_formation: Vec<String> =
        (0..100_000).map(|i| format!(r#"{{"d_m":{},"rho_rad":0,"sigma_rad":0}}"#, 1 + i % 50)).collect();
    cases.push(post(&format!(r#"{{"formation":{{"geometry":[{}]}}}}"#, long_formation.join(","))));
    cases
}

/// Zenoh: requests that the coordinator must refuse.
fn zenoh_cases() -> Vec<MissionRequest> {
    let base = spec(1, ClockMode::Lockstep, 2.0, 1);
    let with = |f: &dyn Fn(&mut MissionSpec)| {
        let mut s = base.clone();
        f(&mut s);
        MissionRequest::Start(s)
    };
    let geometry = Geometry { d_m: 1.0, rho_rad: 0.0, sigma_rad: 0.0 };
    vec![
        with(&|s| s.duration_s = Some(1e300)),
        with(&|s| s.duration_s = Some(-0.0)),
        with(&|s| s.duration_s = Some(f64::NAN)),
        with(&|s| s.duration_s = Some(f64::INFINITY)),
        with(&|s| s.gamma = Some(f64::NEG_INFINITY)),
        with(&|s| s.gamma = Some(-0.0)),
        with(&|s| s.followers = u32::MAX),
        with(&|s| s.leader = Some(AgentId(u32::MAX))),
        with(&|s| s.publish_every_steps = u32::MAX),
        with(&|s| s.publish_every_steps = 0),
        with(&|s| s.formation = FormationSpec::Shape { name: "v".into(), spacing_m: f64::NAN }),
        with(&|s| s.formation = FormationSpec::Explicit(Vec::new())),
        with(&|s| s.formation = FormationSpec::Explicit(vec![geometry; 100_000])),
        with(&|s| {
            s.scenario = "waypoints".into();
            s.reference = Some(WaypointReference { points_m: Vec::new(), cruise_mps: 1.0 });
        }),
        with(&|s| {
            s.scenario = "waypoints".into();
            let points_m = (0..100_000).map(|i| [f64::from(i), 0.0, 1.0]).collect();
            s.reference = Some(WaypointReference { points_m, cruise_mps: 1.0 });
        }),
        with(&|s| s.scenario = "x".repeat(100_000)),
        MissionRequest::Stop { mission: u64::MAX },
        MissionRequest::Reform { mission: u64::MAX, formation: None, leader: Some(AgentId(u32::MAX)) },
        MissionRequest::Status { mission: Some(u64::MAX) },
    ]
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn extreme_values_are_refused_everywhere_and_every_process_keeps_serving() {
    let swarm = Swarm::start("extreme-values", 2);
    let web = WebProcess::start(&swarm.endpoint, &swarm.prefix, &[]).await;
    web.wait_present(2, Duration::from_secs(30)).await;
    let probe = Probe::connect(&swarm).await;
    probe.wait_roster(2, Duration::from_secs(30)).await;

    for (method, path, body) in rest_cases() {
        let answer = web.call(method, &path, &body).await;
        let shown = &body[..body.len().min(80)];
        assert!(
            (400..500).contains(&answer.status),
            "{method} {path} {shown}: {} {}",
            answer.status,
            answer.body
        );
        assert_eq!(web.call("GET", "/api/agents", "").await.status, 200, "web serves after {path} {shown}");
    }

    for request in zenoh_cases() {
        let shown = format!("{request:?}");
        let shown = &shown[..shown.len().min(120)];
        match probe.request(&request).await {
            MissionReply::Refused { reason } => assert!(!reason.is_empty(), "{shown}"),
            other => panic!("{shown}: not refused: {other:?}"),
        }
        assert!(
            matches!(probe.request(&MissionRequest::Status { mission: None }).await, MissionReply::Status(_)),
            "the coordinator serves after {shown}"
        );
    }

    let short = r#"{"scenario":"path1","followers":1,"duration_s":2,"clock":"lockstep"}"#;
    web.fly(short, Duration::from_secs(60)).await;
}
