//! Who may do what on which key: the roles of a secure deployment ([`Principal`]), what each
//! may do per key ([`grants`], the one description; `WIRE.md` section 8 is rendered from it by
//! [`markdown_table`] and a test keeps the two equal), and the zenoh `access_control` section
//! a router enforces for them ([`access_control`]).
//!
//! A principal is named by the common name of its client certificate (mTLS) or by its
//! user name (user/password): `coordinator`, `agent-3`, `operator`, `watcher`, `web`,
//! `worker-1` (a campaign worker). The router denies everything not granted
//! (`default_permission: deny`), in both directions: what a client sends (ingress) and what it
//! is sent (egress). A session that matches no principal (another certificate of the same CA,
//! a user not listed) may do nothing at all.
//!
//! Zenoh allows a message when one of the principal's key expressions *includes* the
//! message's: a grant on `agent/*/state` admits a subscription to `agent/*/state` or
//! `agent/3/state`, never one to `**`.

use std::fmt;
use std::str::FromStr;

use serde_json::{json, Value};
use zenoh::key_expr::KeyExpr;

use crate::ids::{AgentId, Prefix};
use crate::keys::ROOT;

/// A role of the deployment, as its credential names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Principal {
    /// Roster, missions, assignments and the clock; the command queryable.
    Coordinator,
    /// One vehicle: writes only its own `agent/{id}/...` keys.
    Agent(AgentId),
    /// A person or script in charge: commands, e-stop, reads everything.
    Operator,
    /// Read-only telemetry: states and events.
    Watcher,
    /// The web service: an operator acting for its authenticated HTTP users.
    Web,
    /// A campaign worker (`swarm worker --id N`): serves only its own campaign queryable and
    /// holds only its own presence token; it sees no flight key.
    Worker(AgentId),
}

/// Why a string names no principal.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0:?} is not a role: coordinator, operator, watcher, web, agent-N or worker-N")]
pub struct PrincipalError(pub String);

impl fmt::Display for Principal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Coordinator => f.write_str("coordinator"),
            Self::Agent(id) => write!(f, "agent-{id}"),
            Self::Operator => f.write_str("operator"),
            Self::Watcher => f.write_str("watcher"),
            Self::Web => f.write_str("web"),
            Self::Worker(id) => write!(f, "worker-{id}"),
        }
    }
}

impl FromStr for Principal {
    type Err = PrincipalError;
    /// Parses exactly what [`Display`](fmt::Display) writes (a certificate's common name).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s {
            "coordinator" => Self::Coordinator,
            "operator" => Self::Operator,
            "watcher" => Self::Watcher,
            "web" => Self::Web,
            _ => {
                let id = |tag: &str| s.strip_prefix(tag).and_then(|id| id.parse::<AgentId>().ok());
                match (id("agent-"), id("worker-")) {
                    (Some(a), _) => Self::Agent(a),
                    (_, Some(w)) => Self::Worker(w),
                    _ => return Err(PrincipalError(s.to_owned())),
                }
            }
        })
    }
}

/// What a grant allows on its key expression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Access {
    /// `put` samples (and learn where the subscribers are).
    Publish,
    /// Declare a subscriber and receive the samples.
    Subscribe,
    /// Send queries (`get`) and receive the replies.
    Query,
    /// Declare a queryable, receive its queries and reply.
    Serve,
    /// Hold a liveliness token.
    Token,
    /// Subscribe to and query liveliness tokens.
    WatchPresence,
}

impl Access {
    /// Every access, in the column order of the table.
    pub const ALL: [Self; 6] =
        [Self::Publish, Self::Subscribe, Self::Query, Self::Serve, Self::Token, Self::WatchPresence];

