//! REST handlers through `oneshot`: validation, 404, idempotency, auth, CORS, OpenAPI, report.
// A failed unwrap is a failed test; `allow-unwrap-in-tests` does not reach helper functions.
#![allow(clippy::unwrap_used)]

mod common;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use common::*;
use serde_json::json;
use wire::{EventKind, FormationSpec, Lifecycle, MissionRequest, Role};

#[tokio::test]
async fn create_answers_201_with_location_and_sends_one_start() {
    let t = test_app(None, &[]);
    let (status, headers, body) = call(
        &t.app,
        post(
            "/api/missions",
            r#"{"scenario":"path2","followers":2,"formation":{"shape":"v","spacing_m":2.5}}"#,
        ),
    )
    .await;
    assert_eq!(status, StatusCode::CREATED, "{body}");
    assert_eq!(headers["location"], "/api/missions/1");
    assert_eq!(body["id"], 1);
    let sent = t.link.sent();
    let [MissionRequest::Start(spec)] = sent.as_slice() else { panic!("{sent:?}") };
    assert_eq!(spec.scenario, "path2");
    assert_eq!(spec.followers, 2);
    assert_eq!(spec.formation, wire::FormationSpec::Shape { name: "v".into(), spacing_m: 2.5 });
    let (status, _, list) = call(&t.app, get("/api/missions")).await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(list[0]["id"], 1);
    assert_eq!(list[0]["created_here"], true);
}

