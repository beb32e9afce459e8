//! Zenoh sessions of the system: the configurations every process uses, and the one command
//! round trip (`MissionRequest` -> `MissionReply`) that clients share.
//!
//! Every configuration turns multicast scouting and gossip off: processes find each other only
//! through the endpoints they are given, so concurrent deployments (tests, fleets) on one host
//! never discover each other by accident.
//!
//! A process may start from a zenoh configuration file named by `ZENOH_CONFIG` ([`CONFIG_ENV`],
//! zenoh's own convention): the deployment uses it for TLS and user/password authentication
//! (`deploy/zenoh-client-tls.json5`). Mode, endpoints and scouting are still set on top of it.
//!
//! Link lease: every configuration announces a lease of [`LINK_LEASE_MS`] (1 s) with
//! [`LINK_KEEP_ALIVE`] (4) keep-alives in it, so a silent peer (a hung process, a pulled cable)
//! is dropped about a second after its last message instead of after zenoh's default 10 s; its
//! liveliness tokens go with it, which is how the coordinator notices a lost agent. Configured
//! here, in one place; a deployment changes it by setting `transport/link/tx/lease` and
//! `keep_alive` in its [`CONFIG_ENV`] file (a file value other than zenoh's default wins).

use std::ffi::OsStr;
use std::str::FromStr;
use std::time::Duration;

use zenoh::config::EndPoint;
use zenoh::{Config, Session};

use crate::client_to_coordinator::{MissionReply, MissionRequest};
use crate::ids::Prefix;
use crate::keys::{Key, KeyError};
use crate::stats::DecodeStats;

/// Why a configuration or a command round trip failed.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error("bad zenoh endpoint {endpoint:?}: {reason}")]
    Endpoint { endpoint: String, reason: String },
    #[error("zenoh config {key}: {reason}")]
    Config { key: String, reason: String },
    #[error(transparent)]
    Key(#[from] KeyError),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("no reply from a coordinator on {key} within {timeout_ms} ms")]
    NoReply { key: String, timeout_ms: u128 },
    #[error("the coordinator answered with an error: {0}")]
    ReplyError(String),
    #[error("the coordinator's reply did not decode")]
    BadReply,
}

fn set(config: &mut Config, key: &str, json5: &str) -> Result<(), SessionError> {
    config
        .insert_json5(key, json5)
        .map_err(|e| SessionError::Config { key: key.to_owned(), reason: e.to_string() })
}

/// A JSON array of validated endpoints (endpoints are ASCII without quotes, so `{:?}` is valid
/// JSON string quoting for them).
fn endpoint_list(endpoints: &[String]) -> Result<String, SessionError> {
    let mut parts = Vec::with_capacity(endpoints.len());
    for endpoint in endpoints {
        let parsed = EndPoint::from_str(endpoint)
            .map_err(|e| SessionError::Endpoint { endpoint: endpoint.clone(), reason: e.to_string() })?;
        parts.push(format!("{:?}", parsed.to_string()));
    }
    Ok(format!("[{}]", parts.join(",")))
}

/// The environment variable naming a zenoh configuration file (JSON5) to start from.
pub const CONFIG_ENV: &str = Config::DEFAULT_CONFIG_PATH_ENV;

/// The configuration in the file named by [`CONFIG_ENV`], or zenoh's defaults when it is unset.
pub fn file_config() -> Result<Config, SessionError> {
    file_config_from(std::env::var_os(CONFIG_ENV).as_deref())
}

fn file_config_from(path: Option<&OsStr>) -> Result<Config, SessionError> {
    match path.filter(|p| !p.is_empty()) {
        None => Ok(Config::default()),
        Some(path) => Config::from_file(path).map_err(|e| SessionError::Config {
            key: format!("{CONFIG_ENV}={}", path.to_string_lossy()),
            reason: e.to_string(),
        }),
    }
}

fn base(mode: &str) -> Result<Config, SessionError> {
    base_from(file_config()?, mode)
}

/// The link lease every configuration announces (ms); see the module documentation.
pub const LINK_LEASE_MS: u64 = 1000;
/// Keep-alive messages per [`LINK_LEASE_MS`]: one every 250 ms on an otherwise idle link.
pub const LINK_KEEP_ALIVE: u32 = 4;

