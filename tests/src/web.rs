//! Harness pieces for the web tests (`tests/tests/web_*.rs`, which include this file with
//! `#[path]`): the `web` binary as a real process, a stand-in swarm on a real zenoh router for
//! tests that must not depend on the runtime crates, and headless Chromium driven over the
//! DevTools protocol (CDP) with tokio-tungstenite.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, Once};
use std::time::{Duration, Instant};

use base64::Engine as _;
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};
use tokio_tungstenite::tungstenite::Message;
use wire::keys::Key;
use wire::{AgentId, AgentState, Event, EventKind, Health, Lifecycle, MissionReply, MissionRequest, Mode, Prefix, Role};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// A free loopback port (bound and released; good enough for tests on one host).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("a free port")
}

/// A prefix no other test run uses.
pub fn unique_prefix(tag: &str) -> Prefix {
    static N: AtomicU64 = AtomicU64::new(0);
    format!("{tag}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::SeqCst)).parse().expect("valid prefix")
}

/// Path of a workspace binary, built once per test process. On CI (`CI` set) a binary that
/// `.ci/run` already built is used as it is: building one package alone resolves features
/// differently from the workspace build and would recompile half the dependency tree.
pub fn binary(package: &str, name: &str) -> PathBuf {
    static BUILD: Once = Once::new();
    let path = root().join("target/debug").join(name);
    if std::env::var_os("CI").is_some() && path.is_file() {
        return path;
    }
    BUILD.call_once(|| {
        let status = std::process::Command::new(env!("CARGO")).args(["build", "-q", "-p", package, "--bin", name]).current_dir(root()).status().expect("cargo runs");
        assert!(status.success(), "building {name} failed");
    });
    path
}

/// `web` as a child process; killed when dropped.
pub struct WebProcess {
    pub child: Child,
    pub addr: SocketAddr,
}

impl WebProcess {
    /// Starts `web --connect ENDPOINT --prefix P --listen 127.0.0.1:0` and waits for its
    /// "listening on" line.
    pub async fn start(endpoint: &str, prefix: &Prefix, extra: &[&str]) -> Self {
        let mut child = Command::new(binary("web", "web"))
            .args(["--connect", endpoint, "--prefix", prefix.as_str(), "--listen", "127.0.0.1:0"])
            .args(extra)
            .stdout(Stdio::piped())
            .kill_on_drop(true)
            .spawn()
            .expect("web starts");
        let stdout = child.stdout.take().expect("stdout");
        let mut lines = BufReader::new(stdout).lines();
        let addr = tokio::time::timeout(Duration::from_secs(30), async {
            while let Ok(Some(line)) = lines.next_line().await {
                if let Some(addr) = line.strip_prefix("web: listening on http://") {
                    return addr.parse::<SocketAddr>().expect("an address");
                }
            }
            panic!("web exited before listening");
        })
        .await
        .expect("web listens within 30 s");
        tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
        Self { child, addr }
    }

    pub async fn call(&self, method: &str, path: &str, body: &str) -> web::client::Answer {
        web::client::request(self.addr, method, path, body, &[], Duration::from_secs(10)).await.expect("an answer")
    }
}

/// A zenoh router session listening on a free loopback port.
pub async fn router() -> (zenoh::Session, String) {
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let config = wire::session::router_config(std::slice::from_ref(&endpoint), &[]).expect("config");
    (wire::session::open(config).await.expect("router opens"), endpoint)
}

/// A stand-in for coordinator + agents, speaking the wire protocol on a real zenoh session:
/// answers the command queryable and flies each started mission kinematically (the leader on
/// the scenario's reference, followers on their geometry), publishing states at 50 Hz.
pub struct FakeSwarm {
    pub requests: Arc<Mutex<Vec<MissionRequest>>>,
}

fn state(agent: u32, mission: u64, role: Role, p: [f64; 3], psi: f64, t: f64, err: Option<f64>) -> AgentState {
    let mut s = [0.0; 12];
    s[..3].copy_from_slice(&p);
    s[8] = psi;
    AgentState {
        agent: AgentId(agent),
        mission,
        seq: (t * 50.0) as u64,
        step: (t * 1000.0) as u64,
        time_s: t,
        state: s,
        accel_mps2: [0.0; 3],
        yaw_rate_rad_s: 0.0,
        yaw_accel_rad_s2: 0.0,
        thrust_n: 4.9,
        torque_nm: [0.0; 3],
        mode: Mode::Flying,
        health: Health { decode_errors: 0, missed_deadlines: 0, leader_age_ms: (role == Role::Follower).then_some(20) },
        role,
        epoch: 1,
        formation_error_m: err,
    }
}

async fn fly(session: zenoh::Session, prefix: Prefix, mission: u64, spec: wire::MissionSpec, stop: Arc<Mutex<bool>>) {
    let Ok(scenario) = sim::scenario::Scenario::named(&spec.scenario) else { return };
    let followers = spec.followers as usize;
    let geometries: Vec<control::Geometry> = match &spec.formation {
        wire::FormationSpec::Shape { name, spacing_m } => control::formation::shape(name, followers, *spacing_m).unwrap_or_default(),
        wire::FormationSpec::Explicit(gs) => gs.iter().map(|g| control::Geometry { d_m: g.d_m, rho_rad: g.rho_rad, sigma_rad: g.sigma_rad }).collect(),
    };
    let event = |kind, t| Event { mission, epoch: 1, time_s: t, kind };
    let put = |key: Key, bytes: Vec<u8>| {
        let session = session.clone();
        async move {
            if let Ok(ke) = key.to_keyexpr() {
                let _ = session.put(ke, bytes).await;
            }
        }
    };
    put(Key::event(&prefix), wire::encode(&event(EventKind::LeaderChanged { old: None, new: AgentId(0) }, 0.0))).await;
    put(Key::event(&prefix), wire::encode(&event(EventKind::MissionState(Lifecycle::Running), 0.0))).await;
    let duration = spec.duration_s.unwrap_or(scenario.duration_s);
    // Four times real time, so a short test sees a good part of the path.
    let start = Instant::now();
    let mut tick = tokio::time::interval(Duration::from_millis(20));
    loop {
        tick.tick().await;
        let t = start.elapsed().as_secs_f64() * 4.0;
        if t > duration || *stop.lock().expect("lock") {
            break;
        }
        let r = scenario.reference.sample(t);
        let leader = control::LeaderSample { p: r.p, v: r.v, a: r.a, psi_rad: r.psi_rad, psi_rate_rad_s: 0.0, psi_acc_rad_s2: 0.0 };
        put(Key::state(&prefix, AgentId(0)), wire::encode(&state(0, mission, Role::Leader, [r.p[0], r.p[1], r.p[2]], r.psi_rad, t, None))).await;
        for (i, g) in geometries.iter().enumerate() {
            let target = control::follower_target(g, &leader);
            let lag = 0.3 * (-t / 8.0).exp();
            let p = [target.p[0] + lag, target.p[1] - lag, target.p[2]];
            let id = u32::try_from(i + 1).unwrap_or(u32::MAX);
            put(Key::state(&prefix, AgentId(id)), wire::encode(&state(id, mission, Role::Follower, p, r.psi_rad, t, Some(lag * 2f64.sqrt())))).await;
        }
    }
    let stopped = *stop.lock().expect("lock");
    let end = if stopped { Lifecycle::Aborted } else { Lifecycle::Completed };
    put(Key::event(&prefix), wire::encode(&event(EventKind::MissionState(end), duration))).await;
    if !stopped {
        put(Key::event(&prefix), wire::encode(&event(EventKind::Completed { metrics_json: json!({"formation_rmse_m": 0.05}).to_string() }, duration))).await;
    }
}

impl FakeSwarm {
    /// Serves `prefix` on `session` until the session closes.
    pub async fn start(session: zenoh::Session, prefix: Prefix) -> Self {
        let requests = Arc::new(Mutex::new(Vec::new()));
        let queryable = session.declare_queryable(Key::command(&prefix).to_keyexpr().expect("key")).await.expect("queryable");
        let log = Arc::clone(&requests);
        tokio::spawn(async move {
            let mut next = 0u64;
            let mut stops: Vec<(u64, Arc<Mutex<bool>>)> = Vec::new();
            while let Ok(q) = queryable.recv_async().await {
                let Some(Ok(request)) = q.payload().map(|p| wire::decode::<MissionRequest>(&p.to_bytes())) else { continue };
                log.lock().expect("lock").push(request.clone());
                let reply = match request {
                    MissionRequest::Start(spec) => {
                        next += 1;
                        let stop = Arc::new(Mutex::new(false));
                        stops.push((next, Arc::clone(&stop)));
                        tokio::spawn(fly(session.clone(), prefix.clone(), next, spec, stop));
                        MissionReply::Accepted { mission: next, epoch: 1, leader: AgentId(0) }
                    }
                    MissionRequest::Stop { mission } => match stops.iter().find(|(m, _)| *m == mission) {
                        Some((_, flag)) => {
                            *flag.lock().expect("lock") = true;
                            MissionReply::Stopped { mission }
                        }
                        None => MissionReply::Refused { reason: format!("no mission {mission}") },
                    },
                    MissionRequest::Status { .. } => MissionReply::Refused { reason: "status not kept by the fake".into() },
                };
                let _ = q.reply(q.key_expr().clone(), wire::encode(&reply)).await;
            }
        });
        Self { requests }
    }
}

/// Headless Chromium with a fresh profile, driven over CDP; killed when dropped.
pub struct Browser {
    child: Child,
    ws: tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>,
    session: String,
    next_id: u64,
    _profile: TempDir,
}

/// A directory removed when dropped.
pub struct TempDir(pub PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The Chromium binary, if installed (`.ci/deps-web.sh` installs it).
pub fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"].iter().find_map(|name| {
        std::env::var_os("PATH").and_then(|paths| std::env::split_paths(&paths).map(|p| p.join(name)).find(|p| p.is_file()))
    })
}

