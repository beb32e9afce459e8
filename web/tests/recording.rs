//! The web service records the missions it sees: against real Zenoh (a router session
//! publishes states and events as agents and the coordinator would), a mission's file is a
//! valid MCAP while it flies and once it is over (read with the `recording` crate's reader),
//! the live Foxglove server advertises the decoded channels and sends their messages, and the
//! disk budget deletes the oldest recordings first.
// A failed unwrap is a failed test; `allow-unwrap-in-tests` does not reach helper functions.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use axum::body::Body;
use axum::http::{Request, StatusCode};
use futures_util::{SinkExt, StreamExt};
use http_body_util::BodyExt;
use recording::mcap::McapReader;
use serde_json::{json, Value};
use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::Message;
use tower::ServiceExt;
use web::recorder::{library, seal, RecordOptions};
use wire::keys::Key;
use wire::{AgentId, Event, EventKind, Lifecycle, Prefix, Role};
use zenoh::Session;

const T: Duration = Duration::from_secs(20);

struct World {
    hub: Session,
    prefix: Prefix,
    app: axum::Router,
    foxglove: Option<SocketAddr>,
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("web-recording-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

async fn world(dir: &Path, max_bytes: u64, foxglove: bool) -> World {
    let port = wire::session::free_port().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let hub =
        wire::session::open(wire::session::router_config(std::slice::from_ref(&endpoint), &[]).unwrap())
            .await
            .unwrap();
    let prefix: Prefix = format!("rec-test-{}-{port}", std::process::id()).parse().unwrap();
    let options = web::Options {
        connect: vec![endpoint],
        prefix: prefix.clone(),
        token: None,
        cors_origins: vec![],
        frame_hz: 50.0,
        command_timeout: Duration::from_secs(2),
        record: Some(RecordOptions { dir: dir.to_path_buf(), max_bytes }),
        foxglove: foxglove
            .then(|| web::FoxgloveListen { addr: "127.0.0.1:0".parse().unwrap(), optional: false }),
    };
    let state = web::launch(&options, std::future::pending()).await.unwrap();
    let foxglove = state.extras.foxglove_addr;
    World { hub, prefix, app: web::app(state), foxglove }
}

async fn get(w: &World, uri: &str) -> (StatusCode, Vec<u8>) {
    let response = w.app.clone().oneshot(Request::get(uri).body(Body::empty()).unwrap()).await.unwrap();
    let status = response.status();
    (status, response.into_body().collect().await.unwrap().to_bytes().to_vec())
}

fn state(agent: u32, mission: u64, k: u32) -> wire::AgentState {
    let role = if agent == 0 { Role::Leader } else { Role::Follower };
    let t = f64::from(k) * 0.01;
    let mut s = common::sample(agent, mission, role, [t, f64::from(agent), 1.0], t, Some(0.1));
    s.seq = u64::from(k);
    s
}

async fn put_state(w: &World, s: &wire::AgentState) {
    w.hub.put(Key::state(&w.prefix, s.agent).to_keyexpr().unwrap(), wire::encode(s)).await.unwrap();
}

async fn put_event(w: &World, mission: u64, kind: EventKind) {
    let e = Event { mission, epoch: 1, time_s: 0.5, kind };
    w.hub.put(Key::event(&w.prefix).to_keyexpr().unwrap(), wire::encode(&e)).await.unwrap();
}

/// Publishes states of a probe mission until its recording exists: the tap is subscribed.
async fn until_recording(w: &World) {
    tokio::time::timeout(T, async {
        for k in 0.. {
            put_state(w, &state(9, 99, k)).await;
            if get(w, "/api/missions/99/recording.mcap").await.0 == StatusCode::OK {
                return;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    })
    .await
    .expect("the recorder hears the swarm");
}

/// `summary_start` of the footer: 0 when the file has no summary.
fn summary_start(file: &[u8]) -> u64 {
    let body = file.len() - 8 - 20;
    u64::from_le_bytes(file[body..body + 8].try_into().unwrap())
}

/// The payloads per topic, in order.
fn read(file: &[u8]) -> BTreeMap<String, Vec<Vec<u8>>> {
    let mut reader = McapReader::new(file).unwrap();
    let mut payloads = BTreeMap::<String, Vec<Vec<u8>>>::new();
    while let Some(m) = reader.next_message().unwrap() {
        payloads.entry(m.channel.topic.clone()).or_default().push(m.data);
    }
    payloads
}

/// Messages per topic.
fn per_topic(payloads: &BTreeMap<String, Vec<Vec<u8>>>) -> BTreeMap<String, usize> {
    payloads.iter().map(|(t, p)| (t.clone(), p.len())).collect()
}

type Client = tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

async fn next_text(ws: &mut Client) -> Value {
    loop {
        match tokio::time::timeout(T, ws.next()).await.expect("a message in time").unwrap().unwrap() {
            Message::Text(t) => return serde_json::from_str(&t).unwrap(),
            _ => continue,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_mission_is_recorded_while_it_flies_and_when_it_is_over_and_shown_live() {
    let dir = temp_dir("mission");
    let w = world(&dir, 1 << 30, true).await;
    until_recording(&w).await;
    assert_eq!(get(&w, "/api/missions/12345/recording.mcap").await.0, StatusCode::NOT_FOUND);
    assert_eq!(get(&w, "/api/missions/abc/recording.mcap").await.0, StatusCode::BAD_REQUEST);

    // A Foxglove client: the probe's decoded channels are advertised; subscribe to /tf.
    let mut request = format!("ws://{}/", w.foxglove.unwrap()).into_client_request().unwrap();
    request.headers_mut().insert("sec-websocket-protocol", web::foxglove::SUBPROTOCOL.parse().unwrap());
    let (mut fox, _) = tokio_tungstenite::connect_async(request).await.unwrap();
    assert_eq!(next_text(&mut fox).await["op"], "serverInfo");
    let tf = loop {
        let adv = next_text(&mut fox).await;
        let channels = adv["channels"].as_array().cloned().unwrap_or_default();
        if let Some(c) = channels.iter().find(|c| c["topic"] == "/tf") {
            assert_eq!(
                (c["encoding"].as_str(), c["schemaName"].as_str()),
                (Some("json"), Some("foxglove.FrameTransforms"))
            );
            assert!(channels.iter().all(|c| c["encoding"] == "json"), "only decoded channels go live: {adv}");
            break c["id"].as_u64().unwrap();
        }
    };
    let subscribe = json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": tf}]});
    fox.send(Message::Text(subscribe.to_string().into())).await.unwrap();

    let agents = [0u32, 1, 2];
    let steps = 40u32;
    put_event(&w, 5, EventKind::MissionState(Lifecycle::Running)).await;
    for k in 0..steps {
        for a in agents {
            put_state(&w, &state(a, 5, k)).await;
        }
    }
    // Live: a mission-5 transform reaches the Foxglove client.
    tokio::time::timeout(T, async {
        loop {
            let Message::Binary(data) = fox.next().await.unwrap().unwrap() else { continue };
            assert_eq!((data[0], u32::from_le_bytes(data[1..5].try_into().unwrap())), (1, 1));
            let tf: Value = serde_json::from_slice(&data[13..]).unwrap();
            if tf["transforms"].as_array().unwrap().iter().any(|t| t["child_frame_id"] == "agent-2") {
                return;
            }
        }
    })
    .await
    .expect("the Foxglove client sees agent 2");

    // While it flies: a valid file without summary, every state so far.
    let raw_topic = |a: u32| Key::state(&w.prefix, AgentId(a)).to_string();
    let wait_for_states = async {
        loop {
            let (status, file) = get(&w, "/api/missions/5/recording.mcap").await;
            assert_eq!(status, StatusCode::OK);
            let counts = per_topic(&read(&file));
            if agents.iter().all(|a| counts.get(&raw_topic(*a)) == Some(&(steps as usize))) {
                return file;
            }
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    };
    let live = tokio::time::timeout(T, wait_for_states).await.expect("every state recorded");
    assert_eq!(summary_start(&live), 0, "a file still being written has no summary");
    let payloads = read(&live);
    let counts = per_topic(&payloads);
    for a in agents {
        let expected: Vec<Vec<u8>> = (0..steps).map(|k| wire::encode(&state(a, 5, k))).collect();
        assert_eq!(payloads[&raw_topic(a)], expected, "agent {a}'s raw payloads, in order");
    }
    // Decoded channels (decimated in mission time by the decoder): transforms and telemetry.
    assert!(counts.get("/tf").is_some_and(|n| *n >= agents.len()), "{counts:?}");
    assert!(counts.contains_key("/agent/2/telemetry"), "{counts:?}");
    assert!(!counts.contains_key(&raw_topic(9)), "the probe mission has its own file");

    // Over: after its linger the file is finished, with a summary, and holds the same states.
    put_event(&w, 5, EventKind::MissionState(Lifecycle::Completed)).await;
    let finished = tokio::time::timeout(T, async {
        loop {
            let (_, file) = get(&w, "/api/missions/5/recording.mcap").await;
            if summary_start(&file) != 0 {
                return file;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    })
    .await
    .expect("the recording is finished after the mission");
    let counts = per_topic(&read(&finished));
    for a in agents {
        assert_eq!(counts[&raw_topic(a)], steps as usize);
    }
    assert_eq!(counts[&Key::event(&w.prefix).to_string()], 2, "{counts:?}");
    let files: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().into_string().unwrap()).collect();
    assert!(files.iter().any(|f| library::parse_name(f).is_some_and(|(m, _)| m == 5)), "{files:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A finished MCAP file of `bytes` bytes (one large record in its data section).
fn fake_recording(path: &Path, bytes: usize) {
    let mut file = seal::MAGIC.to_vec();
    let body = bytes - file.len() - 9 - seal::TRAILER_BYTES;
    file.push(0x80); // a private record: readers skip it
    file.extend_from_slice(&(body as u64).to_le_bytes());
    file.resize(file.len() + body, 7);
    file.extend(seal::trailer());
    std::fs::write(path, file).unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_budget_deletes_the_oldest_recordings_first() {
    let dir = temp_dir("budget");
    std::fs::create_dir_all(&dir).unwrap();
    let (old, newer) = (dir.join(library::file_name(1, 1000)), dir.join(library::file_name(2, 2000)));
    fake_recording(&old, 600 << 10);
    fake_recording(&newer, 600 << 10);
    let foreign = dir.join("notes.txt");
    std::fs::write(&foreign, "not a recording").unwrap();
    // A recording killed before its header reached the disk.
    let empty = dir.join(library::file_name(3, 3000));
    std::fs::write(&empty, "").unwrap();
    let w = world(&dir, library::MIN_BUDGET_BYTES, false).await;
    assert!(!old.exists(), "the oldest recording goes first");
    assert!(newer.exists() && foreign.exists(), "the newer one and files that are not recordings stay");
    assert!(!empty.exists(), "an empty recording is removed");
    assert_eq!(get(&w, "/api/missions/1/recording.mcap").await.0, StatusCode::NOT_FOUND);
    let (status, served) = get(&w, "/api/missions/2/recording.mcap").await;
    assert_eq!((status, served), (StatusCode::OK, std::fs::read(&newer).unwrap()));

    // A new mission's recording fits beside it: nothing more is deleted.
    until_recording(&w).await;
    assert!(newer.exists());
    let _ = std::fs::remove_dir_all(&dir);
}