const LEASE_KEY: &str = "transport/link/tx/lease";
const KEEP_ALIVE_KEY: &str = "transport/link/tx/keep_alive";

fn base_from(mut config: Config, mode: &str) -> Result<Config, SessionError> {
    set(&mut config, "mode", &format!("{mode:?}"))?;
    set(&mut config, "scouting/multicast/enabled", "false")?;
    set(&mut config, "scouting/gossip/enabled", "false")?;
    // Only where the file kept zenoh's defaults: a deployment's own lease wins.
    let zenoh_default = Config::default();
    for (key, value) in
        [(LEASE_KEY, LINK_LEASE_MS.to_string()), (KEEP_ALIVE_KEY, LINK_KEEP_ALIVE.to_string())]
    {
        if config.get_json(key).ok() == zenoh_default.get_json(key).ok() {
            set(&mut config, key, &value)?;
        }
    }
    Ok(config)
}

/// A client that connects to `connect` (usually one router, e.g. the coordinator started with
/// `--listen`). It retries forever (100 ms growing to 1 s), so a process started before its
/// router joins as soon as the router comes up; `zenoh::open` returns once connected.
pub fn client_config(connect: &[String]) -> Result<Config, SessionError> {
    client_config_from(file_config()?, connect)
}

/// [`client_config`] on top of `file` instead of [`CONFIG_ENV`]'s file: a process holding
/// several credentials (a test, a gateway) opens one session per role.
pub fn client_config_from(file: Config, connect: &[String]) -> Result<Config, SessionError> {
    let mut config = base_from(file, "client")?;
    set(&mut config, "connect/endpoints", &endpoint_list(connect)?)?;
    set(&mut config, "connect/timeout_ms", "-1")?;
    set(&mut config, "connect/exit_on_failure", "false")?;
    set(
        &mut config,
        "connect/retry",
        "{period_init_ms: 100, period_max_ms: 1000, period_increase_factor: 2}",
    )?;
    Ok(config)
}

/// A router listening on `listen` (and connecting to `connect`, usually nothing): what the
/// coordinator runs with `--listen`, so a local deployment needs no separate zenoh router.
///
/// Without an `access_control` section in [`CONFIG_ENV`]'s file the router is open (any
/// client may command): fine on loopback, and said so in the log.
pub fn router_config(listen: &[String], connect: &[String]) -> Result<Config, SessionError> {
    let mut config = base("router")?;
    set(&mut config, "listen/endpoints", &endpoint_list(listen)?)?;
    set(&mut config, "connect/endpoints", &endpoint_list(connect)?)?;
    if !access_control_enabled(&config) {
        tracing::warn!(
            ?listen,
            "open router: no access control, any client that reaches it may command the swarm \
             (deploy/README: `swarm acl` for the secure variant)"
        );
    }
    Ok(config)
}

/// What a secure router ([`secure_router_json`]) is made of.
#[derive(Debug, Clone)]
pub struct SecureRouter {
    /// TLS endpoints to listen on, e.g. `tls/0.0.0.0:7447`.
    pub listen: Vec<String>,
    /// Directory of the files of `deploy/gen-certs.sh` as the router sees it: `ca.pem`,
    /// `router.pem`, `router-key.pem` and, for user names, `users.txt`.
    pub tls_dir: String,
    /// The one prefix whose keys the principals may use.
    pub prefix: Prefix,
    /// Everyone admitted; any other session may do nothing.
    pub principals: Vec<crate::acl::Principal>,
    /// How principals are recognised: certificate common names (mTLS: a client without a
    /// certificate of the CA cannot even connect) or user names of `users.txt`.
    pub credential: crate::acl::Credential,
}

