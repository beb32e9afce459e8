//! Campaigns over the API against the real service on a loopback port: a small campaign
//! started by `POST /api/campaigns`, its progress read over the WebSocket up to `done`, its
//! summary, CSV and figures fetched and compared with what `swarm campaign`'s library path
//! (`sim::campaign::run::run_local`) writes for the same configuration; bad bodies refused by
//! name; one campaign at a time.
// A failed unwrap is a failed test; `allow-unwrap-in-tests` does not reach helper functions.
#![allow(clippy::unwrap_used)]

mod common;

use std::net::SocketAddr;
use std::time::Duration;

use axum::http::StatusCode;
use common::*;
use futures_util::StreamExt;
use serde_json::Value;
use sim::campaign::CampaignConfig;
use tokio_tungstenite::tungstenite::Message;

const T: Duration = Duration::from_secs(120);

/// Six samples of 14 s flights (past the 10 s transient), two controllers, a pulse in each.
const SMALL: &str = r#"
samples = 6
seed = 11
controllers = ["hinf", "ibs"]

[mission]
scenario = "path1"
followers = 1
duration_s = 14.0

[success]
formation_rmse_after_m = 0.05

[params]
mass_factor = { uniform = [0.8, 1.2] }
pulse_x_force_n = { choice = [-2.0, 2.0] }
pulse_x_start_s = { uniform = [10.5, 12.0] }
delay_steps = { uniform = [0, 20] }
wind_x_n = { normal = { mean = 0.0, sd = 0.1, min = -0.2, max = 0.2 } }
"#;

/// The service on a free loopback port (no Zenoh: campaigns need none).
async fn serve() -> (SocketAddr, TestApp) {
    let t = test_app(None, &[]);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let app = t.app.clone();
    tokio::spawn(async move { axum::serve(listener, app).await });
    (addr, t)
}

async fn text(addr: SocketAddr, path: &str) -> (u16, String) {
    let a = web::client::request(addr, "GET", path, "", &[], Duration::from_secs(10)).await.unwrap();
    (a.status, a.body)
}