    /// Column heading in `WIRE.md`.
    #[must_use]
    pub fn heading(self) -> &'static str {
        match self {
            Self::Publish => "publishes",
            Self::Subscribe => "subscribes",
            Self::Query => "queries",
            Self::Serve => "serves (queryable)",
            Self::Token => "liveliness token",
            Self::WatchPresence => "watches liveliness",
        }
    }

    /// The zenoh messages this access needs, as (message, flow) seen from the router: ingress
    /// is what the client sends, egress what the router forwards to it.
    fn messages(self) -> &'static [(&'static str, &'static str)] {
        match self {
            Self::Publish => &[("put", "ingress")],
            Self::Subscribe => &[("declare_subscriber", "ingress"), ("put", "egress")],
            Self::Query => &[("query", "ingress"), ("reply", "egress")],
            Self::Serve => &[("declare_queryable", "ingress"), ("query", "egress"), ("reply", "ingress")],
            Self::Token => &[("liveliness_token", "ingress")],
            Self::WatchPresence => &[
                ("declare_liveliness_subscriber", "ingress"),
                ("liveliness_query", "ingress"),
                ("liveliness_token", "egress"),
            ],
        }
    }
}

/// One line of the role table: `access` on `key`, a key expression under `swarm/{prefix}/`
/// in which `{id}` stands for the agent's own id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grant {
    pub access: Access,
    pub key: &'static str,
}

const fn g(access: Access, key: &'static str) -> Grant {
    Grant { access, key }
}

use Access::{Publish, Query, Serve, Subscribe, Token, WatchPresence};

const COORDINATOR: &[Grant] = &[
    g(Publish, "agent/*/assignment"),
    g(Publish, "clock"),
    g(Publish, "event"),
    g(Publish, "journal"),
    g(Publish, "estop"),
    g(Subscribe, "agent/*/state"),
    g(Subscribe, "agent/*/ack"),
    g(Subscribe, "agent/*/event"),
    g(Subscribe, "estop"),
    g(Query, "command"),
    g(Query, "agent/*/current"),
    g(Serve, "command"),
    g(Token, "presence/coordinator"),
    g(WatchPresence, "presence/agent/*"),
];

// An agent publishes only under its own agent/{id}/: its events about itself included, so it
// can forge neither another agent's nor the coordinator's.
const AGENT: &[Grant] = &[
    g(Publish, "agent/{id}/state"),
    g(Publish, "agent/{id}/beacon"),
    g(Publish, "agent/{id}/ack"),
    g(Publish, "agent/{id}/event"),
    g(Subscribe, "agent/{id}/assignment"),
    g(Subscribe, "clock"),
    g(Subscribe, "event"),
    g(Subscribe, "estop"),
    g(Subscribe, "agent/*/state"),
    g(Subscribe, "agent/*/beacon"),
    g(Query, "agent/*/history"),
    g(Serve, "agent/{id}/history"),
    g(Serve, "agent/{id}/current"),
    g(Token, "presence/agent/{id}"),
];

// An operator (and the web service) may also farm a campaign (`swarm campaign --connect`):
// query the workers and watch which are live.
const OPERATOR: &[Grant] = &[
    g(Publish, "estop"),
    g(Subscribe, "**"),
    g(Query, "command"),
    g(Query, "agent/*/history"),
    g(Query, "campaign/worker/*"),
    g(WatchPresence, "presence/**"),
    g(WatchPresence, "campaign/presence/*"),
];

const WORKER: &[Grant] = &[g(Serve, "campaign/worker/{id}"), g(Token, "campaign/presence/{id}")];

const WATCHER: &[Grant] = &[g(Subscribe, "agent/*/state"), g(Subscribe, "**/event")];

/// What `principal` may do: the role table.
#[must_use]
pub fn grants(principal: Principal) -> &'static [Grant] {
    match principal {
        Principal::Coordinator => COORDINATOR,
        Principal::Agent(_) => AGENT,
        Principal::Operator | Principal::Web => OPERATOR,
        Principal::Watcher => WATCHER,
        Principal::Worker(_) => WORKER,
    }
}

/// `grant`'s key expression for `principal` under `prefix` (`{id}` filled in for an agent).
#[must_use]
pub fn key_expr(prefix: &Prefix, principal: Principal, grant: &Grant) -> String {
    let key = match principal {
        Principal::Agent(id) | Principal::Worker(id) => grant.key.replace("{id}", &id.to_string()),
        _ => grant.key.to_owned(),
    };
    format!("{ROOT}/{prefix}/{key}")
}