/// The whole zenoh configuration (JSON, which is JSON5) of a router that admits only TLS
/// links and enforces [`crate::acl`] for `router.principals`: what `swarm acl` writes for
/// `zenohd` or for a coordinator started with `--listen`. Checked by parsing it back.
pub fn secure_router_json(router: &SecureRouter) -> Result<String, SessionError> {
    use crate::acl::Credential;
    let file = |name: &str| format!("{}/{name}", router.tls_dir.trim_end_matches('/'));
    let listen: Vec<String> = serde_json::from_str(&endpoint_list(&router.listen)?)
        .map_err(|e| SessionError::Config { key: "listen/endpoints".into(), reason: e.to_string() })?;
    let mut transport = serde_json::json!({ "link": {
        "tx": { "lease": LINK_LEASE_MS, "keep_alive": LINK_KEEP_ALIVE },
        "tls": {
            "root_ca_certificate": file("ca.pem"),
            "listen_certificate": file("router.pem"),
            "listen_private_key": file("router-key.pem"),
            "enable_mtls": router.credential == Credential::CertCommonName,
        },
    } });
    if router.credential == Credential::Username {
        transport["auth"] = serde_json::json!({ "usrpwd": { "dictionary_file": file("users.txt") } });
    }
    let config = serde_json::json!({
        "mode": "router",
        "listen": { "endpoints": listen },
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "plugins_loading": { "enabled": false },
        "transport": transport,
        "access_control": crate::acl::access_control(&router.prefix, &router.principals, router.credential),
    });
    let mut text = String::new();
    readable_json(&config, 0, &mut text);
    Config::from_json5(&text)
        .map_err(|e| SessionError::Config { key: "(router)".into(), reason: e.to_string() })?;
    Ok(text)
}

/// `value` as JSON, one line per flat object or list (a rule, a subject), nested ones indented:
/// a generated router file a person can review rule by rule.
fn readable_json(value: &serde_json::Value, indent: usize, out: &mut String) {
    use serde_json::Value;
    let flat = |v: &Value| match v {
        Value::Array(items) => items.iter().all(|i| !i.is_array() && !i.is_object()),
        Value::Object(_) => false,
        _ => true,
    };
    let pad = "  ".repeat(indent + 1);
    match value {
        Value::Object(map) if map.values().all(flat) => out.push_str(&value.to_string()),
        Value::Object(map) => {
            out.push_str("{\n");
            for (i, (key, item)) in map.iter().enumerate() {
                out.push_str(&format!("{pad}{}: ", Value::String(key.clone())));
                readable_json(item, indent + 1, out);
                out.push_str(if i + 1 < map.len() { ",\n" } else { "\n" });
            }
            out.push_str(&format!("{}}}", "  ".repeat(indent)));
        }
        Value::Array(items) if !flat(value) => {
            out.push_str("[\n");
            for (i, item) in items.iter().enumerate() {
                out.push_str(&pad);
                readable_json(item, indent + 1, out);
                out.push_str(if i + 1 < items.len() { ",\n" } else { "\n" });
            }
            out.push_str(&format!("{}]", "  ".repeat(indent)));
        }
        other => out.push_str(&other.to_string()),
    }
}

/// Whether `config` enforces access control; a router without it lets every client that
/// reaches it command the swarm.
#[must_use]
pub fn access_control_enabled(config: &Config) -> bool {
    config.get_json("access_control/enabled").is_ok_and(|v| v == "true")
}

/// Opens a session with `config`.
pub async fn open(config: Config) -> Result<Session, SessionError> {
    zenoh::open(config).await.map_err(|e| SessionError::Zenoh(e.to_string()))
}

/// Sends `request` to the coordinator of `prefix` and waits up to `timeout` for its reply.
pub async fn request(
    session: &Session,
    prefix: &Prefix,
    request: &MissionRequest,
    timeout: Duration,
) -> Result<MissionReply, SessionError> {
    let key = Key::command(prefix);
    let replies = session
        .get(key.to_keyexpr()?)
        .payload(crate::encode(request))
        .timeout(timeout)
        .await
        .map_err(|e| SessionError::Zenoh(e.to_string()))?;
    let Ok(reply) = replies.recv_async().await else {
        return Err(SessionError::NoReply { key: key.to_string(), timeout_ms: timeout.as_millis() });
    };
    match reply.result() {
        Ok(sample) => DecodeStats::new()
            .decode::<MissionReply>(&key.to_string(), &sample.payload().to_bytes())
            .ok_or(SessionError::BadReply),
        Err(error) => {
            let text = String::from_utf8_lossy(&error.payload().to_bytes()).into_owned();
            // zenoh answers a query whose timeout ran out with the error "Timeout": no reply.
            if text == "Timeout" {
                return Err(SessionError::NoReply { key: key.to_string(), timeout_ms: timeout.as_millis() });
            }
            Err(SessionError::ReplyError(text))
        }
    }
}

