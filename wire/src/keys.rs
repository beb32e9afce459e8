//! Every Zenoh key expression of the system, typed: [`Key`] for concrete keys (build, print,
//! parse back), [`Pattern`] for the wildcard subscriptions.
//!
//! | key | payload | who declares it |
//! |---|---|---|
//! | `swarm/{prefix}/agent/{id}/state` | `AgentState` | agent publishes |
//! | `swarm/{prefix}/agent/{id}/beacon` | `AgentState` (every 50 ms of mission time) | agent publishes |
//! | `swarm/{prefix}/agent/{id}/assignment` | `Assignment` | coordinator publishes |
//! | `swarm/{prefix}/agent/{id}/ack` | `TickAck` | agent publishes |
//! | `swarm/{prefix}/agent/{id}/event` | `Event` (that agent's own kinds) | agent publishes |
//! | `swarm/{prefix}/agent/{id}/current` | -> `Assignment` | agent queryable |
//! | `swarm/{prefix}/clock` | `ClockTick` | coordinator publishes |
//! | `swarm/{prefix}/event` | `Event` (the coordinator's kinds) | coordinator publishes |
//! | `swarm/{prefix}/command` | `MissionRequest` -> `MissionReply` | coordinator queryable |
//! | `swarm/{prefix}/estop` | `EStop` | any client publishes, every agent subscribes |
//! | `swarm/{prefix}/presence/agent/{id}` | none (liveliness token) | agent |
//! | `swarm/{prefix}/presence/coordinator` | none (liveliness token) | coordinator |
//!
//! ```
//! use wire::keys::Key;
//! use wire::{AgentId, Prefix};
//!
//! let prefix: Prefix = "fleet-1".parse().unwrap();
//! let key = Key::state(&prefix, AgentId(3));
//! assert_eq!(key.to_string(), "swarm/fleet-1/agent/3/state");
//! assert_eq!("swarm/fleet-1/agent/3/state".parse::<Key>().unwrap(), key);
//! ```

use std::fmt;
use std::str::FromStr;

#[cfg(feature = "session")]
use zenoh::key_expr::KeyExpr;

use crate::ids::{AgentId, IdError, Prefix};

/// First segment of every key of the system.
pub const ROOT: &str = "swarm";

/// Why a string is not a key of the system, or zenoh refused one.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error("{key:?} is not a key of the swarm protocol")]
    Unknown { key: String },
    #[error("in key {key:?}: {source}")]
    Id { key: String, source: IdError },
    /// Zenoh refused a key built from validated parts: a bug in this crate, reported rather
    /// than panicking.
    #[error("zenoh rejected key expression {key:?}: {reason}")]
    Zenoh { key: String, reason: String },
}

/// A concrete key (no wildcard) of the system.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Key {
    /// `swarm/{prefix}/agent/{id}/state`: `AgentState`, published by the agent.
    State { prefix: Prefix, agent: AgentId },
    /// `swarm/{prefix}/agent/{id}/beacon`: `AgentState` at a lower rate (the agent's states
    /// thinned to one per `BEACON_PERIOD_S` of mission time), for the other agents' separation
    /// check: every agent hears every other, so this fan-out is N^2, and at the state's rate it
    /// choked the router at 64 agents.
    Beacon { prefix: Prefix, agent: AgentId },
    /// `swarm/{prefix}/agent/{id}/assignment`: `Assignment`, published by the coordinator.
    Assignment { prefix: Prefix, agent: AgentId },
    /// `swarm/{prefix}/agent/{id}/ack`: `TickAck`, published by the agent in lockstep mode.
    Ack { prefix: Prefix, agent: AgentId },
    /// `swarm/{prefix}/agent/{id}/history`: the agent's queryable, one reply (`AgentState`) per
    /// lockstep state it published recently, oldest first.
    History { prefix: Prefix, agent: AgentId },
    /// `swarm/{prefix}/agent/{id}/current`: the agent's queryable, one reply (`Assignment`): the
    /// assignment it flies, so that a restarted coordinator can take over a running mission.
    Current { prefix: Prefix, agent: AgentId },
    /// `swarm/{prefix}/clock`: `ClockTick`, published by the coordinator in lockstep mode.
    Clock { prefix: Prefix },
    /// `swarm/{prefix}/event`: `Event`, published by the coordinator (mission lifecycle,
    /// roster, leader and formation changes).
    Event { prefix: Prefix },
    /// `swarm/{prefix}/agent/{id}/event`: `Event`, published by the agent about itself (hold,
    /// landing, geofence, separation), so that an agent's credential can say nothing for
    /// another agent or for the coordinator.
    AgentEvent { prefix: Prefix, agent: AgentId },
    /// `swarm/{prefix}/command`: the coordinator's queryable, `MissionRequest` -> `MissionReply`.
    Command { prefix: Prefix },
    /// `swarm/{prefix}/journal`: `CommandJournal`, published by the coordinator per command
    /// answered (for recorders).
    Journal { prefix: Prefix },
    /// `swarm/{prefix}/presence/agent/{id}`: the agent's liveliness token.
    AgentPresence { prefix: Prefix, agent: AgentId },
    /// `swarm/{prefix}/estop`: `EStop`, published by any client, subscribed by every agent.
    EStop { prefix: Prefix },
    /// `swarm/{prefix}/presence/coordinator`: the coordinator's liveliness token.
    CoordinatorPresence { prefix: Prefix },
}