/// Whether `principal` may do `access` on the key expression `key`, by zenoh's own inclusion:
/// the decision the router makes.
#[must_use]
pub fn allows(prefix: &Prefix, principal: Principal, access: Access, key: &str) -> bool {
    let Ok(key) = KeyExpr::try_from(key) else { return false };
    grants(principal).iter().filter(|grant| grant.access == access).any(|grant| {
        KeyExpr::try_from(key_expr(prefix, principal, grant)).is_ok_and(|granted| granted.includes(&key))
    })
}

/// How the router recognises a principal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Credential {
    /// The common name of its client certificate (TLS with `enable_mtls`).
    CertCommonName,
    /// Its user name (user/password authentication).
    Username,
}

/// The key expressions `principal` needs per (zenoh message, flow), in table order.
///
/// Publishers and queriers are also allowed to learn, in egress, where the subscribers and
/// queryables of the prefix are (declarations only, no data): a zenoh client sends a sample or
/// a query only towards a declared subscriber or queryable, and a wildcard subscription such
/// as the coordinator's `agent/*/state` is included in no single agent's own keys.
fn messages(prefix: &Prefix, principal: Principal) -> Vec<((&'static str, &'static str), Vec<String>)> {
    let mut by_message: Vec<((&str, &str), Vec<String>)> = Vec::new();
    let mut allow = |message, key: String| match by_message.iter_mut().find(|(m, _)| *m == message) {
        Some((_, keys)) if keys.contains(&key) => {}
        Some((_, keys)) => keys.push(key),
        None => by_message.push((message, vec![key])),
    };
    for grant in grants(principal) {
        for &message in grant.access.messages() {
            allow(message, key_expr(prefix, principal, grant));
        }
    }
    let granted = |access: Access| grants(principal).iter().any(|grant| grant.access == access);
    if granted(Publish) {
        allow(("declare_subscriber", "egress"), format!("{ROOT}/{prefix}/**"));
    }
    if granted(Query) {
        allow(("declare_queryable", "egress"), format!("{ROOT}/{prefix}/**"));
    }
    by_message
}

/// The zenoh `access_control` section for `principals` under `prefix`: default deny, one
/// subject and one policy per principal, one rule per (principal, message, flow) whose id is
/// `principal/message/flow`.
#[must_use]
pub fn access_control(prefix: &Prefix, principals: &[Principal], credential: Credential) -> Value {
    let (mut rules, mut subjects, mut policies) = (Vec::new(), Vec::new(), Vec::new());
    for &principal in principals {
        let name = principal.to_string();
        let mut ids = Vec::new();
        for ((message, flow), key_exprs) in messages(prefix, principal) {
            let id = format!("{name}/{message}/{flow}");
            rules.push(json!({
                "id": id, "permission": "allow", "messages": [message], "flows": [flow], "key_exprs": key_exprs,
            }));
            ids.push(id);
        }
        subjects.push(match credential {
            Credential::CertCommonName => json!({ "id": name, "cert_common_names": [name] }),
            Credential::Username => json!({ "id": name, "usernames": [name] }),
        });
        policies.push(json!({ "id": name, "rules": ids, "subjects": [name] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The role table of `WIRE.md` section 8, rendered from [`grants`] (`{prefix}` for the
/// deployment prefix, `{id}` for the agent's own id).
#[must_use]
pub fn markdown_table() -> String {
    let rows = [
        ("`coordinator`", Principal::Coordinator),
        ("`agent-{id}`", Principal::Agent(AgentId(0))),
        ("`operator`, `web`", Principal::Operator),
        ("`watcher`", Principal::Watcher),
        ("`worker-{id}`", Principal::Worker(AgentId(0))),
    ];
    let mut out = String::from("| role (certificate CN or user) |");
    let mut rule = String::from("|---|");
    for access in Access::ALL {
        out.push_str(&format!(" {} |", access.heading()));
        rule.push_str("---|");
    }
    out.push('\n');
    out.push_str(&rule);
    out.push('\n');
    for (name, principal) in rows {
        out.push_str(&format!("| {name} |"));
        for access in Access::ALL {
            let keys: Vec<String> = grants(principal)
                .iter()
                .filter(|grant| grant.access == access)
                .map(|grant| format!("`{}`", grant.key))
                .collect();
            let cell = if keys.is_empty() { "-".to_owned() } else { keys.join(", ") };
            out.push_str(&format!(" {cell} |"));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests;
