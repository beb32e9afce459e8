//! End to end through the public API: real `coordinator` (the zenoh router) and `agent`
//! processes from the runtime harness, the real `web` process connected to them; a short
//! mission is flown via REST (and re-formed mid-flight) and its telemetry read over the
//! WebSocket, then its report; then a waypoint mission with explicit gains flies.

#[path = "../src/web.rs"]
mod web_harness;

use std::time::{Duration, Instant};

use futures_util::StreamExt;
use integration_tests::{Probe, Swarm};
use serde_json::Value;
use tokio_tungstenite::tungstenite::Message;
use web_harness::WebProcess;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mission_flown_over_rest_streams_telemetry_and_reports() {
    let swarm = Swarm::start("web-e2e", 3);
    let web = WebProcess::start(&swarm.endpoint, &swarm.prefix, &[]).await;
    web.wait_present(3, Duration::from_secs(30)).await;
    // The agents' tokens can be seen before the coordinator's queryable answers: wait for it too.
    Probe::connect(&swarm).await.wait_roster(3, Duration::from_secs(30)).await;
    let (mut ws, _) =
        tokio_tungstenite::connect_async(format!("ws://{}/api/telemetry?hz=25", web.addr)).await.expect("ws");

    // Validation happens before anything reaches the swarm.
    let bad = web
        .call(
            "POST",
            "/api/missions",
            concat!(
                r#"{"followers":2,"formation":{"geometry":[{"d_m":-1,"rho_rad":0,"sigma_rad":0},"#,
                r#"{"d_m":2,"rho_rad":0,"sigma_rad":1}]}}"#,
            ),
        )
        .await;
    assert_eq!(
        (bad.status, bad.json()["field"].as_str()),
        (422, Some("formation.geometry[0].d_m")),
        "{}",
        bad.body
    );
    // Refusals by the coordinator (the swarm's state decides) come back as 409 with its reason.
    let refused = web.call("POST", "/api/missions", r#"{"followers":5}"#).await;
    assert_eq!(refused.status, 409, "{}", refused.body);
    assert!(
        refused.json()["detail"].as_str().unwrap_or_default().contains("not enough agents"),
        "{}",
        refused.body
    );

    let created = web.call("POST", "/api/missions", concat!(
        r#"{"scenario":"path1","followers":2,"duration_s":4,"clock":"realtime","formation":{"shape":"v","#,
        r#""spacing_m":2}}"#,
    )).await;
    assert_eq!(created.status, 201, "{}", created.body);
    let id = created.json()["id"].as_u64().expect("id");
    assert_eq!(created.header("location"), Some(format!("/api/missions/{id}").as_str()));
    let epoch = created.json()["epoch"].as_u64().expect("epoch");
    // Re-form mid-flight: a new epoch, same leader.
    let reformed = web
        .call(
            "POST",
            &format!("/api/missions/{id}/formation"),
            r#"{"formation":{"shape":"line","spacing_m":2}}"#,
        )
        .await;
    assert_eq!(reformed.status, 200, "{}", reformed.body);
    assert_eq!(
        (reformed.json()["epoch"].as_u64(), reformed.json()["leader"].clone()),
        (Some(epoch + 1), created.json()["leader"].clone()),
        "{}",
        reformed.body
    );
    let not_member = web.call("POST", &format!("/api/missions/{id}/formation"), r#"{"leader":9}"#).await;
    assert_eq!(not_member.status, 409, "an unknown leader is a conflict: {}", not_member.body);
    assert!(
        not_member.json()["detail"].as_str().unwrap_or_default().contains("leader"),
        "{}",
        not_member.body
    );

    let mut frames: Vec<Value> = Vec::new();
    let mut completed = false;
    let deadline = Instant::now() + Duration::from_secs(40);
    while Instant::now() < deadline && !completed {
        let Ok(Some(Ok(Message::Text(t)))) = tokio::time::timeout(Duration::from_secs(5), ws.next()).await
        else {
            continue;
        };
        let f: Value = serde_json::from_str(&t).expect("json frame");
        completed = f["events"]
            .as_array()
            .is_some_and(|es| es.iter().any(|e| e["mission"] == id && e["kind"] == "completed"));
        frames.push(f);
    }
    assert!(completed, "no completed event in {} frames", frames.len());
    let mine = |f: &Value| -> Vec<Value> {
        f["agents"]
            .as_array()
            .map(|a| a.iter().filter(|x| x["mission"] == id).cloned().collect())
            .unwrap_or_default()
    };
    let flying: Vec<&Value> =
        frames.iter().filter(|f| mine(f).iter().filter(|a| a["mode"] == "flying").count() == 3).collect();
    assert!(flying.len() >= 10, "only {} frames with the three agents flying", flying.len());
    let leader_x =
        |f: &Value| mine(f).iter().find(|a| a["role"] == "leader").and_then(|a| a["p_m"][0].as_f64());
    let (first, last) = (leader_x(flying[0]), leader_x(flying[flying.len() - 1]));
    assert_ne!(first, last, "the leader does not move");
    let followers =
        mine(flying[flying.len() - 1]).into_iter().filter(|a| a["role"] == "follower").collect::<Vec<_>>();
    assert_eq!(followers.len(), 2);
    for f in &followers {
        assert!(f["formation_error_m"].as_f64().is_some_and(f64::is_finite), "{f}");
        assert!(f["leader_distance_m"].as_f64().is_some_and(|d| d > 0.5), "{f}");
    }
    assert!(frames.iter().all(|f| f["dropped"] == 0), "a keeping-up client lost frames");

    let detail = web.call("GET", &format!("/api/missions/{id}"), "").await.json();
    assert_eq!(detail["lifecycle"], "completed", "{detail}");
    assert!(detail["final_metrics"].is_object(), "{detail}");
    let report = web.call("GET", &format!("/api/missions/{id}/report"), "").await;
    assert_eq!(report.status, 200, "{}", report.body);
    assert_eq!(report.json()["figures"].as_array().map(Vec::len), Some(4));
    // The running service documents exactly the routes it serves.
    let doc = web.call("GET", "/api/openapi.json", "").await.json();
    let mut paths: Vec<&str> =
        doc["paths"].as_object().map(|p| p.keys().map(String::as_str).collect()).unwrap_or_default();
    paths.sort_unstable();
    assert_eq!(
        paths,
        [
            "/api/agents",
            "/api/campaigns",
            "/api/campaigns/{id}",
            "/api/campaigns/{id}/CAMPAIGN.md",
            "/api/campaigns/{id}/figures/{name}",
            "/api/campaigns/{id}/progress",
            "/api/campaigns/{id}/samples.arrow",
            "/api/campaigns/{id}/samples.csv",
            "/api/estop",
            "/api/missions",
            "/api/missions/{id}",
            "/api/missions/{id}/formation",
            "/api/missions/{id}/history",
            "/api/missions/{id}/recording.mcap",
            "/api/missions/{id}/report",
            "/api/missions/{id}/stop",
            "/api/missions/{id}/telemetry",
            "/api/scenarios",
            "/api/telemetry"
        ]
    );
    for path in &paths {
        let served = web.call("GET", &path.replace("{id}", &id.to_string()), "").await;
        assert!(
            served.status != 404 || served.json()["detail"] != "no such endpoint",
            "{path} is documented but not served"
        );
    }
    let stop_again = web.call("POST", &format!("/api/missions/{id}/stop"), "").await;
    // The mission completed: the coordinator refuses to stop it again, a conflict.
    assert_eq!(stop_again.status, 409, "a completed mission cannot be stopped: {}", stop_again.body);
    assert!(
        stop_again.json()["detail"].as_str().unwrap_or_default().contains("already"),
        "{}",
        stop_again.body
    );
    let late =
        web.call("POST", &format!("/api/missions/{id}/formation"), r#"{"formation":{"shape":"v"}}"#).await;
    assert_eq!(late.status, 409, "a finished mission cannot be re-formed: {}", late.body);
    assert!(late.json()["detail"].as_str().unwrap_or_default().contains("already"), "{}", late.body);

    // Waypoints and explicit gains fly; gains violating Theorem 2 are refused by name.
    let violating = r#"{"gains":{"k_p":4,"k_v":[4,3.1,4],"k_zeta":2,"k_eta":[0.2,0.2,0.25]}}"#;
    let bad = web.call("POST", "/api/missions", violating).await;
    assert_eq!(bad.status, 422, "{}", bad.body);
    assert!(
        bad.json()["detail"].as_str().unwrap_or_default().contains("K_v on y: 3.1 < 4 required by (17)"),
        "{}",
        bad.body
    );
    let body = concat!(
        r#"{"reference":{"waypoints":[[0,0,0.5],[1.5,0,1],[1.5,1.5,1]],"speed_mps":1},"#,
        r#""followers":2,"duration_s":3,"clock":"lockstep","gains":{"k_p":5,"k_v":5,"#,
        r#""k_zeta":3,"k_eta":1}}"#,
    );
    let created = web.call("POST", "/api/missions", body).await;
    assert_eq!(created.status, 201, "{}", created.body);
    let id = created.json()["id"].as_u64().expect("id");
    let detail =
        integration_tests::within(Duration::from_secs(60), "the waypoint mission completes", async {
            loop {
                let d = web.call("GET", &format!("/api/missions/{id}"), "").await.json();
                if d["lifecycle"] == "completed" && d["final_metrics"].is_object() {
                    return d;
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        })
        .await;
    assert_eq!(detail["scenario"], "waypoints", "{detail}");
    assert_eq!(detail["final_metrics"]["scenario"], "waypoints", "{detail}");

    // The e-stop is re-published until its agents show they no longer fly: every present agent
    // does (200); an id no agent has is named once the command timeout has passed (202).
    let all = web.call("POST", "/api/estop", "{}").await;
    assert_eq!(
        (all.status, all.json()["unacknowledged"].clone()),
        (200, serde_json::json!([])),
        "{}",
        all.body
    );
    let started = Instant::now();
    let ghost = web.call("POST", "/api/estop", r#"{"agents": [1, 4000]}"#).await;
    assert_eq!(ghost.status, 202, "{}", ghost.body);
    assert_eq!(ghost.json()["unacknowledged"], serde_json::json!([4000]), "{}", ghost.body);
    assert!(
        started.elapsed() >= Duration::from_millis(1500),
        "answered before the timeout: {:?}",
        started.elapsed()
    );
}