/// Every progress message up to the last (the stream closes after `done` or `failed`).
async fn progress(addr: SocketAddr, id: u64) -> Vec<Value> {
    let (mut ws, _) =
        tokio_tungstenite::connect_async(format!("ws://{addr}/api/campaigns/{id}/progress")).await.unwrap();
    let mut messages = Vec::new();
    loop {
        match tokio::time::timeout(T, ws.next()).await.expect("a progress message in time") {
            Some(Ok(Message::Text(t))) => messages.push(serde_json::from_str(&t).unwrap()),
            Some(Ok(Message::Close(_))) | None => break,
            Some(Ok(_)) => {}
            Some(Err(e)) => panic!("progress stream: {e}"),
        }
    }
    messages
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_small_campaign_streams_progress_and_serves_what_the_cli_writes() {
    let (addr, t) = serve().await;
    let config = CampaignConfig::from_toml(SMALL).unwrap();
    let body = serde_json::to_string(&config).unwrap();
    let (status, created) = http(addr, "POST", "/api/campaigns", &body).await;
    assert_eq!(status, 202, "{created}");
    let id = created["id"].as_u64().unwrap();
    assert_eq!(created["location"], format!("/api/campaigns/{id}"));
    assert_eq!(
        (created["samples"].as_u64(), created["controllers"].clone()),
        (Some(6), serde_json::json!(["hinf", "ibs"]))
    );

    let messages = progress(addr, id).await;
    let last = messages.last().unwrap();
    assert_eq!(
        (last["state"].as_str(), last["done"].as_u64(), last["total"].as_u64()),
        (Some("done"), Some(6), Some(6)),
        "{messages:?}"
    );
    let done: Vec<u64> = messages.iter().map(|m| m["done"].as_u64().unwrap()).collect();
    assert!(done.windows(2).all(|w| w[0] <= w[1]), "progress goes backwards: {done:?}");
    assert!(messages[..messages.len() - 1].iter().all(|m| m["state"] == "running"), "{messages:?}");

    let (status, detail) = http(addr, "GET", &format!("/api/campaigns/{id}"), "").await;
    assert_eq!(status, 200, "{detail}");
    assert_eq!(detail["progress"]["state"], "done");
    let summary = &detail["summary"];
    assert_eq!(summary["samples"], 6);
    let names: Vec<&str> =
        summary["controllers"].as_array().unwrap().iter().map(|c| c["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["hinf", "ibs"]);
    for c in summary["controllers"].as_array().unwrap() {
        assert_eq!(c["success"]["n"], 6, "{c}");
        assert!(c["rmse_after_m"]["p50"].as_f64().is_some_and(|x| x > 0.0 && x < 1.0), "{c}");
        assert_eq!(c["sensitivity"].as_array().map(Vec::len), Some(5), "one rho per parameter: {c}");
    }
    assert_eq!(summary["paired"][0]["a_better"]["n"], 6);

    // The same configuration through the CLI's library path: the same bytes.
    let campaign = config.validate().unwrap();
    let dir = std::env::temp_dir().join(format!("web-campaign-test-{}", std::process::id()));
    sim::campaign::run::run_local(&campaign, &dir, "cli", 1, &mut |_, _, _| {}).unwrap();
    let cli_csv = std::fs::read_to_string(dir.join("samples.csv")).unwrap();
    let cli_cdf = std::fs::read_to_string(dir.join("cdf.svg")).unwrap();
    let cli_arrow = std::fs::read(dir.join("samples.arrow")).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    let (status, kind, arrow) = call_bytes(&t.app, get(&format!("/api/campaigns/{id}/samples.arrow"))).await;
    assert_eq!((status, kind.as_str()), (StatusCode::OK, "application/vnd.apache.arrow.file"));
    assert!(arrow == cli_arrow, "the served Arrow file is the CLI's byte for byte");
    let (status, csv) = text(addr, &format!("/api/campaigns/{id}/samples.csv")).await;
    assert_eq!(status, 200, "{csv}");
    assert_eq!(csv, cli_csv, "the served CSV is the CLI's byte for byte");
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 7, "a header and six samples");
    assert!(rows[0].contains(",hinf.rmse_after_m,") && rows[0].contains(",ibs.success"), "{}", rows[0]);
    let (status, cdf) = text(addr, &format!("/api/campaigns/{id}/figures/cdf.svg")).await;
    assert_eq!((status, cdf), (200, cli_cdf));
    let figures = summary["figures"].as_array().unwrap();
    assert!(
        figures.contains(&Value::from("vs_mass_factor.svg"))
            && figures.contains(&Value::from("sensitivity.svg"))
    );
    let (status, md) = text(addr, &format!("/api/campaigns/{id}/CAMPAIGN.md")).await;
    assert!(status == 200 && md.contains("## What the numbers say"), "{status} {md}");

    assert_eq!(text(addr, &format!("/api/campaigns/{id}/figures/nope.svg")).await.0, 404);
    assert_eq!(text(addr, &format!("/api/campaigns/{}/samples.csv", id + 1)).await.0, 404);
    let (status, list) = http(addr, "GET", "/api/campaigns", "").await;
    assert_eq!(status, 200);
    assert_eq!((list[0]["id"].as_u64(), list[0]["state"].as_str()), (Some(id), Some("done")), "{list}");
}

#[tokio::test]
async fn bad_campaigns_are_refused_naming_the_field_and_none_starts() {
    let t = test_app(None, &[]);
    let cases: &[(&str, u16, &str, &str)] = &[
        (r#"{"sampels":3}"#, 400, "sampels", "unknown field"),
        (r#"{"samples":"many"}"#, 400, "samples", "invalid type"),
        (r#"{"params":{"mass_factor":{"triangle":[1,2]}}}"#, 400, "params.mass_factor", "triangle"),
        ("[]", 400, "body", "JSON object"),
        (r#"{"samples":10001}"#, 422, "samples", "between 1 and 10000"),
        (r#"{"samples":0}"#, 422, "samples", "between 1 and 10000"),
        (r#"{"samples":2,"seed":9223372036854775808}"#, 422, "seed", "at most"),
        (r#"{"samples":2,"controllers":["pid"]}"#, 422, "controllers", "pid"),
        (r#"{"samples":2,"controllers":["hinf","hinf"]}"#, 422, "controllers", "twice"),
        (
            r#"{"samples":2,"params":{"mass_factor":{"uniform":[0.1,2]}}}"#,
            422,
            "params.mass_factor",
            "outside",
        ),
        (r#"{"samples":2,"params":{"mass":{"uniform":[1,2]}}}"#, 422, "params.mass", "unknown parameter"),
        (r#"{"samples":2,"params":{"gamma":{"uniform":[1.0,2.0]}}}"#, 422, "params", "lower bound"),
        (r#"{"samples":2,"mission":{"scenario":"path9"}}"#, 422, "mission.scenario", "path9"),
        (
            r#"{"samples":2,"mission":{"controller":"ibs"}}"#,
            422,
            "mission.controller",
            "not a campaign setting",
        ),
        (r#"{"samples":2,"mission":{"dt_s":1.0}}"#, 422, "mission.dt_s", "0.02"),
        (r#"{"samples":2,"mission":{"followers":0}}"#, 422, "mission.followers", "between 1"),
        (r#"{"samples":10000,"mission":{"followers":8}}"#, 422, "samples", "agent-steps"),
        (r#"{"samples":2,"pulses_on":"some"}"#, 422, "pulses_on", "all or leader"),
        (
            r#"{"samples":2,"success":{"formation_rmse_after_m":0}}"#,
            422,
            "success.formation_rmse_after_m",
            "> 0",
        ),
    ];
    for (body, status, field, detail) in cases {
        let (s, headers, p) = call(&t.app, post("/api/campaigns", body)).await;
        assert_eq!(s.as_u16(), *status, "{body}: {p}");
        assert_eq!(headers["content-type"], "application/problem+json", "{body}");
        assert_eq!(p["field"], *field, "{body}: {p}");
        assert!(p["detail"].as_str().unwrap().contains(detail), "{body}: {p}");
    }
    let long = format!(r#"{{"samples":2{}}}"#, " ".repeat(sim::campaign::config::MAX_TEXT_BYTES));
    let (s, _, p) = call(&t.app, post("/api/campaigns", &long)).await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE, "{p}");
    let (_, _, list) = call(&t.app, get("/api/campaigns")).await;
    assert_eq!(list, serde_json::json!([]), "nothing started");
    let (s, _, p) = call(&t.app, get("/api/campaigns/x")).await;
    assert_eq!((s, p["field"].as_str()), (StatusCode::BAD_REQUEST, Some("id")));
    assert_eq!(call(&t.app, get("/api/campaigns/7")).await.0, StatusCode::NOT_FOUND);
}

#[tokio::test]
async fn one_campaign_flies_at_a_time() {
    let t = test_app(None, &[]);
    // Long enough (1000 samples of 12 s flights, seconds of work) to still run at the next request.
    let long = r#"{"samples":1000,"controllers":["hinf"],"mission":{"duration_s":12}}"#;
    let (s, _, first) = call(&t.app, post("/api/campaigns", long)).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{first}");
    let (s, _, p) = call(&t.app, post("/api/campaigns", r#"{"samples":1,"mission":{"duration_s":1}}"#)).await;
    assert_eq!(s, StatusCode::CONFLICT, "{p}");
    assert!(p["detail"].as_str().unwrap().contains("is running"), "{p}");
    let (s, _, p) = call(&t.app, get(&format!("/api/campaigns/{}/samples.csv", first["id"]))).await;
    assert_eq!(s, StatusCode::CONFLICT, "no CSV while it runs: {p}");
}