/// How [`request_until_answered`] retries a command whose reply does not come: each attempt
/// waits up to `attempt`, and attempts go on until one is answered or `total` has passed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Retry {
    pub attempt: Duration,
    pub total: Duration,
}

impl Retry {
    /// Attempts of 1 s (a query over a lossy TCP link may wait for a retransmission of a few
    /// hundred ms) for up to `total`.
    #[must_use]
    pub fn within(total: Duration) -> Self {
        Self { attempt: total.min(Duration::from_secs(1)), total }
    }
}

/// A failed attempt is retried when nothing answered (no reply, or zenoh could not send);
/// an answer, even a refusal or an undecodable one, ends the round trip.
fn retryable(e: &SessionError) -> bool {
    matches!(e, SessionError::NoReply { .. } | SessionError::Zenoh(_))
}

/// [`request`], retried as `retry` says until the coordinator answers: what every client
/// (`swarm mission`, the web service) sends commands with, so a query or a reply lost on a
/// bad link costs an attempt, not the command. A retry of a command that did arrive gets the
/// first answer again: the coordinator answers a repeated start, stop or reform idempotently
/// (`coordinator::core`). Returns the last error when no attempt was answered.
pub async fn request_until_answered(
    session: &Session,
    prefix: &Prefix,
    req: &MissionRequest,
    retry: Retry,
) -> Result<MissionReply, SessionError> {
    let deadline = tokio::time::Instant::now() + retry.total;
    loop {
        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
        let started = tokio::time::Instant::now();
        match request(session, prefix, req, retry.attempt.min(left).max(Duration::from_millis(1))).await {
            Err(e) if retryable(&e) && tokio::time::Instant::now() < deadline => {
                tracing::debug!(error = %e, "command not answered; retrying");
                // An attempt that failed at once (no route yet) must not spin.
                tokio::time::sleep_until((started + Duration::from_millis(100)).min(deadline)).await;
            }
            Err(SessionError::NoReply { key, .. }) => {
                return Err(SessionError::NoReply { key, timeout_ms: retry.total.as_millis() })
            }
            other => return other,
        }
    }
}

/// Publishes an e-stop on `swarm/{prefix}/estop`, straight to the agents (no coordinator in the
/// path): reliable, at the highest priority and without batching, blocking rather than dropped
/// under congestion. The id list is bounded by [`EStop::MAX_AGENTS`](crate::EStop::MAX_AGENTS).
pub async fn estop(session: &Session, prefix: &Prefix, estop: &crate::EStop) -> Result<(), SessionError> {
    if estop.agents.as_ref().is_some_and(|ids| ids.len() > crate::EStop::MAX_AGENTS) {
        return Err(SessionError::Zenoh(format!(
            "an e-stop lists at most {} agents",
            crate::EStop::MAX_AGENTS
        )));
    }
    session
        .put(Key::estop(prefix).to_keyexpr()?, crate::encode(estop))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .priority(zenoh::qos::Priority::RealTime)
        .express(true)
        .await
        .map_err(|e| SessionError::Zenoh(e.to_string()))
}

