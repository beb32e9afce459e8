//! The TLS + user/password variant of the deployment, on loopback: a router from
//! `deploy/zenohd-tls.json5` and clients from the `zenoh-client-tls.json5` that
//! `deploy/gen-certs.sh` writes, with certificates generated into a temp dir. A client with
//! the right credentials connects and exchanges samples; one without credentials, one with a
//! wrong password and one that does not trust the CA are refused.
//!
//! The configs name container paths (`/etc/zenoh/certs/...`, `/etc/swarm/certs/...`); the test
//! keeps every key of the files and only points those paths at the temp dir, and the endpoints
//! at a free loopback port.

use std::path::Path;
use std::time::Duration;

use integration_tests::deploy::{deploy_dir, gen_certs, TempDir};
use integration_tests::free_port;
use zenoh::Config;

fn set(config: &mut Config, key: &str, json5: &str) {
    config.insert_json5(key, json5).unwrap_or_else(|e| panic!("{key} = {json5}: {e}"));
}

/// Points the file path under `key` at the file of the same name in `dir`; the key must be set.
fn relocate(config: &mut Config, key: &str, dir: &Path) {
    let value: String = serde_json::from_str(&config.get_json(key).unwrap_or_else(|e| panic!("{key}: {e}")))
        .unwrap_or_else(|e| panic!("{key} is not a path: {e}"));
    let name = Path::new(&value).file_name().unwrap_or_else(|| panic!("{key} = {value:?} names no file"));
    let local = dir.join(name);
    assert!(local.exists(), "{key} names {value:?}, but gen-certs.sh wrote no {}", local.display());
    set(config, key, &serde_json::to_string(&local).expect("json"));
}

