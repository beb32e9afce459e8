//! Test fixtures: a recording fake coordinator link, an app fed by a test-held input channel,
//! and sample wire messages.
#![allow(dead_code)]
// Test fixtures panic on a broken fixture by design (clippy's test exemption does not reach them).
#![allow(clippy::unwrap_used)]

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use axum::Router;
use http_body_util::BodyExt;
use tokio::sync::mpsc;
use tower::ServiceExt;
use web::bus::{CommandLink, EStopFuture, ReplyFuture};
use web::telemetry::{self, Input};
use wire::{
    AgentId, AgentState, AgentStatus, EStop, Health, Lifecycle, MissionReply, MissionRequest, Mode, Role,
    StatusReport,
};

/// Answers like a coordinator and records every request it got.
#[derive(Default)]
pub struct FakeLink {
    pub sent: Mutex<Vec<MissionRequest>>,
    next: AtomicU64,
    /// When set, a `Reform` is refused with this reason.
    pub refuse_reform: Mutex<Option<String>>,
    /// Every e-stop published.
    pub estops: Mutex<Vec<EStop>>,
    /// The agents that do not acknowledge an e-stop (as if absent).
    pub estop_deaf: Mutex<Vec<AgentId>>,
}

impl FakeLink {
    pub fn sent(&self) -> Vec<MissionRequest> {
        self.sent.lock().unwrap().clone()
    }
    pub fn starts(&self) -> usize {
        self.sent().iter().filter(|r| matches!(r, MissionRequest::Start(_))).count()
    }
}

impl CommandLink for FakeLink {
    fn request(&self, request: MissionRequest) -> ReplyFuture<'_> {
        self.sent.lock().unwrap().push(request.clone());
        let reply = match request {
            MissionRequest::Start(spec) => {
                let mission = self.next.fetch_add(1, Ordering::SeqCst) + 1;
                MissionReply::Accepted { mission, epoch: 1, leader: spec.leader.unwrap_or(AgentId(0)) }
            }
            MissionRequest::Stop { mission } => MissionReply::Stopped { mission },
            MissionRequest::Status { mission: Some(m) } if m <= self.next.load(Ordering::SeqCst) => {
                let agent =
                    |id, role| AgentStatus { agent: AgentId(id), role, mode: Mode::Flying, last_seen_ms: 5 };
                let agents = vec![agent(0, Role::Leader), agent(1, Role::Follower)];
                MissionReply::Status(StatusReport {
                    mission: m,
                    lifecycle: Lifecycle::Running,
                    epoch: 1,
                    leader: Some(AgentId(0)),
                    agents,
                })
            }
            MissionRequest::Status { .. } => MissionReply::Refused { reason: "unknown mission".into() },
            MissionRequest::Reform { mission, leader, .. } => {
                match self.refuse_reform.lock().unwrap().clone() {
                    Some(reason) => MissionReply::Refused { reason },
                    None => {
                        MissionReply::Reformed { mission, epoch: 2, leader: leader.unwrap_or(AgentId(0)) }
                    }
                }
            }
        };
        Box::pin(async move { Ok(reply) })
    }

    /// Acknowledged by every agent but the deaf ones it is for (an e-stop for every agent is for
    /// the deaf ones too).
    fn estop(&self, estop: EStop) -> EStopFuture<'_> {
        let deaf = self.estop_deaf.lock().unwrap().clone();
        let missing =
            deaf.into_iter().filter(|a| estop.agents.as_ref().is_none_or(|ids| ids.contains(a))).collect();
        self.estops.lock().unwrap().push(estop);
        Box::pin(async move { Ok(missing) })
    }
}

pub struct TestApp {
    pub app: Router,
    pub link: Arc<FakeLink>,
    pub inputs: mpsc::Sender<Input>,
    pub state: web::AppState,
}

pub fn test_app(token: Option<&str>, cors: &[&str]) -> TestApp {
    let link = Arc::new(FakeLink::default());
    let (tx, rx) = mpsc::channel(1024);
    let (handle, _task) = telemetry::spawn(rx, Duration::from_millis(20), std::future::pending());
    let state = web::AppState::new(
        link.clone(),
        handle,
        token.map(str::to_string),
        cors.iter().map(|c| c.parse().unwrap()).collect(),
    );
    TestApp { app: web::app(state.clone()), link, inputs: tx, state }
}

pub fn sample(
    agent: u32,
    mission: u64,
    role: Role,
    p: [f64; 3],
    time_s: f64,
    err: Option<f64>,
) -> AgentState {
    let mut state = [0.0; 12];
    state[..3].copy_from_slice(&p);
    AgentState {
        seq: 0,
        time_s,
        state,
        thrust_n: 4.9,
        health: Health { leader_age_ms: (role != Role::Leader).then_some(3), ..Health::default() },
        role,
        formation_error_m: err,
        ..AgentState::at_rest(AgentId(agent), mission, (time_s * 1000.0) as u64)
    }
}

pub async fn feed(t: &TestApp, s: AgentState) {
    t.inputs.send(Input::State(Box::new(s), Instant::now())).await.unwrap();
}

pub async fn present(t: &TestApp, agent: u32) {
    t.inputs.send(Input::Presence { agent: AgentId(agent), present: true }).await.unwrap();
}

/// Sends a request; returns status, headers and the JSON body (Null when empty or not JSON).
pub async fn call(
    app: &Router,
    req: Request<Body>,
) -> (StatusCode, axum::http::HeaderMap, serde_json::Value) {
    let resp = app.clone().oneshot(req).await.unwrap();
    let status = resp.status();
    let headers = resp.headers().clone();
    let bytes = resp.into_body().collect().await.unwrap().to_bytes();
    (status, headers, serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null))
}

/// A request's status, content type and raw body (for the binary answers).
pub async fn call_bytes(app: &Router, req: Request<Body>) -> (StatusCode, String, Vec<u8>) {
    let resp = app.clone().oneshot(req).await.unwrap();
    let status = resp.status();
    let kind = resp.headers().get("content-type").and_then(|v| v.to_str().ok()).unwrap_or("").to_string();
    (status, kind, resp.into_body().collect().await.unwrap().to_bytes().to_vec())
}

pub fn post(uri: &str, body: &str) -> Request<Body> {
    Request::post(uri).header("content-type", "application/json").body(Body::from(body.to_string())).unwrap()
}

pub fn get(uri: &str) -> Request<Body> {
    Request::get(uri).body(Body::empty()).unwrap()
}

/// A real HTTP request to a running service: status and JSON body.
pub async fn http(
    addr: std::net::SocketAddr,
    method: &str,
    path: &str,
    body: &str,
) -> (u16, serde_json::Value) {
    let a = web::client::request(addr, method, path, body, &[], Duration::from_secs(10)).await.unwrap();
    (a.status, a.json())
}