/// [`estop`], re-published every 250 ms until each agent it is for has acknowledged it by a
/// state that shows it no longer flies a mission (`Landing`, `Landed`, `Done` or `Idle`), or
/// `total` has passed: an e-stop has no reply, so its agents' states are its acknowledgement.
/// It is published once before anything else, so a slow presence query never delays it.
/// An e-stop for the whole prefix is for every agent present (its liveliness token) when it is
/// first sent and for every agent whose state shows it flying meanwhile: an empty or late
/// presence answer must not read as "all stopped". Returns the agents that did not acknowledge
/// (none: all did). Agents latch an e-stop, so a repeated one changes nothing for an agent that
/// already has it.
pub async fn estop_until_acknowledged(
    session: &Session,
    prefix: &Prefix,
    stop: &crate::EStop,
    total: Duration,
) -> Result<Vec<crate::AgentId>, SessionError> {
    use crate::keys::Pattern;
    let z = |e: zenoh::Error| SessionError::Zenoh(e.to_string());
    let deadline = tokio::time::Instant::now() + total;
    estop(session, prefix, stop).await?;
    // The latest states only: agents keep publishing, so a dropped old sample is replaced.
    let states = session
        .declare_subscriber(Pattern::States { prefix: prefix.clone() }.to_keyexpr()?)
        .with(zenoh::handlers::RingChannel::new(4096))
        .await
        .map_err(z)?;
    let everyone = stop.agents.is_none();
    let mut pending: std::collections::BTreeSet<crate::AgentId> = match &stop.agents {
        Some(ids) => ids.iter().copied().collect(),
        None => {
            let replies = session
                .liveliness()
                .get(Pattern::AgentPresence { prefix: prefix.clone() }.to_keyexpr()?)
                .timeout(total.min(Duration::from_secs(2)))
                .await
                .map_err(z)?;
            let mut ids = std::collections::BTreeSet::new();
            while let Ok(reply) = replies.recv_async().await {
                let key = reply.result().ok().and_then(|s| s.key_expr().as_str().parse::<Key>().ok());
                ids.extend(key.and_then(|k| k.agent()));
            }
            ids
        }
    };
    let stats = DecodeStats::new();
    loop {
        let round = (tokio::time::Instant::now() + Duration::from_millis(250)).min(deadline);
        while let Ok(Ok(sample)) = tokio::time::timeout_at(round, states.recv_async()).await {
            let Some(state) =
                stats.decode::<crate::AgentState>(sample.key_expr().as_str(), &sample.payload().to_bytes())
            else {
                continue;
            };
            acknowledge(&mut pending, everyone, state.agent, state.mode);
            if pending.is_empty() && !everyone {
                break;
            }
        }
        if pending.is_empty() || tokio::time::Instant::now() >= deadline {
            break;
        }
        estop(session, prefix, stop).await?;
    }
    Ok(pending.into_iter().collect())
}

/// One state seen while an e-stop waits for acknowledgements: a mode that no longer flies
/// acknowledges; under an e-stop for `everyone`, a flying agent is one more to wait for.
fn acknowledge(
    pending: &mut std::collections::BTreeSet<crate::AgentId>,
    everyone: bool,
    agent: crate::AgentId,
    mode: crate::Mode,
) {
    use crate::Mode;
    if !matches!(mode, Mode::Waiting | Mode::Flying | Mode::Hold) {
        pending.remove(&agent);
    } else if everyone {
        pending.insert(agent);
    }
}

/// A loopback TCP port that was free a moment ago (bound to port 0, then released): for a
/// router or a service a test, a bench or `swarm demo` starts on `127.0.0.1`. Another process
/// may take it before it is bound again; callers that must not race bind port 0 themselves.
pub fn free_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

