//! The secure router of the ACL tests (`tests/tests/acl.rs`, `campaign_workers.rs`): the router
//! configuration `swarm acl` writes (TLS, client certificates, access control), run in the test
//! process, and each role's client configuration from the files `deploy/gen-certs.sh` writes.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use wire::Prefix;
use zenoh::{Config, Session};

use crate::deploy::gen_certs;
use crate::{bin, free_port, unique_prefix, within, TempDir};

/// Writes the router configuration with `swarm acl` for agents `1-3` and campaign worker 1
/// into `certs`.
pub fn write_router_config(certs: &Path, prefix: &Prefix, endpoint: &str) -> PathBuf {
    let out = certs.join("router.json5");
    let path = |p: &Path| p.to_str().expect("utf-8 path").to_owned();
    let status = Command::new(bin("swarm"))
        .args(["acl", "--prefix", prefix.as_str(), "--agents", "1-3", "--workers", "1", "--listen", endpoint])
        .args(["--tls-dir", &path(certs), "--out", &path(&out)])
        .status()
        .expect("swarm acl runs");
    assert!(status.success(), "swarm acl failed");
    out
}

/// The client configuration of `name` from the files gen-certs.sh wrote into `certs`,
/// connecting to `endpoint`; it fails rather than retrying forever, so that a refused
/// credential ends the test instead of hanging it.
pub fn role_config(certs: &Path, name: &str, endpoint: &str) -> Config {
    let path = certs.join(format!("{name}.host.json5"));
    let file = Config::from_file(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut config = wire::session::client_config_from(file, &[endpoint.to_owned()]).expect("client config");
    set(&mut config, "connect/timeout_ms", "20000");
    set(&mut config, "connect/exit_on_failure", "true");
    config
}

pub fn set(config: &mut Config, key: &str, json5: &str) {
    config.insert_json5(key, json5).unwrap_or_else(|e| panic!("{key} = {json5}: {e}"));
}

/// Opens a session within 15 s, or fails the test naming `who`.
pub async fn open(config: Config, who: &str) -> Session {
    within(Duration::from_secs(15), &format!("{who} connects"), wire::session::open(config))
        .await
        .unwrap_or_else(|e| panic!("{who}: {e}"))
}

/// The `swarm acl` router of `prefix` in this process, on a free loopback port, with its access
/// control on or off; returns the session and the endpoint clients connect to.
pub async fn in_process_router(certs: &Path, prefix: &Prefix, access_control: bool) -> (Session, String) {
    let endpoint = format!("tls/127.0.0.1:{}", free_port());
    let mut router = Config::from_file(write_router_config(certs, prefix, &endpoint)).expect("router config");
    set(&mut router, "access_control/enabled", if access_control { "true" } else { "false" });
    (open(router, "router").await, endpoint)
}

/// Certificates, a prefix and the in-process secure router (access control on) of one test.
pub async fn secure_router(tag: &str) -> (TempDir, Prefix, Session, String) {
    let certs = TempDir::new(tag);
    gen_certs(&certs.0);
    let prefix = unique_prefix(tag);
    let (router, endpoint) = in_process_router(&certs.0, &prefix, true).await;
    (certs, prefix, router, endpoint)
}
