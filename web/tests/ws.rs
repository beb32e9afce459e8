//! The WebSocket streams with a real client (tokio-tungstenite) against real Zenoh telemetry:
//! a second zenoh session (a router on a free loopback port) publishes `AgentState`s and
//! `Event`s and answers the command queryable, as the coordinator and agents would.
// A failed unwrap is a failed test; `allow-unwrap-in-tests` does not reach helper functions.
#![allow(clippy::unwrap_used)]

mod common;

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use serde_json::Value;
use tokio_tungstenite::tungstenite::Message;
use wire::keys::Key;
use wire::{AgentId, Event, EventKind, MissionReply, MissionRequest, Prefix, Role};
use zenoh::Session;

const T: Duration = Duration::from_secs(10);

fn free_port() -> u16 {
    wire::session::free_port().unwrap()
}

struct World {
    hub: Session,
    prefix: Prefix,
    http: SocketAddr,
}

/// A router session, the web service connected to it, and its HTTP address.
async fn world(frame_hz: f64) -> World {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let hub =
        wire::session::open(wire::session::router_config(std::slice::from_ref(&endpoint), &[]).unwrap())
            .await
            .unwrap();
    let prefix: Prefix = format!("ws-test-{}", std::process::id() ^ u32::from(free_port())).parse().unwrap();
    let options = web::Options {
        connect: vec![endpoint],
        prefix: prefix.clone(),
        token: None,
        cors_origins: vec![],
        frame_hz,
        command_timeout: Duration::from_secs(2),
        record: None,
        foxglove: None,
    };
    let state = web::launch(&options, std::future::pending()).await.unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let http = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, web::app(state)).await });
    // Publish only once the web service's subscriptions have reached the router: a state or
    // event key then has a matching subscriber.
    for key in [Key::state(&prefix, AgentId(0)), Key::event(&prefix)] {
        let publisher = hub.declare_publisher(key.to_keyexpr().unwrap()).await.unwrap();
        tokio::time::timeout(T, async {
            while !publisher.matching_status().await.unwrap().matching() {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        })
        .await
        .expect("the web service subscribes in time");
    }
    World { hub, prefix, http }
}

async fn publish_state(w: &World, agent: u32, mission: u64, role: Role, x: f64, t: f64) {
    let s = common::sample(
        agent,
        mission,
        role,
        [x, f64::from(agent), 1.0],
        t,
        (role == Role::Follower).then_some(0.1),
    );
    w.hub.put(Key::state(&w.prefix, AgentId(agent)).to_keyexpr().unwrap(), wire::encode(&s)).await.unwrap();
}