impl Key {
    #[must_use]
    pub fn state(prefix: &Prefix, agent: AgentId) -> Self {
        Self::State { prefix: prefix.clone(), agent }
    }

    #[must_use]
    pub fn beacon(prefix: &Prefix, agent: AgentId) -> Self {
        Self::Beacon { prefix: prefix.clone(), agent }
    }

    #[must_use]
    pub fn assignment(prefix: &Prefix, agent: AgentId) -> Self {
        Self::Assignment { prefix: prefix.clone(), agent }
    }
    #[must_use]
    pub fn ack(prefix: &Prefix, agent: AgentId) -> Self {
        Self::Ack { prefix: prefix.clone(), agent }
    }
    #[must_use]
    pub fn history(prefix: &Prefix, agent: AgentId) -> Self {
        Self::History { prefix: prefix.clone(), agent }
    }
    #[must_use]
    pub fn current(prefix: &Prefix, agent: AgentId) -> Self {
        Self::Current { prefix: prefix.clone(), agent }
    }
    #[must_use]
    pub fn clock(prefix: &Prefix) -> Self {
        Self::Clock { prefix: prefix.clone() }
    }
    #[must_use]
    pub fn event(prefix: &Prefix) -> Self {
        Self::Event { prefix: prefix.clone() }
    }
    #[must_use]
    pub fn agent_event(prefix: &Prefix, agent: AgentId) -> Self {
        Self::AgentEvent { prefix: prefix.clone(), agent }
    }
    #[must_use]
    pub fn command(prefix: &Prefix) -> Self {
        Self::Command { prefix: prefix.clone() }
    }
    #[must_use]
    pub fn journal(prefix: &Prefix) -> Self {
        Self::Journal { prefix: prefix.clone() }
    }
    #[must_use]
    pub fn estop(prefix: &Prefix) -> Self {
        Self::EStop { prefix: prefix.clone() }
    }
    #[must_use]
    pub fn agent_presence(prefix: &Prefix, agent: AgentId) -> Self {
        Self::AgentPresence { prefix: prefix.clone(), agent }
    }
    #[must_use]
    pub fn coordinator_presence(prefix: &Prefix) -> Self {
        Self::CoordinatorPresence { prefix: prefix.clone() }
    }

    /// The deployment prefix the key lives under.
    #[must_use]
    pub fn prefix(&self) -> &Prefix {
        match self {
            Self::State { prefix, .. }
            | Self::Beacon { prefix, .. }
            | Self::Assignment { prefix, .. }
            | Self::Ack { prefix, .. }
            | Self::History { prefix, .. }
            | Self::AgentEvent { prefix, .. }
            | Self::Current { prefix, .. }
            | Self::Clock { prefix }
            | Self::Event { prefix }
            | Self::Command { prefix }
            | Self::Journal { prefix }
            | Self::AgentPresence { prefix, .. }
            | Self::EStop { prefix }
            | Self::CoordinatorPresence { prefix } => prefix,
        }
    }