fn router_config(certs: &Path, port: u16) -> Config {
    let mut config =
        Config::from_file(deploy_dir().join("zenohd-tls.json5")).expect("zenohd-tls.json5 parses");
    for key in [
        "transport/link/tls/listen_certificate",
        "transport/link/tls/listen_private_key",
        "transport/auth/usrpwd/dictionary_file",
    ] {
        relocate(&mut config, key, certs);
    }
    set(&mut config, "listen/endpoints", &format!(r#"["tls/127.0.0.1:{port}"]"#));
    config
}

/// The generated client config, connecting to the router by name, so that the certificate's
/// `localhost` is checked; it gives up after 5 s.
fn client_config(certs: &Path, port: u16) -> Config {
    let mut config = Config::from_file(certs.join("zenoh-client-tls.json5"))
        .expect("generated zenoh-client-tls.json5 parses");
    relocate(&mut config, "transport/link/tls/root_ca_certificate", certs);
    set(&mut config, "connect/endpoints", &format!(r#"["tls/localhost:{port}"]"#));
    set(&mut config, "connect/timeout_ms", "5000");
    set(&mut config, "connect/exit_on_failure", "true");
    config
}

/// [`client_config`] changed by `change`, making one attempt only: a refusal is then an error
/// that says why, not a timeout.
fn refused_config(certs: &Path, port: u16, change: impl FnOnce(&mut Config)) -> Config {
    let mut config = client_config(certs, port);
    set(&mut config, "connect/timeout_ms", "0");
    change(&mut config);
    config
}

/// How an attempt to open a session ended.
enum Opened {
    Session(zenoh::Session),
    /// The router (or the TLS handshake) said no: zenoh returned an error.
    Refused(String),
    /// Nothing came back in 15 s: not a refusal, a hang.
    TimedOut,
}

async fn open(config: Config) -> Opened {
    let started = std::time::Instant::now();
    match tokio::time::timeout(Duration::from_secs(15), zenoh::open(config)).await {
        Ok(Ok(session)) => Opened::Session(session),
        Ok(Err(e)) => {
            eprintln!("refused after {:?}: {e}", started.elapsed());
            Opened::Refused(e.to_string())
        }
        Err(_) => Opened::TimedOut,
    }
}

/// The session, or the test fails saying how opening it failed.
async fn admitted(config: Config, what: &str) -> zenoh::Session {
    match open(config).await {
        Opened::Session(session) => session,
        Opened::Refused(e) => panic!("{what}: refused: {e}"),
        Opened::TimedOut => panic!("{what}: no answer within 15 s"),
    }
}

/// Fails unless opening is refused with an error (a session or a timeout both fail).
async fn assert_refused(config: Config, what: &str) {
    match open(config).await {
        Opened::Refused(_) => {}
        Opened::Session(_) => panic!("{what} must be refused, but it connected"),
        Opened::TimedOut => panic!("{what} must be refused, but nothing answered within 15 s"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_with_user_and_password_admits_the_right_client_and_refuses_the_others() {
    let certs = TempDir::new("tls");
    gen_certs(&certs.0);
    let port = free_port();
    let router = admitted(router_config(&certs.0, port), "the TLS router").await;

    // The right credentials: connects, and samples flow through the router.
    let subscriber = admitted(client_config(&certs.0, port), "a client with the generated credentials").await;
    let publisher = admitted(client_config(&certs.0, port), "a second client").await;
    let samples = subscriber.declare_subscriber("deploy/tls/test").await.expect("subscribe");
    let received = tokio::time::timeout(Duration::from_secs(10), async {
        loop {
            publisher.put("deploy/tls/test", "hello").await.expect("put");
            if let Ok(Ok(sample)) =
                tokio::time::timeout(Duration::from_millis(200), samples.recv_async()).await
            {
                return sample.payload().to_bytes().to_vec();
            }
        }
    })
    .await
    .expect("a sample crosses the TLS router within 10 s");
    assert_eq!(received, b"hello");

    // No credentials.
    let anonymous =
        refused_config(&certs.0, port, |c| set(c, "transport/auth/usrpwd", "{ user: null, password: null }"));
    assert_refused(anonymous, "a client without user and password").await;

    // A wrong password.
    let wrong =
        refused_config(&certs.0, port, |c| set(c, "transport/auth/usrpwd/password", r#""not-the-password""#));
    assert_refused(wrong, "a client with a wrong password").await;

    // Right credentials, but the CA is not trusted: the TLS handshake fails.
    let other = TempDir::new("tls-other-ca");
    gen_certs(&other.0);
    let other_ca = serde_json::to_string(&other.0.join("ca.pem")).expect("json");
    let untrusting =
        refused_config(&certs.0, port, |c| set(c, "transport/link/tls/root_ca_certificate", &other_ca));
    assert_refused(untrusting, "a client that does not trust the deployment's CA").await;

    // Plain TCP to the TLS port.
    let plain = refused_config(&certs.0, port, |c| {
        set(c, "connect/endpoints", &format!(r#"["tcp/127.0.0.1:{port}"]"#))
    });
    assert_refused(plain, "plain TCP to the TLS port").await;

    // The refusals were the router's decision: it still admits the right client.
    let late = admitted(client_config(&certs.0, port), "the right client, after the refusals").await;

    for session in [late, subscriber, publisher, router] {
        let _ = session.close().await;
    }
}

#[test]
fn gen_certs_never_overwrites_and_the_keys_are_private() {
    use std::os::unix::fs::PermissionsExt;
    let certs = TempDir::new("tls-keep");
    gen_certs(&certs.0);
    let before = std::fs::read(certs.0.join("router-key.pem")).expect("router key");
    let again = gen_certs(&certs.0);
    assert!(again.trim().is_empty(), "a second run must keep every file, it said: {again}");
    assert_eq!(std::fs::read(certs.0.join("router-key.pem")).expect("router key"), before);
    for secret in ["ca-key.pem", "router-key.pem", "users.txt"] {
        let mode = std::fs::metadata(certs.0.join(secret)).expect("exists").permissions().mode() & 0o777;
        assert_eq!(mode, 0o600, "{secret} must be private");
    }
    let client = std::fs::read_to_string(certs.0.join("zenoh-client-tls.json5")).expect("client config");
    let password = std::fs::read_to_string(certs.0.join("users.txt")).expect("users");
    let password = password.trim().strip_prefix("swarm:").expect("user swarm");
    assert!(
        client.contains(&format!("password: \"{password}\"")) && !client.contains("@SWARM_ZENOH_PASSWORD@")
    );
}