async fn next_frame<S>(ws: &mut S) -> Value
where
    S: futures_util::Stream<Item = Result<Message, tokio_tungstenite::tungstenite::Error>> + Unpin,
{
    loop {
        match tokio::time::timeout(T, ws.next()).await.expect("a frame in time").expect("open").expect("ok") {
            Message::Text(t) => return serde_json::from_str(&t).unwrap(),
            _ => continue,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn frames_carry_live_states_and_events_at_the_asked_rate() {
    let w = world(50.0).await;
    let (mut all, _) =
        tokio_tungstenite::connect_async(format!("ws://{}/api/telemetry?hz=20", w.http)).await.unwrap();
    // The mission stream of an unknown mission is a 404 before the upgrade.
    assert!(tokio_tungstenite::connect_async(format!("ws://{}/api/missions/7/telemetry", w.http))
        .await
        .is_err());

    let publisher = async {
        for k in 0..100 {
            let t = f64::from(k) * 0.01;
            publish_state(&w, 0, 7, Role::Leader, t, t).await;
            publish_state(&w, 1, 7, Role::Follower, t - 2.0, t).await;
            if k == 50 {
                let e = Event {
                    mission: 7,
                    epoch: 2,
                    time_s: t,
                    kind: EventKind::LeaderChanged { old: Some(AgentId(0)), new: AgentId(0) },
                };
                w.hub.put(Key::event(&w.prefix).to_keyexpr().unwrap(), wire::encode(&e)).await.unwrap();
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    };
    let reader = async {
        let start = Instant::now();
        let mut frames = Vec::new();
        while start.elapsed() < Duration::from_millis(1500) {
            let Ok(Some(Ok(Message::Text(t)))) =
                tokio::time::timeout(Duration::from_millis(600), all.next()).await
            else {
                break;
            };
            frames.push((Instant::now(), serde_json::from_str::<Value>(&t).unwrap()));
        }
        frames
    };
    let ((), frames) = tokio::join!(publisher, reader);
    assert!(frames.len() >= 10, "only {} frames", frames.len());
    let gaps: Vec<Duration> = frames.windows(2).map(|f| f[1].0 - f[0].0).collect();
    let mean = gaps.iter().sum::<Duration>() / u32::try_from(gaps.len()).unwrap();
    assert!(mean >= Duration::from_millis(40), "asked for 20 Hz, frames every {mean:?}");
    let last = &frames.last().unwrap().1;
    assert_eq!(last["agents"].as_array().unwrap().len(), 2, "{last}");
    assert_eq!(last["dropped"], 0);
    let xs: Vec<f64> = frames.iter().filter_map(|(_, f)| f["agents"][0]["p_m"][0].as_f64()).collect();
    assert!(xs.last().unwrap() > xs.first().unwrap(), "the leader does not move: {xs:?}");
    assert_eq!(
        last["agents"][1]["leader_distance_m"].as_f64().map(|d| (d - 5f64.sqrt()).abs() < 1e-9),
        Some(true),
        "{last}"
    );
    let events: Vec<&Value> = frames.iter().flat_map(|(_, f)| f["events"].as_array().unwrap()).collect();
    assert!(events.iter().any(|e| e["kind"] == "leader_changed" && e["mission"] == 7), "{events:?}");

    // Now mission 7 is known: its own stream works and carries only its agents.
    let (mut one, _) =
        tokio_tungstenite::connect_async(format!("ws://{}/api/missions/7/telemetry", w.http)).await.unwrap();
    publish_state(&w, 0, 7, Role::Leader, 9.0, 2.0).await;
    publish_state(&w, 5, 8, Role::Leader, 0.0, 2.0).await;
    let f = next_frame(&mut one).await;
    assert_eq!(f["mission"], 7);
    assert!(f["agents"].as_array().unwrap().iter().all(|a| a["mission"] == 7), "{f}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_client_loses_frames_without_slowing_the_others() {
    let w = world(50.0).await;
    let url = format!("ws://{}/api/telemetry", w.http);
    let (slow, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    let (mut fast, _) = tokio_tungstenite::connect_async(&url).await.unwrap();
    // Large frames (200 agents) fill the slow client's socket buffers quickly.
    let publishing = async {
        let start = Instant::now();
        let mut k = 0u32;
        while start.elapsed() < Duration::from_secs(4) {
            for a in 0..200 {
                publish_state(
                    &w,
                    a,
                    1,
                    if a == 0 { Role::Leader } else { Role::Follower },
                    f64::from(k),
                    f64::from(k) * 0.02,
                )
                .await;
            }
            k += 1;
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    };
    // The service only sends frames while states arrive: stop reading half a second before the
    // publisher stops, or the last wait could outlive the data.
    let reading = async {
        let start = Instant::now();
        let mut n = 0;
        while start.elapsed() < Duration::from_millis(3500) {
            let f = next_frame(&mut fast).await;
            assert_eq!(f["dropped"], 0, "the fast client lost frames");
            n += 1;
        }
        n
    };
    let ((), fast_frames) = tokio::join!(publishing, reading);
    assert!(fast_frames >= 100, "the fast client got only {fast_frames} frames in 3.5 s");
    // The slow client now reads: somewhere in what is left, it is told it lost frames.
    let mut slow = slow;
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut dropped = 0;
    while Instant::now() < deadline && dropped == 0 {
        match tokio::time::timeout(Duration::from_secs(2), slow.next()).await {
            Ok(Some(Ok(Message::Text(t)))) => {
                dropped = serde_json::from_str::<Value>(&t).unwrap()["dropped"].as_u64().unwrap()
            }
            Ok(Some(Ok(_))) => {}
            _ => {
                publish_state(&w, 0, 1, Role::Leader, 0.0, 99.0).await;
            }
        }
    }
    assert!(dropped > 0, "the slow client was never told it lost frames");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missions_start_over_the_real_command_queryable() {
    let w = world(50.0).await;
    let queryable = w.hub.declare_queryable(Key::command(&w.prefix).to_keyexpr().unwrap()).await.unwrap();
    let answering = tokio::spawn(async move {
        let mut got = Vec::new();
        while let Ok(q) = queryable.recv_async().await {
            let request: MissionRequest = wire::decode(&q.payload().unwrap().to_bytes()).unwrap();
            let reply = match &request {
                MissionRequest::Start(_) => {
                    MissionReply::Accepted { mission: 42, epoch: 1, leader: AgentId(0) }
                }
                _ => MissionReply::Refused { reason: "test".into() },
            };
            q.reply(q.key_expr().clone(), wire::encode(&reply)).await.unwrap();
            got.push(request);
            if got.len() == 1 {
                return got;
            }
        }
        got
    });
    let (status, body) = common::http(
        w.http,
        "POST",
        "/api/missions",
        r#"{"scenario":"square","followers":2,"clock":"lockstep"}"#,
    )
    .await;
    assert_eq!(status, 201, "{body}");
    assert_eq!(body["id"], 42);
    let got = tokio::time::timeout(T, answering).await.unwrap().unwrap();
    let [MissionRequest::Start(spec)] = got.as_slice() else { panic!("{got:?}") };
    assert_eq!(
        (spec.scenario.as_str(), spec.followers, spec.clock),
        ("square", 2, wire::ClockMode::Lockstep)
    );
    let (status, body) =
        common::http(w.http, "POST", "/api/missions", r#"{"followers":1,"gamma":0.9}"#).await;
    assert_eq!((status, body["field"].as_str()), (422, Some("gamma")));
}
