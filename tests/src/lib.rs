//! Integration tests live in `tests/tests`; this library holds the helpers of the runtime
//! tests (`tests/tests/runtime_*.rs`).
//!
//! # Layout
//! - [`bin`]: the real `agent`, `coordinator` and `swarm` binaries, built once per test binary.
//! - [`Proc`], [`Swarm`]: child processes on loopback (unique port and prefix per test), killed
//!   on drop.
//! - [`Probe`]: one more zenoh client that records every state and event of the prefix and
//!   sends mission requests.
//! - [`within`]: every wait has a timeout; [`TempDir`]: a directory removed on drop; [`skip`]: a
//!   test that cannot run here, which fails under CI.
//! - [`lockstep`]: the offline run a lockstep run must equal, and the bit-for-bit comparison.
//! - [`deploy`]: helpers of the deployment tests (`tests/tests/deploy_*.rs`): built binaries,
//!   `deploy/` paths, network namespaces.
//! - [`secure`]: the `swarm acl` router in the test process and each role's client config.

pub mod deploy;
pub mod lockstep;
pub mod secure;

use std::collections::BTreeMap;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use wire::keys::Pattern;
use wire::{
    AgentState, ClockMode, DecodeStats, Event, EventKind, FormationSpec, Lifecycle, MissionReply,
    MissionRequest, MissionSpec, Prefix,
};

/// `target/debug` of this build, from the executable's path: `target/debug/deps/x` for a test,
/// `target/debug/x` for a binary of this crate (`chaos`).
fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("executable path");
    let dir = exe.parent().expect("target/debug");
    if dir.file_name().is_some_and(|n| n == "deps") { dir.parent().expect("target/debug") } else { dir }
        .to_path_buf()
}

/// A python that can `import module`: CI's virtual environment (`target/ci-venv`, first on
/// its PATH), else the one on PATH.
pub fn python_with(module: &str) -> Option<PathBuf> {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/ci-venv/bin/python3");
    [venv, PathBuf::from("python3")].into_iter().find(|python| {
        Command::new(python)
            .args(["-c", &format!("import {module}")])
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    })
}

/// The path of a binary of the workspace, built (once per test binary) with the cargo that
/// runs the tests. Always `--workspace --bins --tests`, the very command `.ci/run` builds with
/// first; `wire/Cargo.toml` makes narrower builds resolve zenoh's features alike
/// (`tests/tests/feature_sets.rs`), so none of them builds zenoh a second time.
pub fn bin(name: &str) -> PathBuf {
    static BUILT: OnceLock<()> = OnceLock::new();
    BUILT.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let mut build = Command::new(cargo);
        // Cargo sets these for the test process. Inherited by the nested cargo they change
        // build-script inputs (ring reruns when CARGO_MANIFEST_DIR changes), so zenoh's TLS stack
        // would be rebuilt here and once more by the next plain `cargo build`.
        for (key, _) in std::env::vars_os() {
            let k = key.to_string_lossy();
            if [
                "CARGO_MANIFEST_",
                "CARGO_PKG_",
                "CARGO_CRATE_",
                "CARGO_BIN_",
                "CARGO_PRIMARY_PACKAGE",
                "CARGO_TARGET_TMPDIR",
                "OUT_DIR",
            ]
            .iter()
            .any(|p| k.starts_with(p))
            {
                build.env_remove(&key);
            }
        }
        let status = build
            .args(["build", "--workspace", "--bins", "--tests"])
            .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .status()
            .expect("cargo build runs");
        assert!(status.success(), "building the runtime binaries failed");
    });
    target_dir().join(name)
}

/// Tests of one binary run one at a time: realtime flights need the CPU to themselves.
pub fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// A test that cannot run here (no root, no Chromium, no Python package, no git checkout) says
/// why and lets the caller return; under CI (`CI` set, as `.ci/run` exports it) it fails
/// instead, so a missing prerequisite never passes as a skip.
pub fn skip(why: &str) {
    assert!(std::env::var_os("CI").is_none(), "cannot run under CI: {why}");
    eprintln!("skipping: {why}");
}