impl Browser {
    pub async fn launch(exe: &Path, width: u32, height: u32) -> Self {
        let profile = TempDir(std::env::temp_dir().join(format!("web-test-chromium-{}-{}", std::process::id(), free_port())));
        let mut child = Command::new(exe)
            .args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--disable-dev-shm-usage", "--remote-debugging-port=0"])
            .arg(format!("--user-data-dir={}", profile.0.display()))
            .arg(format!("--window-size={width},{height}"))
            .arg("about:blank")
            .stderr(Stdio::piped())
            .stdout(Stdio::null())
            .kill_on_drop(true)
            .spawn()
            .expect("chromium starts");
        let mut lines = BufReader::new(child.stderr.take().expect("stderr")).lines();
        let url = tokio::time::timeout(Duration::from_secs(30), async {
            while let Ok(Some(line)) = lines.next_line().await {
                if let Some(i) = line.find("ws://") {
                    return line[i..].trim().to_string();
                }
            }
            panic!("chromium exited before opening DevTools");
        })
        .await
        .expect("DevTools within 30 s");
        tokio::spawn(async move { while let Ok(Some(_)) = lines.next_line().await {} });
        let (ws, _) = tokio_tungstenite::connect_async(url).await.expect("CDP connects");
        let mut b = Self { child, ws, session: String::new(), next_id: 0, _profile: profile };
        let target = b.command(None, "Target.createTarget", json!({"url": "about:blank"})).await;
        let target_id = target["targetId"].as_str().expect("targetId").to_string();
        let attached = b.command(None, "Target.attachToTarget", json!({"targetId": target_id, "flatten": true})).await;
        b.session = attached["sessionId"].as_str().expect("sessionId").to_string();
        b.page("Page.enable", json!({})).await;
        b.page("Runtime.enable", json!({})).await;
        b.page("Emulation.setDeviceMetricsOverride", json!({"width": width, "height": height, "deviceScaleFactor": 1, "mobile": false})).await;
        b
    }

