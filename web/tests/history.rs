//! `GET /api/missions/{id}/history` through `oneshot`: shape, order, downsampling, bounds,
//! 404 and the token.
// A failed unwrap is a failed test; `allow-unwrap-in-tests` does not reach helper functions.
#![allow(clippy::unwrap_used)]

mod common;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use common::*;
use serde_json::Value;
use web::api::history::{DEFAULT_HISTORY_POINTS, MAX_HISTORY_POINTS};
use web::telemetry::state::HISTORY_PERIOD_S;
use wire::Role;

/// States per second: a power of two, so that every mission time is exact in binary.
const RATE_HZ: u32 = 64;
const FLOWN_STEPS: u32 = 10 * RATE_HZ;

/// Ten seconds of a leader and one follower, from mission time 0.
async fn flown(t: &TestApp, mission: u64) {
    for k in 0..FLOWN_STEPS {
        let ts = f64::from(k) / f64::from(RATE_HZ);
        feed(t, sample(0, mission, Role::Leader, [ts, 0.0, 1.0], ts, None)).await;
        feed(t, sample(1, mission, Role::Follower, [ts, -1.0, 1.0], ts, Some(0.02))).await;
    }
}

fn times(agent: &Value) -> Vec<f64> {
    agent["samples"].as_array().unwrap().iter().map(|s| s["t_s"].as_f64().unwrap()).collect()
}

#[tokio::test]
async fn the_history_holds_every_agent_from_the_missions_start_in_time_order() {
    let t = test_app(None, &[]);
    flown(&t, 4).await;
    let (s, _, h) = call(&t.app, get("/api/missions/4/history")).await;
    assert_eq!(s, StatusCode::OK, "{h}");
    assert_eq!(
        (h["mission"].as_u64(), h["max_points"].as_u64()),
        (Some(4), Some(DEFAULT_HISTORY_POINTS as u64))
    );
    assert_eq!(h["leader"], 0);
    let agents = h["agents"].as_array().unwrap();
    assert_eq!(agents.iter().map(|a| a["id"].as_u64().unwrap()).collect::<Vec<_>>(), [0, 1]);
    assert_eq!((agents[0]["role"].as_str(), agents[1]["role"].as_str()), (Some("leader"), Some("follower")));
    for a in agents {
        let ts = times(a);
        // One sample per history period (rounded up to whole states), the first at the start.
        let every = (HISTORY_PERIOD_S * f64::from(RATE_HZ)).ceil() as u32;
        assert_eq!(ts.len() as u32, FLOWN_STEPS.div_ceil(every));
        assert_eq!(a["recorded"].as_u64(), Some(ts.len() as u64));
        assert_eq!(ts[0], 0.0);
        assert!(ts.windows(2).all(|w| w[0] < w[1]), "time-ordered");
        let newest = f64::from((FLOWN_STEPS - 1) / every * every) / f64::from(RATE_HZ);
        assert_eq!(*ts.last().unwrap(), newest, "up to the newest sample");
    }
    let follower = &agents[1]["samples"][10];
    assert_eq!(follower["formation_error_m"], 0.02);
    assert_eq!(follower["leader_distance_m"], 1.0, "the leader is 1 m away in y");
    assert_eq!(follower["p_m"][1], -1.0);
    assert!(agents[0]["samples"][10]["leader_distance_m"].is_null(), "none for the leader itself");
}

#[tokio::test]
async fn max_points_downsamples_keeping_the_start_and_the_newest() {
    let t = test_app(None, &[]);
    flown(&t, 2).await;
    let (_, _, full) = call(&t.app, get("/api/missions/2/history")).await;
    let (s, _, h) = call(&t.app, get("/api/missions/2/history?max_points=10")).await;
    assert_eq!(s, StatusCode::OK, "{h}");
    for (a, all) in h["agents"].as_array().unwrap().iter().zip(full["agents"].as_array().unwrap()) {
        let (ts, all) = (times(a), times(all));
        assert_eq!(ts.len(), 10);
        assert_eq!((ts[0], ts[9]), (all[0], *all.last().unwrap()));
        assert!(ts.windows(2).all(|w| w[0] < w[1]));
        assert!(ts.iter().all(|x| all.contains(x)), "recorded samples, not interpolated ones");
        assert!(a["recorded"].as_u64().unwrap() > 10);
    }
}

#[tokio::test]
async fn bounds_are_refused_naming_max_points_and_unknown_missions_are_404() {
    let t = test_app(None, &[]);
    flown(&t, 1).await;
    let too_many = format!("/api/missions/1/history?max_points={}", MAX_HISTORY_POINTS + 1);
    for (uri, status) in [
        ("/api/missions/1/history?max_points=1", 422),
        (too_many.as_str(), 422),
        ("/api/missions/1/history?max_points=many", 400),
        ("/api/missions/1/history?max_points=2.5", 400),
    ] {
        let (s, h, p) = call(&t.app, get(uri)).await;
        assert_eq!((s.as_u16(), p["field"].as_str()), (status, Some("max_points")), "{uri}: {p}");
        assert_eq!(h["content-type"], "application/problem+json");
    }
    let (s, _, p) = call(&t.app, get("/api/missions/1/history?points=3")).await;
    assert_eq!((s.as_u16(), p["field"].as_str()), (400, Some("points")), "{p}");
    let (s, h, p) = call(&t.app, get("/api/missions/99/history")).await;
    assert_eq!((s.as_u16(), p["type"].as_str()), (404, Some("/problems/not-found")), "{p}");
    assert_eq!(h["content-type"], "application/problem+json");
    let (s, _, _) = call(&t.app, get("/api/missions/x/history")).await;
    assert_eq!(s, StatusCode::BAD_REQUEST);
}

#[tokio::test]
async fn a_mission_started_here_without_samples_has_an_empty_history_and_reads_need_the_token() {
    let t = test_app(Some("tok"), &[]);
    present(&t, 0).await;
    present(&t, 1).await;
    let authed = |r: axum::http::request::Builder| r.header("authorization", "Bearer tok");
    let start = authed(Request::post("/api/missions"))
        .header("content-type", "application/json")
        .body(Body::from(r#"{"followers":1}"#))
        .unwrap();
    let (s, _, created) = call(&t.app, start).await;
    assert_eq!(s, StatusCode::CREATED, "{created}");
    let uri = format!("/api/missions/{}/history", created["id"]);
    assert_eq!(call(&t.app, get(&uri)).await.0, StatusCode::UNAUTHORIZED);
    let (s, _, h) = call(&t.app, authed(Request::get(&uri)).body(Body::empty()).unwrap()).await;
    assert_eq!(s, StatusCode::OK, "{h}");
    assert_eq!(h["agents"], serde_json::json!([]));
    assert_eq!(h["leader"], created["leader"]);
}
