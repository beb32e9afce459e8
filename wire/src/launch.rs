//! The command lines that put a process of the system on a prefix and an endpoint: the flags
//! `coordinator`, `agent` and `web` share with everyone who starts them (`swarm demo`, the
//! integration tests' `Swarm`, benches). Each binary's own tests parse these vectors, so the
//! flags and their spelling here cannot drift apart.

use crate::ids::{AgentId, Prefix};

/// `coordinator` as the router of `prefix`, listening on `listen` (`tcp/127.0.0.1:PORT`).
#[must_use]
pub fn coordinator_args(prefix: &Prefix, listen: &str) -> Vec<String> {
    vec!["--prefix".into(), prefix.to_string(), "--listen".into(), listen.into()]
}

/// `agent` number `id` of `prefix`, a client of `connect`.
#[must_use]
pub fn agent_args(id: AgentId, prefix: &Prefix, connect: &str) -> Vec<String> {
    vec![
        "--id".into(),
        id.to_string(),
        "--prefix".into(),
        prefix.to_string(),
        "--connect".into(),
        connect.into(),
    ]
}

/// `web` for `prefix`, a client of `connect`, serving HTTP on `listen` (`127.0.0.1:8080`).
#[must_use]
pub fn web_args(prefix: &Prefix, connect: &str, listen: &str) -> Vec<String> {
    vec![
        "--connect".into(),
        connect.into(),
        "--prefix".into(),
        prefix.to_string(),
        "--listen".into(),
        listen.into(),
    ]
}