    async fn command(&mut self, session: Option<&str>, method: &str, params: Value) -> Value {
        self.next_id += 1;
        let id = self.next_id;
        let mut msg = json!({"id": id, "method": method, "params": params});
        if let Some(s) = session {
            msg["sessionId"] = json!(s);
        }
        self.ws.send(Message::Text(msg.to_string().into())).await.expect("CDP send");
        loop {
            let m = tokio::time::timeout(Duration::from_secs(30), self.ws.next()).await.expect("CDP answers").expect("CDP open").expect("CDP ok");
            let Message::Text(t) = m else { continue };
            let v: Value = serde_json::from_str(&t).expect("CDP JSON");
            if v["id"] == id {
                assert!(v.get("error").is_none(), "{method}: {v}");
                return v["result"].clone();
            }
        }
    }

    /// A CDP command to the page.
    pub async fn page(&mut self, method: &str, params: Value) -> Value {
        let s = self.session.clone();
        self.command(Some(&s), method, params).await
    }

    pub async fn goto(&mut self, url: &str) {
        self.page("Page.navigate", json!({"url": url})).await;
    }

    /// Evaluates `expression` in the page (promises awaited) and returns its value.
    pub async fn eval(&mut self, expression: &str) -> Value {
        let r = self.page("Runtime.evaluate", json!({"expression": expression, "returnByValue": true, "awaitPromise": true})).await;
        assert!(r.get("exceptionDetails").is_none(), "{expression}: {r}");
        r["result"]["value"].clone()
    }

    /// Polls `expression` until it is `true` or `timeout` passes.
    pub async fn wait_for(&mut self, expression: &str, timeout: Duration) -> bool {
        let deadline = Instant::now() + timeout;
        while Instant::now() < deadline {
            if self.eval(expression).await == json!(true) {
                return true;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        false
    }

    /// Saves a PNG screenshot of the viewport to `path`.
    pub async fn screenshot(&mut self, path: &Path) {
        let r = self.page("Page.captureScreenshot", json!({"format": "png"})).await;
        let png = base64::engine::general_purpose::STANDARD.decode(r["data"].as_str().expect("data")).expect("base64");
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).expect("artifact dir");
        }
        std::fs::write(path, png).expect("screenshot written");
    }

    /// Asks the browser to quit (it may drop the connection before answering), then waits.
    pub async fn close(mut self) {
        self.next_id += 1;
        let msg = json!({"id": self.next_id, "method": "Browser.close", "params": {}});
        let _ = self.ws.send(Message::Text(msg.to_string().into())).await;
        let _ = tokio::time::timeout(Duration::from_secs(5), self.child.wait()).await;
    }
}
