//! The token: telemetry WebSockets need it when it is set (a header, or the `bearer.TOKEN`
//! subprotocol a browser can send), and the binary refuses to serve beyond loopback without
//! one.

mod common;

use std::time::Duration;

use tokio_tungstenite::tungstenite::client::IntoClientRequest;
use tokio_tungstenite::tungstenite::http::HeaderValue;
use tokio_tungstenite::tungstenite::Error as WsError;

const TOKEN: &str = "0123456789abcdef0123456789abcdef";

/// The app with [`TOKEN`] on a real loopback listener; its address.
async fn serve() -> std::net::SocketAddr {
    let t = common::test_app(Some(TOKEN), &[]);
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    tokio::spawn(async move { axum::serve(listener, t.app).await });
    addr
}

/// Opens `/api/telemetry` with `header` set; the HTTP status of the handshake's answer and the
/// subprotocol the server chose.
async fn open(addr: std::net::SocketAddr, header: Option<(&'static str, String)>) -> (u16, Option<String>) {
    let mut request = format!("ws://{addr}/api/telemetry").into_client_request().expect("request");
    if let Some((name, value)) = header {
        request.headers_mut().insert(name, HeaderValue::from_str(&value).expect("header value"));
    }
    let connect = tokio_tungstenite::connect_async(request);
    match tokio::time::timeout(Duration::from_secs(10), connect).await.expect("handshake answered") {
        Ok((_, response)) => (
            response.status().as_u16(),
            response.headers().get("sec-websocket-protocol").map(|v| v.to_str().expect("ascii").to_owned()),
        ),
        Err(WsError::Http(response)) => {
            let kind = response.headers().get("content-type").map(|v| v.to_str().expect("ascii").to_owned());
            assert_eq!(kind.as_deref(), Some("application/problem+json"), "a refusal is a problem document");
            (response.status().as_u16(), None)
        }
        Err(other) => panic!("handshake failed: {other}"),
    }
}

#[tokio::test]
async fn telemetry_needs_the_token_as_a_header_or_a_subprotocol() {
    let addr = serve().await;
    assert_eq!(open(addr, None).await.0, 401, "no token");
    let wrong = format!("swarm-telemetry, bearer.{}", TOKEN.replace('0', "1"));
    assert_eq!(open(addr, Some(("sec-websocket-protocol", wrong))).await.0, 401, "wrong token");
    let offered = format!("swarm-telemetry, bearer.{TOKEN}");
    assert_eq!(
        open(addr, Some(("sec-websocket-protocol", offered))).await,
        (101, Some("swarm-telemetry".to_owned())),
        "the browser form: the token is never echoed"
    );
    assert_eq!(open(addr, Some(("authorization", format!("Bearer {TOKEN}")))).await.0, 101);
}

#[test]
fn the_binary_refuses_to_serve_beyond_loopback_without_a_token() {
    let run = |listen: &str, extra: &[&str]| {
        let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_web"));
        command
            .args(["--connect", "tcp/127.0.0.1:9", "--prefix", "auth-test", "--listen", listen])
            .args(extra)
            .env_remove(web::auth::TOKEN_ENV)
            .stdin(std::process::Stdio::null());
        command
    };
    let out = run("0.0.0.0:0", &[]).output().expect("web runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "must not start: {stderr}");
    assert!(stderr.contains("refusing to serve 0.0.0.0:0 without a token"), "{stderr}");
    // A token that is too short is refused too, before anything listens.
    let out = run("127.0.0.1:0", &[]).env(web::auth::TOKEN_ENV, "short").output().expect("web runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("SWARM_WEB_TOKEN must be 16"), "{out:?}");
    assert!(
        run("127.0.0.1:0", &["--token", TOKEN]).output().expect("web runs").status.code() == Some(2),
        "--token on the command line is gone"
    );
}