    /// The agent the key is about, if any.
    #[must_use]
    pub fn agent(&self) -> Option<AgentId> {
        match self {
            Self::State { agent, .. }
            | Self::Beacon { agent, .. }
            | Self::Assignment { agent, .. }
            | Self::Ack { agent, .. }
            | Self::History { agent, .. }
            | Self::AgentEvent { agent, .. }
            | Self::Current { agent, .. }
            | Self::AgentPresence { agent, .. } => Some(*agent),
            Self::Clock { .. }
            | Self::Event { .. }
            | Self::Command { .. }
            | Self::Journal { .. }
            | Self::EStop { .. }
            | Self::CoordinatorPresence { .. } => None,
        }
    }

    #[cfg(feature = "session")]
    /// The key as a zenoh key expression. Never fails for keys built from validated ids; the
    /// error exists so that a bug here is reported instead of panicking.
    pub fn to_keyexpr(&self) -> Result<KeyExpr<'static>, KeyError> {
        to_keyexpr(self.to_string())
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let p = self.prefix();
        match self {
            Self::State { agent, .. } => write!(f, "{ROOT}/{p}/agent/{agent}/state"),
            Self::Beacon { agent, .. } => write!(f, "{ROOT}/{p}/agent/{agent}/beacon"),
            Self::Assignment { agent, .. } => write!(f, "{ROOT}/{p}/agent/{agent}/assignment"),
            Self::Ack { agent, .. } => write!(f, "{ROOT}/{p}/agent/{agent}/ack"),
            Self::History { agent, .. } => write!(f, "{ROOT}/{p}/agent/{agent}/history"),
            Self::AgentEvent { agent, .. } => write!(f, "{ROOT}/{p}/agent/{agent}/event"),
            Self::Current { agent, .. } => write!(f, "{ROOT}/{p}/agent/{agent}/current"),
            Self::Clock { .. } => write!(f, "{ROOT}/{p}/clock"),
            Self::Event { .. } => write!(f, "{ROOT}/{p}/event"),
            Self::Command { .. } => write!(f, "{ROOT}/{p}/command"),
            Self::Journal { .. } => write!(f, "{ROOT}/{p}/journal"),
            Self::AgentPresence { agent, .. } => write!(f, "{ROOT}/{p}/presence/agent/{agent}"),
            Self::EStop { .. } => write!(f, "{ROOT}/{p}/estop"),
            Self::CoordinatorPresence { .. } => write!(f, "{ROOT}/{p}/presence/coordinator"),
        }
    }
}

/// The segments after `swarm/{prefix}/` of every concrete key, and whether the key names an
/// agent (its id is the segment `agent/{id}` or `presence/agent/{id}` ends with or holds).
/// One table for [`Key::from_str`] and [`Key::agent_of`], so that the two never disagree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Shape {
    State,
    Beacon,
    Assignment,
    Ack,
    History,
    AgentEvent,
    Current,
    Clock,
    Event,
    Command,
    Journal,
    AgentPresence,
    EStop,
    CoordinatorPresence,
}

/// The most segments a key has (`swarm/{prefix}/agent/{id}/state`).
const MAX_SEGMENTS: usize = 5;

/// `key` split at `/` into its prefix, shape and agent id text, without allocating (this runs
/// for every sample received): `Err(None)` without the root and a prefix, `Err(Some(prefix))`
/// when the segments after the prefix match no key.
fn classify(key: &str) -> Result<(&str, Shape, Option<&str>), Option<&str>> {
    let mut segments = [""; MAX_SEGMENTS];
    let (mut n, mut longer) = (0, false);
    for segment in key.split('/') {
        if n == MAX_SEGMENTS {
            longer = true;
            break;
        }
        segments[n] = segment;
        n += 1;
    }
    let [root, prefix, rest @ ..] = &segments[..n] else {
        return Err(None);
    };
    if *root != ROOT {
        return Err(None);
    }
    if longer {
        return Err(Some(*prefix));
    }
    Ok(match rest {
        ["agent", id, "state"] => (*prefix, Shape::State, Some(*id)),
        ["agent", id, "beacon"] => (*prefix, Shape::Beacon, Some(*id)),
        ["agent", id, "assignment"] => (*prefix, Shape::Assignment, Some(*id)),
        ["agent", id, "ack"] => (*prefix, Shape::Ack, Some(*id)),
        ["agent", id, "history"] => (*prefix, Shape::History, Some(*id)),
        ["agent", id, "event"] => (*prefix, Shape::AgentEvent, Some(*id)),
        ["agent", id, "current"] => (*prefix, Shape::Current, Some(*id)),
        ["clock"] => (*prefix, Shape::Clock, None),
        ["event"] => (*prefix, Shape::Event, None),
        ["command"] => (*prefix, Shape::Command, None),
        ["journal"] => (*prefix, Shape::Journal, None),
        ["presence", "agent", id] => (*prefix, Shape::AgentPresence, Some(*id)),
        ["estop"] => (*prefix, Shape::EStop, None),
        ["presence", "coordinator"] => (*prefix, Shape::CoordinatorPresence, None),
        _ => return Err(Some(*prefix)),
    })
}

