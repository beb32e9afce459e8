//! The secure router on loopback, with real processes: certificates from `deploy/gen-certs.sh`,
//! the router configuration `swarm acl` writes (TLS, client certificates, access control), a
//! coordinator that is that router and agents 1-3 each with its own certificate.
//!
//! - the operator commands; a watcher receives states, but its `Stop` gets no reply while the
//!   coordinator answers the operator at once, and the mission flies on;
//! - agent 2's credential cannot publish on agent 3's state, assignment, the clock or the
//!   e-stop (a subscriber of everything never sees them, while its own ack sent after them
//!   arrives), nor serve the command queryable (it never receives a query, while a queryable on
//!   its own history declared after it does);
//! - a watcher's forged assignment, tick and state reach nobody; agent 3 keeps its mission;
//! - a client without a certificate, or with one of another CA, cannot connect; a certificate
//!   of the CA whose name is no role (agent-4: the ACL lists agents 1-3) connects and may do
//!   nothing.
//!
//! A denied message is dropped by the router without an answer, so "denied" is told from
//! "slow" by a control: the same session, or the operator, gets through right after.

use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use integration_tests::deploy::{gen_certs, TempDir};
use integration_tests::secure::{
    in_process_router, open, role_config, secure_router, set, write_router_config,
};
use integration_tests::{bin, block_on, free_port, serial, spec, unique_prefix, within, Probe, Proc};
use wire::keys::Key;
use wire::session::SessionError;
use wire::{
    AgentId, AgentState, Assignment, ClockMode, ClockTick, Event, EventKind, Lifecycle, MissionReply,
    MissionRequest, Prefix, TickAck,
};
use zenoh::{Config, Session};

/// The secure deployment of one test.
struct Secure {
    certs: TempDir,
    endpoint: String,
    prefix: Prefix,
    _procs: Vec<Proc>,
    /// The router, when it is this process rather than the coordinator.
    _router: Option<Session>,
}

/// How the router of a test is run.
enum RouterIs {
    /// The coordinator started with `--listen` (the loopback and netns shape).
    Coordinator,
    /// This process, with the coordinator as one more client (zenohd's shape in `deploy/`).
    Separate,
}

impl Secure {
    async fn start(tag: &str, router_is: RouterIs) -> Self {
        let certs = TempDir::new(tag);
        gen_certs(&certs.0);
        let endpoint = format!("tls/127.0.0.1:{}", free_port());
        let prefix = unique_prefix(tag);
        let router = write_router_config(&certs.0, &prefix, &endpoint);
        let p = prefix.to_string();
        let (coordinator_flag, coordinator_config, router_session) = match router_is {
            RouterIs::Coordinator => ("--listen", router, None),
            RouterIs::Separate => {
                let session = open(Config::from_file(&router).expect("router config"), "the router").await;
                ("--connect", certs.0.join("coordinator.host.json5"), Some(session))
            }
        };
        let mut procs = vec![Proc::spawn_with_env(
            "coordinator",
            &["--prefix".into(), p.clone(), coordinator_flag.into(), endpoint.clone()],
            &[("ZENOH_CONFIG", coordinator_config.as_os_str())],
        )];
        for id in 1..=3 {
            let config = certs.0.join(format!("agent-{id}.host.json5"));
            let args = ["--id", &id.to_string(), "--prefix", &p, "--connect", &endpoint].map(str::to_owned);
            procs.push(Proc::spawn_with_env("agent", &args, &[("ZENOH_CONFIG", config.as_os_str())]));
        }
        Self { certs, endpoint, prefix, _procs: procs, _router: router_session }
    }

    /// The client configuration of `name`, connecting here.
    fn role(&self, name: &str) -> Config {
        role_config(&self.certs.0, name, &self.endpoint)
    }

    fn key(&self, key: fn(&Prefix, AgentId) -> Key, id: u32) -> String {
        key(&self.prefix, AgentId(id)).to_string()
    }
}

/// `config` making a single connection attempt, so a refusal is an error rather than a wait.
fn once(mut config: Config) -> Config {
    set(&mut config, "connect/timeout_ms", "0");
    set(&mut config, "connect/exit_on_failure", "true");
    config
}