#[tokio::test]
async fn an_idempotency_key_never_starts_two_missions() {
    let t = test_app(None, &[]);
    let req = |key: &str, body: &str| {
        Request::post("/api/missions")
            .header("idempotency-key", key)
            .body(Body::from(body.to_string()))
            .unwrap()
    };
    let (s1, h1, b1) = call(&t.app, req("k-1", r#"{"followers":1}"#)).await;
    let (s2, h2, b2) = call(&t.app, req("k-1", r#"{"followers":1}"#)).await;
    assert_eq!((s1, s2), (StatusCode::CREATED, StatusCode::CREATED));
    assert_eq!(b1, b2);
    assert_eq!(h1["location"], h2["location"]);
    assert_eq!(t.link.starts(), 1);
    // Concurrent retries: still one mission.
    let (a, b) = tokio::join!(call(&t.app, req("k-2", "{}")), call(&t.app, req("k-2", "{}")));
    assert_eq!(a.2, b.2);
    assert_eq!(t.link.starts(), 2);
    let (s3, _, p3) = call(&t.app, req("k-1", r#"{"followers":2}"#)).await;
    assert_eq!(s3, StatusCode::CONFLICT);
    assert!(p3["detail"].as_str().unwrap().starts_with("Idempotency-Key"), "{p3}");
    assert_eq!(t.link.starts(), 2);
    let (s4, _, b4) = call(&t.app, post("/api/missions", "{}")).await;
    assert_eq!(s4, StatusCode::CREATED);
    assert_ne!(b4["id"], b1["id"]);
}

#[tokio::test]
async fn bad_input_is_a_problem_naming_the_field_and_nothing_is_sent() {
    let t = test_app(None, &[]);
    present(&t, 0).await;
    present(&t, 1).await;
    let violating = r#"{"gains":{"k_p":4,"k_v":[4,3.1,4],"k_zeta":2,"k_eta":1}}"#;
    let cases: &[(&str, u16, &str, &str)] = &[
        (r#"{"bogus":1}"#, 400, "bogus", "unknown field"),
        (r#"{"formation":{"shape":"v","wat":2}}"#, 400, "formation.wat", "unknown field"),
        (r#"{"gamma":NaN}"#, 400, "gamma", ""),
        (r#"{"gamma":null,"duration_s":"long"}"#, 400, "duration_s", "invalid type"),
        (r#"{"followers":-1}"#, 400, "followers", ""),
        ("not json", 400, "body", ""),
        (r#"{"gamma":1.0}"#, 422, "gamma", "gamma must be"),
        (r#"{"gamma":0.5}"#, 422, "gamma", "> 1"),
        (violating, 422, "gains", "K_v on y: 3.1 < 4 required by (17)"),
        (r#"{"weights":{"w1":-1}}"#, 422, "weights.w1", "> 0"),
        (r#"{"controller":"ibs","ibs":{"b":0}}"#, 422, "ibs.b", "> 0"),
        (r#"{"scenario":"path9"}"#, 422, "scenario", "unknown scenario"),
        (r#"{"circumstance":"windy"}"#, 422, "circumstance", "unknown circumstance"),
        (r#"{"controller":"pid"}"#, 422, "controller", "unknown controller"),
        (r#"{"controller":"ibs-unprotected"}"#, 422, "controller", "offline comparison only"),
        (r#"{"controller":"hinf-i","gamma":1.3}"#, 422, "gamma", "(D1)"),
        (r#"{"followers":0}"#, 422, "followers", "between 1"),
        (r#"{"duration_s":-3}"#, 422, "duration_s", "> 0"),
        (
            r#"{"formation":{"geometry":[{"d_m":0,"rho_rad":0,"sigma_rad":0}]}}"#,
            422,
            "formation.geometry[0].d_m",
            "d must be",
        ),
        (
            r#"{"followers":2,"formation":{"geometry":[{"d_m":2,"rho_rad":0,"sigma_rad":0}]}}"#,
            422,
            "formation.geometry",
            "one geometry per follower",
        ),
        (
            r#"{"followers":2,"formation":{"geometry":[{"d_m":2,"rho_rad":0,"sigma_rad":0},{"d_m":2,"rho_rad":0,"sigma_rad":0.01}]}}"#,
            422,
            "formation",
            "apart",
        ),
        (r#"{"formation":{"shape":"v","spacing_m":0}}"#, 422, "formation.spacing_m", "spacing"),
        (r#"{"formation":{"shape":"blob"}}"#, 422, "formation.shape", "unknown formation shape"),
        (r#"{"publish_every_steps":0}"#, 422, "publish_every_steps", "at least 1"),
        (
            r#"{"scenario":"path1","reference":{"waypoints":[[0,0,1],[1,0,1]],"speed_mps":1}}"#,
            422,
            "reference",
            "either",
        ),
        (r#"{"reference":{"waypoints":[[0,0,1]],"speed_mps":1}}"#, 422, "reference.waypoints", "at least 2"),
        (
            r#"{"reference":{"waypoints":[[0,0,1],[1,0,"x"]],"speed_mps":1}}"#,
            400,
            "reference.waypoints[1][2]",
            "invalid type",
        ),
        (r#"{"reference":{"waypoints":[[0,0,1],[1,0,1]],"speed_mps":0}}"#, 422, "reference.speed_mps", "> 0"),
        (
            r#"{"reference":{"waypoints":[[0,0,1],[1,0,1]],"speed_mps":9}}"#,
            422,
            "reference.speed_mps",
            "(0, 5]",
        ),
        (
            r#"{"reference":{"waypoints":[[0,0,1],[1,0,1]],"speed_mps":1},"followers":2,"formation":{"shape":"line","spacing_m":0.1}}"#,
            422,
            "formation",
            "apart",
        ),
        (
            r#"{"gamma":1.2,"gains":{"k_p":4,"k_v":4,"k_zeta":2,"k_eta":[0.2,0.2,0.25]}}"#,
            422,
            "gains",
            "K_p on x: 4 < 6.27 required by (15)",
        ),
    ];
    // An unknown leader depends on the swarm's state, not on the body: a conflict.
    let (s, _, p) = call(&t.app, post("/api/missions", r#"{"leader":7}"#)).await;
    assert_eq!(s, StatusCode::CONFLICT, "{p}");
    assert!(p["detail"].as_str().unwrap().contains("leader: unknown agent 7 (known agents: 0, 1)"), "{p}");
    for (body, status, field, detail) in cases {
        let (s, headers, p) = call(&t.app, post("/api/missions", body)).await;
        assert_eq!(s.as_u16(), *status, "{body}: {p}");
        assert_eq!(headers["content-type"], "application/problem+json", "{body}");
        assert_eq!(p["status"], *status);
        assert_eq!(p["field"], *field, "{body}: {p}");
        assert!(p["detail"].as_str().unwrap().contains(detail), "{body}: {p}");
    }
    assert!(t.link.sent().is_empty(), "sent before validation: {:?}", t.link.sent());
}

#[tokio::test]
async fn waypoints_gains_weights_and_ibs_gains_reach_the_coordinator() {
    let t = test_app(None, &[]);
    let body = concat!(
        r#"{"reference":{"waypoints":[[0,0,1],[2,0,1.5],[2,2,1.5]],"speed_mps":0.8},"#,
        r#""followers":2,"gains":{"k_p":5,"k_v":5,"k_zeta":3,"k_eta":1}}"#,
    );
    let (s, _, created) = call(&t.app, post("/api/missions", body)).await;
    assert_eq!(s, StatusCode::CREATED, "{created}");
    let (s, _, created) = call(
        &t.app,
        post(
            "/api/missions",
            r#"{"controller":"ibs","ibs":{"b":3},"weights":{"w1":20,"w3":[4,5,6]},"gamma":3}"#,
        ),
    )
    .await;
    assert_eq!(s, StatusCode::CREATED, "{created}");
    let sent = t.link.sent();
    let [MissionRequest::Start(waypoints), MissionRequest::Start(tuned)] = sent.as_slice() else {
        panic!("{sent:?}")
    };
    assert_eq!(waypoints.scenario, "waypoints");
    assert_eq!(
        waypoints.reference,
        Some(wire::WaypointReference {
            points_m: vec![[0.0, 0.0, 1.0], [2.0, 0.0, 1.5], [2.0, 2.0, 1.5]],
            cruise_mps: 0.8
        })
    );
    let FormationSpec::Explicit(gs) = &waypoints.formation else { panic!("{:?}", waypoints.formation) };
    assert_eq!(gs.len(), 2, "the default waypoint geometry, spread");
    assert_eq!(
        waypoints.hinf_gains,
        Some(wire::HinfGainSet { k_p: [5.0; 3], k_v: [5.0; 3], k_zeta: [3.0; 3], k_eta: [1.0; 3] })
    );
    assert_eq!((waypoints.weights, waypoints.ibs_gains), (None, None));
    // Per-axis defaults are filled in: the coordinator gets complete sets.
    assert_eq!(
        tuned.weights,
        Some(wire::HinfWeights { w1: [20.0; 3], w2: [3.0; 3], w3: [4.0, 5.0, 6.0], w4: [0.01; 3] })
    );
    assert_eq!(tuned.ibs_gains, Some(wire::IbsGainSet { b: [3.0; 3], c: [2.0; 3], k: [1.0; 3] }));
    assert_eq!((tuned.gamma, tuned.hinf_gains.as_ref()), (Some(3.0), None));
}

#[tokio::test]
async fn hinf_i_takes_its_observer_bandwidth_over_rest_and_d2_names_a_bad_one() {
    let t = test_app(None, &[]);
    present(&t, 0).await;
    present(&t, 1).await;
    let body = r#"{"controller":"hinf-i","gamma":3,"hinf_i":{"observer_rad_s":[10,20,40]}}"#;
    let (s, _, created) = call(&t.app, post("/api/missions", body)).await;
    assert_eq!(s, StatusCode::CREATED, "{created}");
    let sent = t.link.sent();
    let [MissionRequest::Start(spec)] = sent.as_slice() else { panic!("{sent:?}") };
    assert_eq!((spec.controller.as_str(), spec.observer_rad_s), ("hinf-i", Some([10.0, 20.0, 40.0])));
    let cases: &[(&str, &str)] = &[
        (r#"{"controller":"hinf-i","hinf_i":{"observer_rad_s":[10,0,10]}}"#, "(D2)"),
        (r#"{"controller":"hinf-i","hinf_i":{"observer_rad_s":-5}}"#, "(D2)"),
        (r#"{"controller":"hinf-i","hinf_i":{"observer_rad_s":5000}}"#, "at most 1000"),
        (r#"{"controller":"hinf","hinf_i":{"observer_rad_s":20}}"#, "only hinf-i"),
    ];
    for (body, detail) in cases {
        let (s, _, p) = call(&t.app, post("/api/missions", body)).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{body}: {p}");
        assert!(p["field"].as_str().unwrap_or_default().starts_with("hinf_i"), "{body}: {p}");
        assert!(p["detail"].as_str().unwrap().contains(detail), "{body}: {p}");
    }
    assert_eq!(t.link.sent().len(), 1, "refused bodies send nothing");
}

#[tokio::test]
async fn unknown_missions_are_404_and_bad_ids_400() {
    let t = test_app(None, &[]);
    for (req, status) in [
        (get("/api/missions/99"), 404),
        (post("/api/missions/99/stop", ""), 404),
        (get("/api/missions/99/report"), 404),
        (post("/api/missions/99/formation", r#"{"leader":0}"#), 404),
        (get("/api/missions/abc"), 400),
        (get("/api/nothing-here"), 404),
    ] {
        let (s, h, p) = call(&t.app, req).await;
        assert_eq!(s.as_u16(), status, "{p}");
        assert_eq!(h["content-type"], "application/problem+json");
    }
}

#[tokio::test]
async fn every_api_route_but_the_schema_needs_the_token_when_configured() {
    let t = test_app(Some("s3cret"), &[]);
    let with = |auth: Option<&str>| {
        let mut r = Request::post("/api/missions");
        if let Some(a) = auth {
            r = r.header("authorization", a);
        }
        r.body(Body::from("{}")).unwrap()
    };
    assert_eq!(call(&t.app, with(None)).await.0, StatusCode::UNAUTHORIZED);
    assert_eq!(call(&t.app, with(Some("Bearer wrong"))).await.0, StatusCode::UNAUTHORIZED);
    assert_eq!(call(&t.app, post("/api/missions/1/stop", "")).await.0, StatusCode::UNAUTHORIZED);
    assert_eq!(t.link.starts(), 0);
    assert_eq!(call(&t.app, with(Some("Bearer s3cret"))).await.0, StatusCode::CREATED);
    // Reads need it too: the roster and the missions say what the swarm is doing.
    let read = |path: &str, auth: Option<&str>| {
        let mut r = Request::get(path);
        if let Some(a) = auth {
            r = r.header("authorization", a);
        }
        r.body(Body::empty()).unwrap()
    };
    for path in [
        "/api/missions",
        "/api/agents",
        "/api/scenarios",
        "/api/missions/1",
        "/api/missions/1/report",
        "/api/missions/1/history",
    ] {
        assert_eq!(call(&t.app, read(path, None)).await.0, StatusCode::UNAUTHORIZED, "{path}");
        assert_ne!(
            call(&t.app, read(path, Some("Bearer s3cret"))).await.0,
            StatusCode::UNAUTHORIZED,
            "{path}"
        );
    }
    // The schema and the dashboard are public: they say how to talk, not what the swarm does.
    assert_eq!(call(&t.app, read("/api/openapi.json", None)).await.0, StatusCode::OK);
    assert_eq!(call(&t.app, read("/", None)).await.0, StatusCode::OK);
}

#[tokio::test]
async fn cors_answers_preflight_for_configured_origins() {
    let t = test_app(None, &["http://localhost:3000"]);
    let req = Request::options("/api/missions")
        .header("origin", "http://localhost:3000")
        .header("access-control-request-method", "POST")
        .header("access-control-request-headers", "content-type,idempotency-key")
        .body(Body::empty())
        .unwrap();
    let (_, headers, _) = call(&t.app, req).await;
    assert_eq!(headers["access-control-allow-origin"], "http://localhost:3000");
    let other =
        Request::get("/api/missions").header("origin", "http://evil.example").body(Body::empty()).unwrap();
    assert!(call(&t.app, other).await.1.get("access-control-allow-origin").is_none());
}

#[tokio::test]
async fn the_openapi_document_matches_the_routes() {
    let t = test_app(None, &[]);
    let (status, _, doc) = call(&t.app, get("/api/openapi.json")).await;
    assert_eq!(status, StatusCode::OK);
    assert!(doc["openapi"].as_str().unwrap().starts_with("3."));
    let mut documented: Vec<(String, String)> = Vec::new();
    for (path, item) in doc["paths"].as_object().unwrap() {
        for method in item
            .as_object()
            .unwrap()
            .keys()
            .filter(|k| ["get", "post", "put", "delete", "patch"].contains(&k.as_str()))
        {
            documented.push((method.to_uppercase(), path.clone()));
        }
    }
    documented.sort();
    let mut expected: Vec<(String, String)> = [
        ("GET", "/api/agents"),
        ("GET", "/api/campaigns"),
        ("POST", "/api/campaigns"),
        ("GET", "/api/campaigns/{id}"),
        ("GET", "/api/campaigns/{id}/CAMPAIGN.md"),
        ("GET", "/api/campaigns/{id}/figures/{name}"),
        ("GET", "/api/campaigns/{id}/progress"),
        ("GET", "/api/campaigns/{id}/samples.arrow"),
        ("GET", "/api/campaigns/{id}/samples.csv"),
        ("POST", "/api/estop"),
        ("GET", "/api/missions"),
        ("POST", "/api/missions"),
        ("GET", "/api/missions/{id}"),
        ("POST", "/api/missions/{id}/formation"),
        ("GET", "/api/missions/{id}/history"),
        ("GET", "/api/missions/{id}/recording.mcap"),
        ("GET", "/api/missions/{id}/report"),
        ("POST", "/api/missions/{id}/stop"),
        ("GET", "/api/missions/{id}/telemetry"),
        ("GET", "/api/scenarios"),
        ("GET", "/api/telemetry"),
    ]
    .iter()
    .map(|(m, p)| (m.to_string(), p.to_string()))
    .collect();
    expected.sort();
    assert_eq!(documented, expected);
    // Every documented operation is served (none falls through to the 404 fallback or 405).
    call(&t.app, post("/api/missions", "{}")).await;
    for (method, path) in &documented {
        let uri = path.replace("{id}", "1").replace("{name}", "cdf.svg");
        // `{}` would start a default campaign (1000 samples of 160 s flights): one refused
        // by validation shows the route is served just as well.
        let body = if (method.as_str(), uri.as_str()) == ("POST", "/api/campaigns") {
            r#"{"samples":0}"#
        } else {
            "{}"
        };
        let req = Request::builder()
            .method(method.as_str())
            .uri(&uri)
            .header("content-type", "application/json")
            .body(Body::from(body))
            .unwrap();
        let (s, _, p) = call(&t.app, req).await;
        assert!(
            s != StatusCode::METHOD_NOT_ALLOWED
                && !(s == StatusCode::NOT_FOUND && p["detail"] == "no such endpoint"),
            "{method} {uri}: {s} {p}"
        );
    }
    for schema in ["MissionBody", "MissionCreated", "Problem", "RosterAgent", "Report"] {
        assert!(doc["components"]["schemas"].get(schema).is_some(), "{schema} missing");
    }
}

#[tokio::test]
async fn roster_mission_detail_stop_formation_and_report_follow_the_telemetry() {
    let t = test_app(None, &[]);
    present(&t, 0).await;
    present(&t, 1).await;
    let (s, _, created) = call(&t.app, post("/api/missions", r#"{"scenario":"path1","followers":1}"#)).await;
    assert_eq!(s, StatusCode::CREATED);
    let id = created["id"].as_u64().unwrap();
    for k in 0..20 {
        let ts = f64::from(k) * 0.1;
        feed(&t, sample(0, id, Role::Leader, [2.0, 0.0, 1.0 + ts], ts, None)).await;
        feed(&t, sample(1, id, Role::Follower, [0.0, 0.0, 1.0 + ts], ts, Some(0.5))).await;
    }
    let (_, _, roster) = call(&t.app, get("/api/agents")).await;
    assert_eq!(roster.as_array().unwrap().len(), 2, "{roster}");
    assert_eq!(roster[1]["present"], true);
    assert_eq!(roster[1]["health"]["leader_age_ms"], 3);
    let (s, _, detail) = call(&t.app, get(&format!("/api/missions/{id}"))).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(detail["agents"].as_array().unwrap().len(), 2, "{detail}");
    assert_eq!(detail["agents"][1]["leader_distance_m"], 2.0);
    assert_eq!(detail["live"]["formation_error_rms_m"], 0.5);
    assert_eq!(detail["coordinator"]["lifecycle"], "running");
    assert_eq!(detail["request"]["scenario"], "path1");

    let (s, _, p) = call(
        &t.app,
        post(&format!("/api/missions/{id}/formation"), r#"{"formation":{"shape":"v","spacing_m":-1}}"#),
    )
    .await;
    assert_eq!((s.as_u16(), p["field"].as_str()), (422, Some("formation.spacing_m")));
    let (s, _, p) = call(&t.app, post(&format!("/api/missions/{id}/formation"), r#"{"leader":5}"#)).await;
    assert_eq!((s.as_u16(), p["type"].as_str()), (409, Some("/problems/conflict")), "{p}");
    let (s, _, p) =
        call(&t.app, post(&format!("/api/missions/{id}/formation"), r#"{"formation":{"geometry":[]}}"#))
            .await;
    assert_eq!(
        (s.as_u16(), p["field"].as_str()),
        (422, Some("formation.geometry")),
        "the coordinator counts 1 follower: {p}"
    );
    assert!(
        !t.link.sent().iter().any(|r| matches!(r, MissionRequest::Reform { .. })),
        "nothing sent before validation"
    );
    let (s, _, reformed) = call(
        &t.app,
        post(
            &format!("/api/missions/{id}/formation"),
            r#"{"formation":{"shape":"line","spacing_m":1.5},"leader":1}"#,
        ),
    )
    .await;
    assert_eq!(s, StatusCode::OK, "{reformed}");
    assert_eq!(
        (reformed["id"].as_u64(), reformed["epoch"].as_u64(), reformed["leader"].as_u64()),
        (Some(id), Some(2), Some(1)),
        "{reformed}"
    );
    let reform = t.link.sent().into_iter().find(|r| matches!(r, MissionRequest::Reform { .. }));
    let shape = wire::FormationSpec::Shape { name: "line".into(), spacing_m: 1.5 };
    assert_eq!(
        reform,
        Some(MissionRequest::Reform { mission: id, formation: Some(shape), leader: Some(wire::AgentId(1)) })
    );
    *t.link.refuse_reform.lock().unwrap() = Some("leader 1 is not live".into());
    let (s, h, p) = call(&t.app, post(&format!("/api/missions/{id}/formation"), r#"{"leader":1}"#)).await;
    assert_eq!((s.as_u16(), p["type"].as_str()), (409, Some("/problems/refused")), "{p}");
    assert_eq!(h["content-type"], "application/problem+json");
    assert!(p["detail"].as_str().unwrap().contains("leader 1 is not live"), "{p}");

    let (s, _, _) = call(&t.app, get(&format!("/api/missions/{id}/report"))).await;
    assert_eq!(s, StatusCode::CONFLICT);
    let (s, _, stopped) = call(&t.app, post(&format!("/api/missions/{id}/stop"), "")).await;
    assert_eq!((s, stopped["stopped"].as_bool()), (StatusCode::OK, Some(true)));
    let done = |kind| web::telemetry::Input::Event(wire::Event { mission: id, epoch: 1, time_s: 2.0, kind });
    t.inputs.send(done(EventKind::MissionState(Lifecycle::Completed))).await.unwrap();
    t.inputs
        .send(done(EventKind::Completed { metrics_json: json!({"formation_rmse_m": 0.5}).to_string() }))
        .await
        .unwrap();
    let (s, _, report) = call(&t.app, get(&format!("/api/missions/{id}/report"))).await;
    assert_eq!(s, StatusCode::OK, "{report}");
    assert_eq!(report["metrics"]["formation_rmse_m"], 0.5);
    let figures = report["figures"].as_array().unwrap();
    assert_eq!(figures.len(), 4);
    for f in figures {
        assert!(f["svg"].as_str().unwrap().starts_with("<svg"), "{}", f["name"]);
    }
    assert!(figures[0]["svg"].as_str().unwrap().contains("reference"));
}

#[tokio::test]
async fn the_dashboard_is_served_without_external_resources() {
    let t = test_app(None, &[]);
    for (path, kind) in [("/", "text/html"), ("/app.js", "text/javascript"), ("/style.css", "text/css")] {
        let resp = tower::ServiceExt::oneshot(t.app.clone(), get(path)).await.unwrap();
        assert_eq!(resp.status(), StatusCode::OK, "{path}");
        assert!(resp.headers()["content-type"].to_str().unwrap().starts_with(kind));
        let bytes = http_body_util::BodyExt::collect(resp.into_body()).await.unwrap().to_bytes();
        let text = String::from_utf8(bytes.to_vec()).unwrap();
        assert!(!text.is_empty(), "{path} is empty");
        assert!(
            !text.contains("https://") && !text.contains("http://"),
            "{path} loads something from outside"
        );
    }
}

#[tokio::test]
async fn idle_heartbeats_are_not_a_mission() {
    let t = test_app(None, &[]);
    feed(&t, sample(4, 0, Role::Unassigned, [0.0, 0.0, 0.0], 0.0, None)).await;
    feed(&t, sample(5, 3, Role::Leader, [1.0, 0.0, 1.0], 2.0, None)).await;
    let (status, _, list) = call(&t.app, get("/api/missions")).await;
    assert_eq!(status, StatusCode::OK);
    let ids: Vec<u64> = list.as_array().unwrap().iter().filter_map(|m| m["id"].as_u64()).collect();
    assert_eq!(ids, [3], "{list}");
}
