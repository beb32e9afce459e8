//! The bearer token: where it comes from (a file or the environment, never the command line,
//! which every local user can read in `/proc`), how it is compared (in constant time), and
//! how a WebSocket client presents it (browsers cannot set `Authorization` on a WebSocket).
//!
//! A WebSocket client offers two subprotocols, [`TELEMETRY_PROTOCOL`] and `bearer.TOKEN`;
//! the server selects the first, so the token is never echoed. Clients that can set headers
//! may send `Authorization: Bearer TOKEN` instead.

use std::path::Path;

use axum::extract::FromRequestParts;
use axum::http::request::Parts;
use axum::http::{header, HeaderMap};
use subtle::ConstantTimeEq;

use crate::api::AppState;
use crate::error::AppError;

/// The environment variable the token may come from.
pub const TOKEN_ENV: &str = "SWARM_WEB_TOKEN";
/// The subprotocol a telemetry WebSocket is answered with.
pub const TELEMETRY_PROTOCOL: &str = "swarm-telemetry";
/// Prefix of the subprotocol that carries the token.
pub const BEARER_PROTOCOL_PREFIX: &str = "bearer.";
/// Bounds of an accepted token: long enough not to be guessed, short enough for a header.
pub const TOKEN_MIN_LEN: usize = 16;
pub const TOKEN_MAX_LEN: usize = 1024;

/// Why no usable token was loaded.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    #[error("reading the token file {path}: {source}")]
    File { path: String, source: std::io::Error },
    #[error("the token from {from} must be {TOKEN_MIN_LEN} to {TOKEN_MAX_LEN} visible ASCII characters (no spaces), got {len} bytes")]
    Shape { from: String, len: usize },
    #[error("give the token by --token-file or by {TOKEN_ENV}, not both")]
    Both,
}

/// The token from `file` (surrounding whitespace, e.g. the final newline, removed) or from
/// the value of [`TOKEN_ENV`]; `None` when neither is given.
pub fn load_token(file: Option<&Path>, env: Option<String>) -> Result<Option<String>, TokenError> {
    let (token, from) = match (file, env.filter(|e| !e.is_empty())) {
        (Some(_), Some(_)) => return Err(TokenError::Both),
        (None, None) => return Ok(None),
        (None, Some(env)) => (env, TOKEN_ENV.to_owned()),
        (Some(path), None) => {
            let text = std::fs::read_to_string(path)
                .map_err(|source| TokenError::File { path: path.display().to_string(), source })?;
            (text.trim().to_owned(), path.display().to_string())
        }
    };
    let visible = token.bytes().all(|b| b.is_ascii_graphic());
    if !visible || !(TOKEN_MIN_LEN..=TOKEN_MAX_LEN).contains(&token.len()) {
        return Err(TokenError::Shape { from, len: token.len() });
    }
    Ok(Some(token))
}

/// Whether `given` is `secret`, in a time that depends on neither's content nor on how long a
/// prefix of it matches (the loop always runs over the whole secret).
#[must_use]
pub fn same_secret(given: &[u8], secret: &[u8]) -> bool {
    let mut equal = (given.len() as u64).ct_eq(&(secret.len() as u64));
    for (i, s) in secret.iter().enumerate() {
        equal &= given.get(i).copied().unwrap_or(0).ct_eq(s);
    }
    equal.into()
}

/// The token of an `Authorization: Bearer TOKEN` header.
#[must_use]
pub fn bearer(headers: &HeaderMap) -> Option<&str> {
    headers.get(header::AUTHORIZATION)?.to_str().ok()?.strip_prefix("Bearer ")
}

/// The token of a `bearer.TOKEN` WebSocket subprotocol.
#[must_use]
pub fn subprotocol_token(headers: &HeaderMap) -> Option<&str> {
    headers
        .get_all(header::SEC_WEBSOCKET_PROTOCOL)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(','))
        .find_map(|p| p.trim().strip_prefix(BEARER_PROTOCOL_PREFIX))
}

/// `Ok` when no token is configured or `given` is it.
pub fn check(configured: Option<&str>, given: Option<&str>) -> Result<(), AppError> {
    match (configured, given) {
        (None, _) => Ok(()),
        (Some(token), Some(given)) if same_secret(given.as_bytes(), token.as_bytes()) => Ok(()),
        _ => Err(AppError::Unauthorized),
    }
}

/// Proof that a telemetry WebSocket request carried the token (as a header or a
/// subprotocol), or that none is configured.
pub struct TelemetryAuthorized;

impl FromRequestParts<AppState> for TelemetryAuthorized {
    type Rejection = AppError;

    async fn from_request_parts(parts: &mut Parts, state: &AppState) -> Result<Self, Self::Rejection> {
        let given = bearer(&parts.headers).or_else(|| subprotocol_token(&parts.headers));
        check(state.token.as_deref(), given).map(|()| Self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    #[test]
    fn secrets_compare_equal_only_when_identical() {
        assert!(same_secret(b"0123456789abcdef", b"0123456789abcdef"));
        for other in
            [&b""[..], b"0123456789abcde", b"0123456789abcdefg", b"1123456789abcdef", b"0123456789abcdee"]
        {
            assert!(!same_secret(other, b"0123456789abcdef"), "{other:?}");
        }
        assert!(same_secret(b"", b""));
    }

    #[test]
    fn a_token_comes_from_a_file_or_the_environment_with_bounds() {
        let path = std::env::temp_dir().join(format!("web-token-{}", std::process::id()));
        std::fs::write(&path, "0123456789abcdef0123\n").expect("write");
        assert_eq!(load_token(Some(&path), None).expect("file").as_deref(), Some("0123456789abcdef0123"));
        assert!(matches!(load_token(Some(&path), Some("x".repeat(20))), Err(TokenError::Both)));
        std::fs::write(&path, "short\n").expect("write");
        assert!(matches!(load_token(Some(&path), None), Err(TokenError::Shape { len: 5, .. })));
        let _ = std::fs::remove_file(&path);
        assert!(matches!(load_token(Some(&path), None), Err(TokenError::File { .. })));
        assert_eq!(load_token(None, Some("y".repeat(16))).expect("env").as_deref(), Some(&*"y".repeat(16)));
        assert!(load_token(None, Some("with a space inside".into())).is_err());
        assert!(load_token(None, Some("z".repeat(TOKEN_MAX_LEN + 1))).is_err());
        assert_eq!(load_token(None, Some(String::new())).expect("empty env is unset"), None);
        assert_eq!(load_token(None, None).expect("none"), None);
    }

    #[test]
    fn websocket_clients_present_the_token_as_a_subprotocol() {
        let mut headers = HeaderMap::new();
        headers.insert(
            header::SEC_WEBSOCKET_PROTOCOL,
            HeaderValue::from_static("swarm-telemetry, bearer.0123456789abcdef"),
        );
        assert_eq!(subprotocol_token(&headers), Some("0123456789abcdef"));
        assert!(check(Some("0123456789abcdef"), subprotocol_token(&headers)).is_ok());
        assert!(check(Some("0123456789abcdeX"), subprotocol_token(&headers)).is_err());
        assert!(check(Some("0123456789abcdef"), None).is_err());
        assert!(check(None, None).is_ok());
    }
}