/// Resolves on ctrl-c or SIGTERM (what docker and process supervisors send): the shutdown
/// future every binary of the system passes to its `run`.
pub async fn terminated() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(error) => {
                tracing::warn!(%error, "no SIGTERM handler; ctrl-c only");
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_config_turns_scouting_off() {
        let client = client_config(&["tcp/127.0.0.1:7447".into()]).expect("client");
        let router = router_config(&["tcp/127.0.0.1:0".into()], &[]).expect("router");
        for config in [client, router] {
            assert_eq!(config.get_json("scouting/multicast/enabled").expect("key"), "false");
            assert_eq!(config.get_json("scouting/gossip/enabled").expect("key"), "false");
        }
    }

    #[test]
    fn every_config_announces_a_one_second_lease_with_four_keep_alives() {
        let client = client_config(&["tcp/127.0.0.1:7447".into()]).expect("client");
        let router = router_config(&["tcp/127.0.0.1:0".into()], &[]).expect("router");
        for config in [client, router] {
            assert_eq!(config.get_json(LEASE_KEY).expect("key"), "1000");
            assert_eq!(config.get_json(KEEP_ALIVE_KEY).expect("key"), "4");
        }
        assert_ne!(Config::default().get_json(LEASE_KEY).expect("key"), "1000", "not zenoh's default");
    }

    #[test]
    fn a_config_file_may_set_its_own_lease() {
        let file = Config::from_json5("{ transport: { link: { tx: { lease: 3000 } } } }").expect("parses");
        let config = client_config_from(file, &["tcp/127.0.0.1:7447".into()]).expect("client");
        assert_eq!(config.get_json(LEASE_KEY).expect("key"), "3000");
        assert_eq!(config.get_json(KEEP_ALIVE_KEY).expect("key"), "4", "the keep-alive still ours");
    }

    #[test]
    fn a_config_file_is_the_base_and_scouting_stays_off() {
        let path = std::env::temp_dir().join(format!("wire-session-{}.json5", std::process::id()));
        std::fs::write(
            &path,
            concat!(
                r#"{ scouting: { multicast: { enabled: true } }, "#,
                r#"transport: { auth: { usrpwd: { user: "u", password: "p" } } } }"#
            ),
        )
        .expect("write");
        let file = file_config_from(Some(path.as_os_str()));
        let _ = std::fs::remove_file(&path);
        let config = base_from(file.expect("parses"), "client").expect("base");
        assert_eq!(config.get_json("transport/auth/usrpwd/user").expect("key"), "\"u\"");
        assert_eq!(config.get_json("scouting/multicast/enabled").expect("key"), "false");
        let missing =
            file_config_from(Some(OsStr::new("/nonexistent/zenoh.json5"))).expect_err("missing file");
        assert!(missing.to_string().contains("ZENOH_CONFIG=/nonexistent/zenoh.json5"), "{missing}");
    }

    #[test]
    fn a_secure_router_needs_client_certificates_or_users_and_enforces_access_control() {
        use crate::acl::{Credential, Principal};
        for (credential, mtls) in [(Credential::CertCommonName, "true"), (Credential::Username, "false")] {
            let router = SecureRouter {
                listen: vec!["tls/0.0.0.0:7447".into()],
                tls_dir: "/etc/zenoh/certs/".into(),
                prefix: Prefix::new("fleet").expect("prefix"),
                principals: vec![Principal::Operator, Principal::Agent(crate::AgentId(1))],
                credential,
            };
            let config = Config::from_json5(&secure_router_json(&router).expect("valid")).expect("parses");
            assert!(access_control_enabled(&config));
            assert_eq!(config.get_json("transport/link/tls/enable_mtls").expect("key"), mtls);
            assert_eq!(
                config.get_json("transport/link/tls/listen_certificate").expect("key"),
                "\"/etc/zenoh/certs/router.pem\""
            );
            assert_eq!(config.get_json("scouting/multicast/enabled").expect("key"), "false");
            assert_eq!(config.get_json(LEASE_KEY).expect("key"), "1000", "zenohd announces ours too");
        }
        let open = router_config(&["tcp/127.0.0.1:0".into()], &[]).expect("router");
        assert!(!access_control_enabled(&open), "the plain router is open");
    }

    /// A coordinator that loses the first two queries (as a bad link would) still gets the
    /// command: the client's third attempt is answered.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_command_is_retried_until_it_is_answered() {
        use std::sync::atomic::{AtomicU32, Ordering};
        use std::sync::Arc;
        let endpoint = format!("tcp/127.0.0.1:{}", free_port().expect("port"));
        let router = open(router_config(std::slice::from_ref(&endpoint), &[]).expect("router"))
            .await
            .expect("router session");
        let prefix = Prefix::new(format!("retry-{}", std::process::id())).expect("prefix");
        let seen = Arc::new(AtomicU32::new(0));
        let counter = seen.clone();
        let _queryable = router
            .declare_queryable(Key::command(&prefix).to_keyexpr().expect("key"))
            .callback(move |query| {
                if counter.fetch_add(1, Ordering::SeqCst) >= 2 {
                    let reply = crate::encode(&MissionReply::Stopped { mission: 7 });
                    let _ = zenoh::Wait::wait(query.reply(query.key_expr().clone(), reply));
                }
            })
            .await
            .expect("queryable");
        let client = open(client_config(&[endpoint]).expect("client")).await.expect("client session");
        let retry = Retry { attempt: Duration::from_millis(300), total: Duration::from_secs(10) };
        let stop = MissionRequest::Stop { mission: 7 };
        let reply = request_until_answered(&client, &prefix, &stop, retry).await.expect("answered");
        assert_eq!(reply, MissionReply::Stopped { mission: 7 });
        assert_eq!(seen.load(Ordering::SeqCst), 3, "two lost attempts, the third answered");
        // Nobody on another prefix: the last error after the whole budget, not after one try.
        let nobody = Prefix::new("retry-nobody").expect("prefix");
        let short = Retry { attempt: Duration::from_millis(100), total: Duration::from_millis(450) };
        let started = std::time::Instant::now();
        let err = request_until_answered(&client, &nobody, &stop, short).await.expect_err("no one answers");
        assert!(matches!(err, SessionError::NoReply { timeout_ms: 450, .. }), "{err}");
        assert!(started.elapsed() >= Duration::from_millis(400), "{:?}", started.elapsed());
    }

    #[test]
    fn a_state_acknowledges_an_estop_only_once_it_no_longer_flies() {
        use crate::{AgentId, Mode};
        let mut pending = std::collections::BTreeSet::from([AgentId(1)]);
        acknowledge(&mut pending, false, AgentId(1), Mode::Hold);
        acknowledge(&mut pending, false, AgentId(2), Mode::Flying);
        assert_eq!(pending, [AgentId(1)].into(), "a listed e-stop waits only for its agents");
        acknowledge(&mut pending, true, AgentId(3), Mode::Waiting);
        assert_eq!(pending, [AgentId(1), AgentId(3)].into(), "one for everyone waits for any flying agent");
        for mode in [Mode::Landing, Mode::Landed, Mode::Done, Mode::Idle] {
            let mut one = std::collections::BTreeSet::from([AgentId(1)]);
            acknowledge(&mut one, true, AgentId(1), mode);
            assert!(one.is_empty(), "{mode:?} no longer flies");
        }
    }

    /// CI once saw "acknowledged by all" while every agent flew on: an e-stop for the whole
    /// prefix found no presence token and returned before publishing anything. An agent with no
    /// token (or a presence answer that comes back empty) must still get it, and be waited for.
    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn an_estop_for_everyone_reaches_a_flying_agent_the_presence_query_missed() {
        use crate::{AgentId, AgentState, EStop, EStopAction, Mode};
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::sync::Arc;
        let endpoint = format!("tcp/127.0.0.1:{}", free_port().expect("port"));
        let router = open(router_config(std::slice::from_ref(&endpoint), &[]).expect("router"))
            .await
            .expect("router session");
        let prefix = Prefix::new(format!("estop-unseen-{}", std::process::id())).expect("prefix");
        let stopped = Arc::new(AtomicBool::new(false));
        let latch = stopped.clone();
        let _estops = router
            .declare_subscriber(Key::estop(&prefix).to_keyexpr().expect("key"))
            .callback(move |_| latch.store(true, Ordering::SeqCst))
            .await
            .expect("estop subscriber");
        // The agent: states at 50 Hz, flying until it has the e-stop, and no liveliness token.
        let (agent, key) = (router.clone(), Key::state(&prefix, AgentId(4)).to_keyexpr().expect("key"));
        let flag = stopped.clone();
        let publisher = tokio::spawn(async move {
            for seq in 0..500u64 {
                let mode = if flag.load(Ordering::SeqCst) { Mode::Landing } else { Mode::Flying };
                let state = AgentState { seq, mode, ..AgentState::at_rest(AgentId(4), 1, seq) };
                let _ = agent.put(key.clone(), crate::encode(&state)).await;
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        });
        let client = open(client_config(&[endpoint]).expect("client")).await.expect("client session");
        tokio::time::sleep(Duration::from_millis(300)).await;
        let stop = EStop { agents: None, action: EStopAction::Land };
        let missing =
            estop_until_acknowledged(&client, &prefix, &stop, Duration::from_secs(5)).await.expect("sent");
        assert!(stopped.load(Ordering::SeqCst), "the e-stop was never published");
        assert!(missing.is_empty(), "the agent showed Landing, yet {missing:?} unacknowledged");
        // One that flies on regardless is waited for, and named, though no token announced it.
        let (agent, key) = (router.clone(), Key::state(&prefix, AgentId(5)).to_keyexpr().expect("key"));
        let stubborn = tokio::spawn(async move {
            for seq in 0..500u64 {
                let state = AgentState { seq, mode: Mode::Flying, ..AgentState::at_rest(AgentId(5), 1, seq) };
                let _ = agent.put(key.clone(), crate::encode(&state)).await;
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        });
        let missing =
            estop_until_acknowledged(&client, &prefix, &stop, Duration::from_secs(1)).await.expect("sent");
        assert_eq!(missing, [AgentId(5)]);
        publisher.abort();
        stubborn.abort();
    }

    #[test]
    fn a_bad_endpoint_is_an_error_that_names_it() {
        let error = client_config(&["nonsense".into()]).expect_err("bad endpoint");
        assert!(error.to_string().contains("nonsense"), "{error}");
    }
}
