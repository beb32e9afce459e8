//! Harness pieces for the web tests (`tests/tests/web_*.rs`, which include this file with
//! `#[path]`; the swarm itself comes from the runtime harness, [`integration_tests::Swarm`]):
//! the `web` binary as a real process, and headless Chromium driven over the DevTools
//! protocol (CDP) with tokio-tungstenite.
#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use base64::Engine as _;
use futures_util::{SinkExt, StreamExt};
use integration_tests::TempDir;
use serde_json::{json, Value};
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::process::{Child, Command};
use tokio_tungstenite::tungstenite::Message;
use wire::Prefix;

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// Path of a workspace binary: the runtime harness's one `cargo build --workspace --bins`
/// (a build of one package alone would resolve other features and rebuild half the tree).
pub fn binary(_package: &str, name: &str) -> PathBuf {
    integration_tests::bin(name)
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
            .args(wire::launch::web_args(prefix, endpoint, "127.0.0.1:0"))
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

    /// Waits until the web roster shows at least `n` present agents.
    pub async fn wait_present(&self, n: usize, timeout: Duration) {
        integration_tests::within(timeout, "agents present in the web roster", async {
            loop {
                let roster = self.call("GET", "/api/agents", "").await.json();
                if roster.as_array().map_or(0, |a| a.iter().filter(|x| x["present"] == true).count()) >= n {
                    return;
                }
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        })
        .await;
    }

    /// Starts a mission with `body` over REST and waits until it is completed; its number.
    pub async fn fly(&self, body: &str, timeout: Duration) -> u64 {
        let created = self.call("POST", "/api/missions", body).await;
        assert_eq!(created.status, 201, "{}", created.body);
        let id = created.json()["id"].as_u64().expect("id");
        integration_tests::within(timeout, "the mission completes", async {
            while self.call("GET", &format!("/api/missions/{id}"), "").await.json()["lifecycle"]
                != "completed"
            {
                tokio::time::sleep(Duration::from_millis(200)).await;
            }
        })
        .await;
        id
    }

    pub async fn call(&self, method: &str, path: &str, body: &str) -> web::client::Answer {
        web::client::request(self.addr, method, path, body, &[], Duration::from_secs(10))
            .await
            .expect("an answer")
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

/// The Chromium binary, if installed (`.ci/deps-web.sh` installs it).
pub fn chromium() -> Option<PathBuf> {
    ["chromium", "chromium-browser", "google-chrome"].iter().find_map(|name| {
        std::env::var_os("PATH")
            .and_then(|paths| std::env::split_paths(&paths).map(|p| p.join(name)).find(|p| p.is_file()))
    })
}

impl Browser {
    pub async fn launch(exe: &Path, width: u32, height: u32) -> Self {
        let profile = TempDir::new("web-test-chromium");
        let mut child = Command::new(exe)
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-quic",
                "--no-first-run",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--disable-dev-shm-usage",
                "--remote-debugging-port=0",
            ])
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
        let attached =
            b.command(None, "Target.attachToTarget", json!({"targetId": target_id, "flatten": true})).await;
        b.session = attached["sessionId"].as_str().expect("sessionId").to_string();
        b.page("Page.enable", json!({})).await;
        b.page("Runtime.enable", json!({})).await;
        b.page(
            "Emulation.setDeviceMetricsOverride",
            json!({"width": width, "height": height, "deviceScaleFactor": 1, "mobile": false}),
        )
        .await;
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
            let m = tokio::time::timeout(Duration::from_secs(30), self.ws.next())
                .await
                .expect("CDP answers")
                .expect("CDP open")
                .expect("CDP ok");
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
        let r = self
            .page(
                "Runtime.evaluate",
                json!({"expression": expression, "returnByValue": true, "awaitPromise": true}),
            )
            .await;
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
        let png = base64::engine::general_purpose::STANDARD
            .decode(r["data"].as_str().expect("data"))
            .expect("base64");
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