/// (key, payload) of every sample received, in order.
type Samples = Arc<Mutex<Vec<(String, Vec<u8>)>>>;

/// Every sample under `swarm/{prefix}/**` an operator session receives.
struct Witness {
    samples: Samples,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Witness {
    async fn new(session: &Session, prefix: &Prefix) -> Self {
        let samples: Samples = Arc::default();
        let sink = samples.clone();
        let subscriber = session
            .declare_subscriber(format!("swarm/{prefix}/**"))
            .callback(move |s| {
                let mut all = sink.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
                all.push((s.key_expr().to_string(), s.payload().to_bytes().to_vec()));
            })
            .await
            .expect("the operator subscribes to everything");
        Self { samples, _subscriber: subscriber }
    }

    fn all(&self) -> Vec<(String, Vec<u8>)> {
        self.samples.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
    }

    fn saw(&self, key: &str, payload: &[u8]) -> bool {
        self.all().iter().any(|(k, p)| k == key && p == payload)
    }

    /// The first payload received on `key`.
    async fn first(&self, key: &str) -> Vec<u8> {
        within(Duration::from_secs(15), &format!("a sample on {key}"), async {
            loop {
                if let Some((_, p)) = self.all().into_iter().find(|(k, _)| k == key) {
                    return p;
                }
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        })
        .await
    }

    async fn wait_for(&self, key: &str, payload: &[u8]) {
        within(Duration::from_secs(10), &format!("the control sample on {key}"), async {
            while !self.saw(key, payload) {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        })
        .await;
    }
}

/// `Stop` from `session`, which must get no reply; how long the attempt took.
fn event(mission: u64, kind: EventKind) -> Vec<u8> {
    wire::encode(&Event { mission, epoch: 1, time_s: 1.0, kind })
}

async fn stop_unanswered(session: &Session, prefix: &Prefix, mission: u64, who: &str) -> Duration {
    let asked = Instant::now();
    let stop =
        wire::session::request(session, prefix, &MissionRequest::Stop { mission }, Duration::from_secs(3))
            .await;
    assert!(matches!(stop, Err(SessionError::NoReply { .. })), "{who}'s Stop must not be answered: {stop:?}");
    // Denied, not timed out: the router never declares the command queryable to a session
    // that may not query it, so its zenoh ends the query at once instead of waiting 3 s.
    let waited = asked.elapsed();
    assert!(waited < Duration::from_secs(1), "{who}'s Stop waited {waited:?}: a timeout, not a refusal");
    waited
}

/// The coordinator answers the operator at once, and `mission` is still running.
async fn still_running(operator: &Probe, mission: u64) {
    let asked = Instant::now();
    match operator.request(&MissionRequest::Status { mission: Some(mission) }).await {
        MissionReply::Status(report) => assert_eq!(report.lifecycle, Lifecycle::Running, "{report:?}"),
        other => panic!("status: {other:?}"),
    }
    eprintln!("  the operator's Status right after: answered in {:?}", asked.elapsed());
}

fn latest_time_s(operator: &Probe, mission: u64) -> f64 {
    operator.states().iter().filter(|(_, s)| s.mission == mission).map(|(_, s)| s.time_s).fold(0.0, f64::max)
}

#[test]
fn only_who_may_command_commands() {
    let _serial = serial();
    block_on(async {
        let s = Secure::start("acl", RouterIs::Coordinator).await;
        let operator = Probe::connect_with(s.role("operator"), &s.prefix).await;
        let witness = Witness::new(&operator.session, &s.prefix).await;
        operator.wait_roster(3, Duration::from_secs(30)).await;
        let mission = operator.start(spec(2, ClockMode::Realtime, 120.0, 10)).await;
        operator.wait_lifecycle(mission, Lifecycle::Running, Duration::from_secs(20)).await;
        let real_assignment = witness.first(&s.key(Key::assignment, 3)).await;

        // A watcher reads states, but its Stop is dropped and the mission flies on.
        let watcher = Probe::connect_with(s.role("watcher"), &s.prefix).await;
        within(Duration::from_secs(10), "the watcher receives states", async {
            while !watcher.states().iter().any(|(_, st)| st.mission == mission) {
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        })
        .await;
        let waited = stop_unanswered(&watcher.session, &s.prefix, mission, "the watcher").await;
        eprintln!("the watcher's Stop: no reply, gave up after {waited:?}");
        still_running(&operator, mission).await;

        // What agent 2's credential may not write, and a control it may, sent after them.
        let agent2 = open(s.role("agent-2"), "agent-2").await;
        let mut forged_assignment: Assignment = wire::decode(&real_assignment).expect("a real assignment");
        forged_assignment.mission = u64::MAX;
        let mut forged_state: AgentState = operator
            .states()
            .into_iter()
            .map(|(_, st)| st)
            .find(|st| st.agent == AgentId(3))
            .expect("a state of agent 3");
        forged_state.seq = u64::MAX;
        let tick = wire::encode(&ClockTick { mission, epoch: u64::MAX, step: u64::MAX });
        let forged = [
            (s.key(Key::state, 3), wire::encode(&forged_state)),
            (s.key(Key::assignment, 3), wire::encode(&forged_assignment)),
            (Key::clock(&s.prefix).to_string(), tick.clone()),
            (format!("swarm/{}/estop", s.prefix), b"forged e-stop".to_vec()),
            // Another agent's event and a coordinator's event (agents speak only for themselves).
            (s.key(Key::agent_event, 3), event(mission, EventKind::Hold(AgentId(3)))),
            (Key::event(&s.prefix).to_string(), event(mission, EventKind::MissionState(Lifecycle::Aborted))),
        ];
        for (key, payload) in &forged {
            agent2.put(key, payload.clone()).await.expect("a put is sent; the router drops it");
        }
        let control = wire::encode(&TickAck { mission: 1, agent: AgentId(2), step: u64::MAX });
        agent2.put(s.key(Key::ack, 2), control.clone()).await.expect("put");
        // Its own event key is its to write (mission 1: no mission of this test).
        let own_event = event(1, EventKind::Resumed(AgentId(2)));
        agent2.put(s.key(Key::agent_event, 2), own_event.clone()).await.expect("put");
        witness.wait_for(&s.key(Key::ack, 2), &control).await;
        witness.wait_for(&s.key(Key::agent_event, 2), &own_event).await;
        for (key, payload) in &forged {
            assert!(!witness.saw(key, payload), "agent 2's credential published on {key}");
        }

        // Agent 2's credential cannot serve the command queryable: the operator's commands
        // never reach it, while its own history queryable, declared after, is reached.
        let command_hits = Arc::new(AtomicUsize::new(0));
        let history_hits = Arc::new(AtomicUsize::new(0));
        let (c, h) = (command_hits.clone(), history_hits.clone());
        let _command = agent2
            .declare_queryable(Key::command(&s.prefix).to_string())
            .callback(move |_| {
                c.fetch_add(1, Ordering::Relaxed);
            })
            .await
            .expect("declared locally; the router drops the declaration");
        let _history = agent2
            .declare_queryable(s.key(Key::history, 2))
            .callback(move |_| {
                h.fetch_add(1, Ordering::Relaxed);
            })
            .await
            .expect("declare");
        within(Duration::from_secs(10), "the operator's history query reaches agent 2's queryable", async {
            while history_hits.load(Ordering::Relaxed) == 0 {
                let replies = operator
                    .session
                    .get(s.key(Key::history, 2))
                    .timeout(Duration::from_millis(300))
                    .await
                    .expect("get");
                while replies.recv_async().await.is_ok() {}
            }
        })
        .await;
        for _ in 0..3 {
            still_running(&operator, mission).await;
        }
        assert_eq!(
            command_hits.load(Ordering::Relaxed),
            0,
            "agent 2's credential served the command queryable"
        );
        drop(agent2);

        // The watcher's forged assignment, tick and state reach nobody. It has no control key
        // of its own: a second of flight (states keep arriving through the same router) shows
        // they were dropped, not delayed.
        let watcher_forged = [
            (s.key(Key::assignment, 3), wire::encode(&forged_assignment)),
            (Key::clock(&s.prefix).to_string(), tick),
            (s.key(Key::state, 1), wire::encode(&forged_state)),
        ];
        for (key, payload) in &watcher_forged {
            watcher.session.put(key, payload.clone()).await.expect("put");
        }
        let t = latest_time_s(&operator, mission);
        operator.until_mission_time(mission, t + 1.0).await;
        for (key, payload) in &watcher_forged {
            assert!(!witness.saw(key, payload), "the watcher published on {key}");
        }
        let agent3: Vec<AgentState> = operator
            .states()
            .into_iter()
            .map(|(_, st)| st)
            .filter(|st| st.agent == AgentId(3) && st.time_s > t)
            .collect();
        assert!(
            !agent3.is_empty() && agent3.iter().all(|st| st.mission == mission),
            "agent 3 kept its mission"
        );

        // A certificate of the CA that names no role: connects, may do nothing.
        let stranger = open(s.role("agent-4"), "agent-4 (no role)").await;
        let unheard = wire::encode(&TickAck { mission: 4, agent: AgentId(4), step: 4 });
        stranger.put(s.key(Key::ack, 4), unheard.clone()).await.expect("put");
        let waited = stop_unanswered(&stranger, &s.prefix, mission, "agent-4 (no role)").await;
        eprintln!("agent-4's Stop: no reply, gave up after {waited:?}");
        still_running(&operator, mission).await;
        assert!(!witness.saw(&s.key(Key::ack, 4), &unheard), "a session without a role published");

        // No certificate, or one of another CA: no connection at all.
        let mut anonymous = once(s.role("watcher"));
        set(&mut anonymous, "transport/link/tls/connect_certificate", "null");
        set(&mut anonymous, "transport/link/tls/connect_private_key", "null");
        assert!(wire::session::open(anonymous).await.is_err(), "a client without a certificate connected");
        let other = TempDir::new("acl-other-ca");
        gen_certs(&other.0);
        let foreign = once(role_config(&other.0, "operator", &s.endpoint));
        assert!(
            wire::session::open(foreign).await.is_err(),
            "an operator certificate of another CA connected"
        );

        // The operator's Stop is answered and stops the mission.
        match operator.request(&MissionRequest::Stop { mission }).await {
            MissionReply::Stopped { mission: m } => assert_eq!(m, mission),
            other => panic!("the operator's Stop: {other:?}"),
        }
        operator.wait_lifecycle(mission, Lifecycle::Aborted, Duration::from_secs(10)).await;
    });
}

/// The deployment's shape: the router is not the coordinator (zenohd in `deploy/`; here an
/// in-process router from the same `swarm acl` file), so the coordinator's own grants are
/// enforced too. A lockstep mission (assignments, clock, acks, events, presence) completes.
#[test]
fn a_mission_completes_when_every_process_is_a_filtered_client() {
    let _serial = serial();
    block_on(async {
        let s = Secure::start("acl-clients", RouterIs::Separate).await;
        let operator = Probe::connect_with(s.role("operator"), &s.prefix).await;
        operator.wait_roster(3, Duration::from_secs(30)).await;
        let mission = operator.start(spec(2, ClockMode::Lockstep, 2.0, 10)).await;
        operator.wait_lifecycle(mission, Lifecycle::Completed, Duration::from_secs(60)).await;
    });
}

/// `swarm acl --credential user`: the same rules for user names of `users.txt` (TLS without
/// client certificates). The watcher's query ends unanswered at once, the operator's is
/// answered, and a user not in the dictionary gets no link.
#[test]
fn user_names_can_name_the_roles_instead_of_certificates() {
    let _serial = serial();
    block_on(async {
        let certs = TempDir::new("acl-users");
        gen_certs(&certs.0);
        std::fs::write(certs.0.join("users.txt"), "coordinator:c-pass\noperator:o-pass\nwatcher:w-pass\n")
            .expect("users.txt");
        let prefix = unique_prefix("acl-users");
        let endpoint = format!("tls/127.0.0.1:{}", free_port());
        let out = certs.0.join("router.json5");
        let status = Command::new(bin("swarm"))
            .args(["acl", "--prefix", prefix.as_str(), "--agents", "1", "--listen", &endpoint])
            .args(["--credential", "user", "--tls-dir", certs.0.to_str().expect("utf-8")])
            .args(["--out", out.to_str().expect("utf-8")])
            .status()
            .expect("swarm acl runs");
        assert!(status.success());
        let _router = open(Config::from_file(&out).expect("router config"), "the router").await;
        let user = |name: &str, password: &str| {
            let mut config = role_config(&certs.0, "watcher", &endpoint);
            // TLS without a client certificate, user and password instead.
            set(&mut config, "transport/link/tls/enable_mtls", "false");
            set(
                &mut config,
                "transport/auth/usrpwd",
                &format!("{{ user: {name:?}, password: {password:?} }}"),
            );
            config
        };
        let coordinator = open(user("coordinator", "c-pass"), "coordinator").await;
        let key = Key::command(&prefix).to_string();
        let reply_key = key.clone();
        let _queryable = coordinator
            .declare_queryable(&key)
            .callback(move |q| {
                let _ = zenoh::Wait::wait(
                    q.reply(&reply_key, wire::encode(&MissionReply::Stopped { mission: 1 })),
                );
            })
            .await
            .expect("queryable");
        let operator = open(user("operator", "o-pass"), "operator").await;
        let stop = MissionRequest::Stop { mission: 1 };
        let answered = within(Duration::from_secs(10), "the operator is answered", async {
            loop {
                let reply =
                    wire::session::request(&operator, &prefix, &stop, Duration::from_millis(500)).await;
                if let Ok(reply) = reply {
                    return reply;
                }
            }
        })
        .await;
        assert_eq!(answered, MissionReply::Stopped { mission: 1 });
        let watcher = open(user("watcher", "w-pass"), "watcher").await;
        stop_unanswered(&watcher, &prefix, 1, "the watcher (user name)").await;
        assert!(
            wire::session::open(once(user("operator", "wrong"))).await.is_err(),
            "a wrong password connected"
        );
    });
}

/// The cost of access control on one command round trip: the same TLS + mTLS router with and
/// without its `access_control` section, a queryable with the coordinator's certificate and a
/// querier with the operator's, in this process. Printed, not asserted (SECURITY.md, Cost).
#[test]
fn access_control_overhead_on_a_round_trip() {
    let _serial = serial();
    block_on(async {
        let certs = TempDir::new("acl-overhead");
        gen_certs(&certs.0);
        let prefix = unique_prefix("overhead");
        for enabled in [false, true] {
            let (_router, endpoint) = in_process_router(&certs.0, &prefix, enabled).await;
            let client = |name: &str| role_config(&certs.0, name, &endpoint);
            let coordinator = open(client("coordinator"), "coordinator").await;
            let operator = open(client("operator"), "operator").await;
            let key = Key::command(&prefix).to_string();
            let reply_key = key.clone();
            let _queryable = coordinator
                .declare_queryable(&key)
                .callback(move |q| {
                    let _ = zenoh::Wait::wait(q.reply(&reply_key, vec![2u8, 3, 0]));
                })
                .await
                .expect("queryable");
            let mut rtts = Vec::new();
            let deadline = Instant::now() + Duration::from_secs(20);
            while rtts.len() < 400 && Instant::now() < deadline {
                let sent = Instant::now();
                let replies = operator.get(&key).timeout(Duration::from_millis(500)).await.expect("get");
                if replies.recv_async().await.is_ok() {
                    rtts.push(sent.elapsed());
                }
            }
            assert!(rtts.len() >= 100, "only {} round trips answered (acl {enabled})", rtts.len());
            let warm = &mut rtts[20..];
            warm.sort();
            let q = |f: f64| warm[((warm.len() - 1) as f64 * f) as usize];
            eprintln!(
                "command round trip, mTLS router, access control {}: median {:?}, p90 {:?} ({} samples)",
                if enabled { "on " } else { "off" },
                q(0.5),
                q(0.9),
                warm.len()
            );
        }
    });
}

/// Who answered a query on `key` from `session` (the replies' payloads, as text).
async fn answered_by(session: &Session, key: &str) -> Vec<String> {
    let replies = session.get(key).timeout(Duration::from_millis(700)).await.expect("get");
    let mut by = Vec::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            by.push(String::from_utf8_lossy(&sample.payload().to_bytes()).into_owned());
        }
    }
    by
}

/// Campaign farming under the secure router: worker-1's queryable and token reach the operator;
/// worker-1 cannot serve or announce worker 2's keys, an agent's credential cannot serve as a
/// worker, and a watcher cannot farm.
#[test]
fn a_campaign_worker_serves_only_its_own_keys_and_only_operators_farm() {
    let _serial = serial();
    block_on(async {
        let (certs, prefix, _router, endpoint) = secure_router("acl-worker").await;
        let client = |name: &str| role_config(&certs.0, name, &endpoint);
        let (worker1, agent2) =
            (open(client("worker-1"), "worker-1").await, open(client("agent-2"), "agent-2").await);
        let (operator, watcher) =
            (open(client("operator"), "operator").await, open(client("watcher"), "watcher").await);
        let key = |w: u32| wire::campaign::CampaignKey::Worker { prefix: prefix.clone(), worker: AgentId(w) };
        let token =
            |w: u32| wire::campaign::CampaignKey::Presence { prefix: prefix.clone(), worker: AgentId(w) };
        let mut queryables = Vec::new();
        for (session, w, name) in
            [(&worker1, 1, "worker-1"), (&worker1, 2, "worker-1 as 2"), (&agent2, 2, "agent-2 as 2")]
        {
            let reply_key = key(w).to_string();
            let queryable = session
                .declare_queryable(key(w).to_string())
                .callback(move |q| {
                    let _ = zenoh::Wait::wait(q.reply(&reply_key, name.as_bytes().to_vec()));
                })
                .await
                .expect("queryable");
            queryables.push(queryable);
        }
        let _own = worker1.liveliness().declare_token(token(1).to_string()).await.expect("token");
        let _forged = worker1.liveliness().declare_token(token(2).to_string()).await.expect("token");
        // The operator's queries reach worker-1's own queryable; declarations take a moment.
        let deadline = Instant::now() + Duration::from_secs(10);
        while answered_by(&operator, &key(1).to_string()).await.is_empty() {
            assert!(Instant::now() < deadline, "worker-1 never answered the operator");
        }
        assert_eq!(answered_by(&operator, &key(1).to_string()).await, ["worker-1"]);
        assert!(
            answered_by(&operator, &key(2).to_string()).await.is_empty(),
            "someone served worker 2's key"
        );
        assert!(answered_by(&watcher, &key(1).to_string()).await.is_empty(), "a watcher farmed");
        let pattern = wire::campaign::CampaignKey::presence_pattern(&prefix);
        let live = operator
            .liveliness()
            .get(&pattern)
            .timeout(Duration::from_millis(700))
            .await
            .expect("liveliness");
        let mut seen = Vec::new();
        while let Ok(reply) = live.recv_async().await {
            if let Ok(sample) = reply.result() {
                seen.push(sample.key_expr().to_string());
            }
        }
        assert_eq!(seen, [token(1).to_string()], "only worker-1's own token is visible");
        drop(queryables);
    });
}

#[test]
fn the_committed_secure_router_is_what_swarm_acl_writes() {
    let dir = TempDir::new("acl-golden");
    let out = dir.0.join("zenohd-secure.json5");
    let status = Command::new(bin("swarm"))
        .args([
            "acl",
            "--prefix",
            "fleet",
            "--agents",
            "1-4",
            "--workers",
            "1-2",
            "--out",
            out.to_str().expect("utf-8"),
        ])
        .status()
        .expect("swarm acl runs");
    assert!(status.success());
    let committed = integration_tests::deploy::deploy_dir().join("zenohd-secure.json5");
    assert_eq!(
        std::fs::read_to_string(&committed).expect("deploy/zenohd-secure.json5"),
        std::fs::read_to_string(&out).expect("generated"),
        "deploy/zenohd-secure.json5 is stale: swarm acl --prefix fleet --agents 1-4 --workers 1-2 --out deploy/zenohd-secure.json5"
    );
}