impl Key {
    /// The agent `key` names when it is a key of the protocol that names one: exactly
    /// `key.parse::<Key>().ok().and_then(|k| k.agent())`, without building the key (no
    /// allocation; receivers check every sample's key against its payload's agent).
    #[must_use]
    pub fn agent_of(key: &str) -> Option<AgentId> {
        let (prefix, _, id) = classify(key).ok()?;
        Prefix::is_valid(prefix).then_some(())?;
        id?.parse().ok()
    }
}

impl FromStr for Key {
    type Err = KeyError;

    /// Parses exactly the strings [`Display`](fmt::Display) writes (what a received sample's
    /// key expression reads as).
    fn from_str(key: &str) -> Result<Self, Self::Err> {
        let unknown = || KeyError::Unknown { key: key.to_owned() };
        let id_error = |source| KeyError::Id { key: key.to_owned(), source };
        // The prefix is validated before the shape is looked at (a bad prefix is an id error
        // whatever follows it).
        let (prefix, shape, id) = match classify(key) {
            Ok(parts) => parts,
            Err(Some(prefix)) => {
                Prefix::new(prefix).map_err(id_error)?;
                return Err(unknown());
            }
            Err(None) => return Err(unknown()),
        };
        let prefix = Prefix::new(prefix).map_err(id_error)?;
        let agent = || id.unwrap_or_default().parse::<AgentId>().map_err(id_error);
        Ok(match shape {
            Shape::State => Self::State { prefix, agent: agent()? },
            Shape::Beacon => Self::Beacon { prefix, agent: agent()? },
            Shape::Assignment => Self::Assignment { prefix, agent: agent()? },
            Shape::Ack => Self::Ack { prefix, agent: agent()? },
            Shape::History => Self::History { prefix, agent: agent()? },
            Shape::AgentEvent => Self::AgentEvent { prefix, agent: agent()? },
            Shape::Current => Self::Current { prefix, agent: agent()? },
            Shape::Clock => Self::Clock { prefix },
            Shape::Event => Self::Event { prefix },
            Shape::Command => Self::Command { prefix },
            Shape::Journal => Self::Journal { prefix },
            Shape::AgentPresence => Self::AgentPresence { prefix, agent: agent()? },
            Shape::EStop => Self::EStop { prefix },
            Shape::CoordinatorPresence => Self::CoordinatorPresence { prefix },
        })
    }
}

#[cfg(feature = "session")]
impl TryFrom<&Key> for KeyExpr<'static> {
    type Error = KeyError;
    fn try_from(key: &Key) -> Result<Self, Self::Error> {
        key.to_keyexpr()
    }
}