/// A port that was free a moment ago (`wire::session::free_port`).
pub fn free_port() -> u16 {
    wire::session::free_port().expect("free port")
}

/// A fresh directory under the system's temp dir, removed on drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(tag: &str) -> Self {
        use std::sync::atomic::{AtomicU32, Ordering};
        static N: AtomicU32 = AtomicU32::new(0);
        let dir = std::env::temp_dir().join(format!(
            "swarm-{tag}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("temp dir");
        Self(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A prefix no other test uses.
pub fn unique_prefix(tag: &str) -> Prefix {
    static N: AtomicU32 = AtomicU32::new(0);
    format!("t-{tag}-{}-{}", std::process::id(), N.fetch_add(1, Ordering::Relaxed))
        .parse()
        .expect("valid prefix")
}

/// Awaits `f` for at most `d`; a timeout fails the test with `what`.
pub async fn within<F: Future>(d: Duration, what: &str, f: F) -> F::Output {
    match tokio::time::timeout(d, f).await {
        Ok(v) => v,
        Err(_) => panic!("timed out after {d:?}: {what}"),
    }
}

/// A child process, killed (SIGKILL) on drop.
pub struct Proc {
    pub name: String,
    child: Child,
}

impl Proc {
    pub fn spawn(binary: &str, args: &[String]) -> Self {
        Self::spawn_with_env(binary, args, &[])
    }

    /// [`Proc::spawn`] with extra environment variables, e.g. `ZENOH_CONFIG`.
    pub fn spawn_with_env(binary: &str, args: &[String], env: &[(&str, &std::ffi::OsStr)]) -> Self {
        let child = Command::new(bin(binary))
            .args(args)
            .envs(env.iter().copied())
            .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()))
            .stdin(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("starting {binary}: {e}"));
        Self { name: format!("{binary} {}", args.join(" ")), child }
    }

    /// The process id (for signals such as `SIGSTOP`).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends a signal with `kill`, e.g. `"-STOP"` (a hung process) or `"-CONT"`.
    pub fn signal(&self, sig: &str) {
        let status = Command::new("kill").args([sig, &self.pid().to_string()]).status();
        assert!(status.is_ok_and(|s| s.success()), "kill {sig} {}", self.name);
    }

    /// Kills the process (as a crash would) and reaps it.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// A coordinator (as router) and agents on `127.0.0.1:<port>` under one prefix.
pub struct Swarm {
    pub endpoint: String,
    pub prefix: Prefix,
    pub coordinator: Option<Proc>,
    pub agents: BTreeMap<u32, Proc>,
}

impl Swarm {
    /// Nothing started yet.
    pub fn new(tag: &str) -> Self {
        Self {
            endpoint: format!("tcp/127.0.0.1:{}", free_port()),
            prefix: unique_prefix(tag),
            coordinator: None,
            agents: BTreeMap::new(),
        }
    }

    pub fn start_coordinator(&mut self) {
        self.start_coordinator_with(&[]);
    }

    /// The coordinator with extra flags, e.g. `["--lockstep-window-steps", "7"]`.
    pub fn start_coordinator_with(&mut self, extra: &[&str]) {
        let mut args = wire::launch::coordinator_args(&self.prefix, &self.endpoint);
        args.extend(extra.iter().map(|a| (*a).to_owned()));
        self.coordinator = Some(Proc::spawn("coordinator", &args));
    }

    pub fn start_agent(&mut self, id: u32) {
        self.start_agent_with(id, &[]);
    }

    /// An agent with extra flags, e.g. `["--exit-after-step", "20005"]`.
    pub fn start_agent_with(&mut self, id: u32, extra: &[&str]) {
        let mut args = wire::launch::agent_args(wire::AgentId(id), &self.prefix, &self.endpoint);
        args.extend(extra.iter().map(|a| (*a).to_owned()));
        self.agents.insert(id, Proc::spawn("agent", &args));
    }

    /// Coordinator and agents `1..=n`.
    pub fn start(tag: &str, n: u32) -> Self {
        let mut swarm = Self::new(tag);
        swarm.start_coordinator();
        for id in 1..=n {
            swarm.start_agent(id);
        }
        swarm
    }
}

/// A recording client of one prefix.
pub struct Probe {
    pub session: zenoh::Session,
    pub prefix: Prefix,
    /// Every state received, with its arrival time.
    pub states: Arc<Mutex<Vec<(Instant, AgentState)>>>,
    /// Every event received, with its arrival time.
    pub events: Arc<Mutex<Vec<(Instant, Event)>>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Probe {
    pub async fn connect(swarm: &Swarm) -> Self {
        let config =
            wire::session::client_config(std::slice::from_ref(&swarm.endpoint)).expect("client config");
        Self::connect_with(config, &swarm.prefix).await
    }

    /// A probe of `prefix` opened with `config` (e.g. one role's credentials).
    pub async fn connect_with(config: zenoh::Config, prefix: &Prefix) -> Self {
        let session = within(Duration::from_secs(15), "probe connects", wire::session::open(config))
            .await
            .expect("probe session");
        let states: Arc<Mutex<Vec<(Instant, AgentState)>>> = Arc::default();
        let events: Arc<Mutex<Vec<(Instant, Event)>>> = Arc::default();
        let stats = Arc::new(DecodeStats::new());
        let (s, st) = (states.clone(), stats.clone());
        let states_sub = session
            .declare_subscriber(Pattern::States { prefix: prefix.clone() }.to_keyexpr().expect("key"))
            .callback(move |x| {
                if let Some(state) = st.decode::<AgentState>(x.key_expr().as_str(), &x.payload().to_bytes()) {
                    lock(&s).push((Instant::now(), state));
                }
            })
            .await
            .expect("subscribe states");
        let e = events.clone();
        let events_sub = session
            .declare_subscriber(Pattern::Events { prefix: prefix.clone() }.to_keyexpr().expect("key"))
            .callback(move |x| {
                if let Some(event) = stats.decode::<Event>(x.key_expr().as_str(), &x.payload().to_bytes()) {
                    lock(&e).push((Instant::now(), event));
                }
            })
            .await
            .expect("subscribe events");
        Self { session, prefix: prefix.clone(), states, events, _subscribers: vec![states_sub, events_sub] }
    }

    pub async fn request(&self, request: &MissionRequest) -> MissionReply {
        wire::session::request(&self.session, &self.prefix, request, Duration::from_secs(5))
            .await
            .expect("coordinator replies")
    }

    /// Waits until the coordinator's roster lists at least `n` agents.
    pub async fn wait_roster(&self, n: usize, timeout: Duration) {
        within(timeout, "agents join the roster", async {
            loop {
                // The coordinator may not be up yet: no reply is not an error here.
                let status = wire::session::request(
                    &self.session,
                    &self.prefix,
                    &MissionRequest::Status { mission: None },
                    Duration::from_millis(500),
                )
                .await;
                if let Ok(MissionReply::Status(r)) = status {
                    if r.agents.len() >= n {
                        return;
                    }
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
        .await;
    }

    /// Starts a mission and returns its number; panics when refused.
    pub async fn start(&self, spec: MissionSpec) -> u64 {
        match self.request(&MissionRequest::Start(spec)).await {
            MissionReply::Accepted { mission, .. } => mission,
            other => panic!("mission not accepted: {other:?}"),
        }
    }

    /// Waits for the first event (received after `since`) matching `pred`.
    pub async fn wait_event(
        &self,
        timeout: Duration,
        what: &str,
        pred: impl Fn(&Event) -> bool,
    ) -> (Instant, Event) {
        within(timeout, what, async {
            loop {
                if let Some(found) = lock(&self.events).iter().find(|(_, e)| pred(e)).cloned() {
                    return found;
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        })
        .await
    }

    /// Waits until mission time `t_s` has been reached by some published state.
    pub async fn until_mission_time(&self, mission: u64, t_s: f64) {
        within(Duration::from_secs_f64(t_s + 20.0), "mission time advances", async {
            while !self.states().iter().any(|(_, s)| s.mission == mission && s.time_s >= t_s) {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await;
    }

    /// Waits (at most 15 s) until each of `followers` has a full second of samples of `epoch`,
    /// flown as a follower, all under 10 cm of its spot; returns when.
    pub async fn until_in_formation(&self, followers: &[wire::AgentId], epoch: u64) -> Instant {
        within(Duration::from_secs(15), "followers back in formation", async {
            loop {
                let states = self.states();
                let ok = followers.iter().all(|id| {
                    let recent: Vec<f64> = states
                        .iter()
                        .filter(|(t, s)| {
                            s.agent == *id
                                && s.epoch == epoch
                                && s.role == wire::Role::Follower
                                && *t + Duration::from_secs(1) > Instant::now()
                        })
                        .filter_map(|(_, s)| s.formation_error_m)
                        .collect();
                    recent.len() >= 50 && recent.iter().all(|e| *e < 0.1)
                });
                if ok {
                    return Instant::now();
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
        })
        .await
    }

    /// Waits until each of `agents` has published its state of `step` in `mission`. After a
    /// lockstep mission's last exchange step ([`last_published_step`]) nothing more of it is
    /// expected: this is how a test knows every sample has arrived, without a sleep.
    pub async fn until_published(&self, mission: u64, agents: &[u32], step: u64) {
        within(Duration::from_secs(10), &format!("agents {agents:?} publish step {step}"), async {
            loop {
                let states = self.states();
                let has = |id: &u32| {
                    states.iter().any(|(_, s)| s.mission == mission && s.agent.get() == *id && s.step == step)
                };
                if agents.iter().all(has) {
                    return;
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        })
        .await;
    }

    /// Waits until `mission` enters lifecycle `state`; when the event arrived.
    pub async fn wait_lifecycle(&self, mission: u64, state: Lifecycle, timeout: Duration) -> Instant {
        let what = format!("mission {mission} {state:?}");
        self.wait_event(timeout, &what, |e| e.mission == mission && e.kind == EventKind::MissionState(state))
            .await
            .0
    }

    /// A copy of the states received so far.
    pub fn states(&self) -> Vec<(Instant, AgentState)> {
        lock(&self.states).clone()
    }
}

/// path1 with H-infinity and the scenario's own formation.
pub fn spec(followers: u32, clock: ClockMode, duration_s: f64, publish_every_steps: u32) -> MissionSpec {
    MissionSpec {
        scenario: "path1".into(),
        controller: "hinf".into(),
        gamma: None,
        formation: FormationSpec::Shape { name: "scenario".into(), spacing_m: 1.0 },
        followers,
        leader: None,
        clock,
        duration_s: Some(duration_s),
        circumstance: "nominal".into(),
        publish_every_steps,
        reference: None,
        weights: None,
        hinf_gains: None,
        ibs_gains: None,
        failsafe: None,
        observer_rad_s: None,
    }
}

/// The last step a [`spec`] mission of `duration_s` publishes when it publishes every `every`
/// steps: the newest multiple of `every` before the end, with the steps counted as the runner
/// counts them.
pub fn last_published_step(duration_s: f64, every: u32) -> u64 {
    let mut run = sim::RunSpec::new(
        sim::Scenario::named("path1").expect("path1"),
        sim::Circumstance::Nominal,
        sim::ControllerKind::Hinf,
        1,
    )
    .expect("path1 spec");
    run.duration_s = duration_s;
    let last = run.steps().checked_sub(1).expect("at least one step");
    last - last % u64::from(every)
}

/// Runs an async test body on a multi-threaded runtime.
pub fn block_on<F: Future>(f: F) -> F::Output {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime")
        .block_on(f)
}