/// A wildcard key expression to subscribe with (or to query liveliness with).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Pattern {
    /// `swarm/{prefix}/agent/*/state`: every agent's state under one prefix.
    States { prefix: Prefix },
    /// `swarm/{prefix}/agent/*/beacon`: every agent's beacon under one prefix (the agents'
    /// separation check).
    Beacons { prefix: Prefix },
    /// `swarm/{prefix}/agent/*/ack`: every agent's tick acknowledgement under one prefix.
    Acks { prefix: Prefix },
    /// `swarm/{prefix}/agent/*/assignment`: every agent's assignment under one prefix (a run
    /// recorder, `tests/src/bin/lab-recorder.rs`).
    Assignments { prefix: Prefix },
    /// `swarm/{prefix}/agent/*/event`: every agent's own events under one prefix.
    AgentEvents { prefix: Prefix },
    /// `swarm/{prefix}/**/event`: every event of the prefix, the coordinator's
    /// ([`Key::Event`]) and the agents' ([`Key::AgentEvent`]).
    Events { prefix: Prefix },
    /// `swarm/{prefix}/presence/agent/*`: every agent's liveliness token under one prefix.
    AgentPresence { prefix: Prefix },
    /// `swarm/{prefix}/presence/**`: agents' and the coordinator's liveliness tokens.
    AllPresence { prefix: Prefix },
    /// `swarm/*/agent/*/state`: every agent's state under every prefix (monitoring).
    StatesEverywhere,
    /// `swarm/{prefix}/**`: every key under one prefix (recorders).
    Everything { prefix: Prefix },
}

impl Pattern {
    /// Whether `key` is one of the keys the pattern covers. Agrees with zenoh's intersection
    /// of the two key expressions (tested).
    #[must_use]
    pub fn matches(&self, key: &Key) -> bool {
        match (self, key) {
            (Self::States { prefix }, Key::State { prefix: p, .. })
            | (Self::Beacons { prefix }, Key::Beacon { prefix: p, .. })
            | (Self::Acks { prefix }, Key::Ack { prefix: p, .. })
            | (Self::Assignments { prefix }, Key::Assignment { prefix: p, .. })
            | (Self::AgentEvents { prefix }, Key::AgentEvent { prefix: p, .. })
            | (Self::Events { prefix }, Key::AgentEvent { prefix: p, .. })
            | (Self::Events { prefix }, Key::Event { prefix: p })
            | (Self::AgentPresence { prefix }, Key::AgentPresence { prefix: p, .. })
            | (Self::AllPresence { prefix }, Key::AgentPresence { prefix: p, .. })
            | (Self::AllPresence { prefix }, Key::CoordinatorPresence { prefix: p }) => p == prefix,
            (Self::StatesEverywhere, Key::State { .. }) => true,
            (Self::Everything { prefix }, key) => key.prefix() == prefix,
            _ => false,
        }
    }

    #[cfg(feature = "session")]
    /// The pattern as a zenoh key expression; see [`Key::to_keyexpr`] about the error.
    pub fn to_keyexpr(&self) -> Result<KeyExpr<'static>, KeyError> {
        to_keyexpr(self.to_string())
    }
}

impl fmt::Display for Pattern {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::States { prefix } => write!(f, "{ROOT}/{prefix}/agent/*/state"),
            Self::Beacons { prefix } => write!(f, "{ROOT}/{prefix}/agent/*/beacon"),
            Self::Acks { prefix } => write!(f, "{ROOT}/{prefix}/agent/*/ack"),
            Self::Assignments { prefix } => write!(f, "{ROOT}/{prefix}/agent/*/assignment"),
            Self::AgentEvents { prefix } => write!(f, "{ROOT}/{prefix}/agent/*/event"),
            Self::Events { prefix } => write!(f, "{ROOT}/{prefix}/**/event"),
            Self::AgentPresence { prefix } => write!(f, "{ROOT}/{prefix}/presence/agent/*"),
            Self::AllPresence { prefix } => write!(f, "{ROOT}/{prefix}/presence/**"),
            Self::StatesEverywhere => write!(f, "{ROOT}/*/agent/*/state"),
            Self::Everything { prefix } => write!(f, "{ROOT}/{prefix}/**"),
        }
    }
}

#[cfg(feature = "session")]
impl TryFrom<&Pattern> for KeyExpr<'static> {
    type Error = KeyError;
    fn try_from(pattern: &Pattern) -> Result<Self, Self::Error> {
        pattern.to_keyexpr()
    }
}

#[cfg(feature = "session")]
fn to_keyexpr(key: String) -> Result<KeyExpr<'static>, KeyError> {
    KeyExpr::try_from(key.clone()).map_err(|e| KeyError::Zenoh { key, reason: e.to_string() })
}

#[cfg(all(test, feature = "session"))]
mod tests;
