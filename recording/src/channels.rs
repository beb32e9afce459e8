//! The channel model, independent of any library: a [`Schema`], a [`Channel`] (topic, message
//! encoding, schema) and a [`Message`] on it. The MCAP writer stores exactly these; a live
//! server (Foxglove WebSocket) advertises the same channels and sends the same bytes.
//!
//! Two kinds of channel:
//! - **raw**, one per key: the wire payload as received (`[version, postcard...]`), topic = the
//!   key (`swarm/{prefix}/agent/3/state`), message encoding [`raw_encoding`]
//!   (`x-swarm-wire-v3`), schema named `swarm.wire.v3.<Message>` whose text is that message's
//!   section of WIRE.md.
//! - **decoded**, JSON (encoding `json`, JSON Schema) that Foxglove shows without plugins:
//!   [`TF_TOPIC`] (`foxglove.FrameTransforms`: a frame `agent-{id}` per agent under
//!   [`WORLD_FRAME`]), the `foxglove.SceneUpdate` topics [`VEHICLES_TOPIC`], [`TARGETS_TOPIC`]
//!   and [`REFERENCE_TOPIC`], per agent [`telemetry_topic`] (`swarm.AgentTelemetry`), and
//!   [`EVENTS_TOPIC`] (`swarm.Event`).

use std::collections::BTreeMap;
use std::sync::Arc;

use wire::AgentId;

/// What a channel's bytes mean. `id` is unique within one [`crate::Decoder`] (and file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schema {
    pub id: u16,
    /// e.g. `foxglove.FrameTransforms`, `swarm.wire.v3.AgentState`.
    pub name: String,
    /// `jsonschema` for decoded channels, [`raw_encoding`] for raw ones.
    pub encoding: String,
    /// The schema text: a JSON Schema, or the WIRE.md section of a raw message.
    pub data: Vec<u8>,
}

/// A stream of messages on one topic. `id` is unique within one [`crate::Decoder`] (and file).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    pub id: u16,
    pub topic: String,
    /// `json` for decoded channels, [`raw_encoding`] for raw ones.
    pub message_encoding: String,
    pub schema: Arc<Schema>,
    /// e.g. `agent` = `3` on an agent's channels, `key` = the zenoh key on raw ones.
    pub metadata: BTreeMap<String, String>,
}

/// One message: MCAP's log time (receipt) and publish time (the sample's mission time).
#[derive(Debug, Clone, PartialEq)]
pub struct Message {
    pub channel: Arc<Channel>,
    /// Per channel, from 0, +1 per message.
    pub sequence: u32,
    /// When the sample was received, ns since the Unix epoch (offline: mission time).
    pub log_time_ns: u64,
    /// The sample's mission time in ns (receipt time for messages that carry none).
    pub publish_time_ns: u64,
    pub data: Vec<u8>,
}

/// The fixed frame every agent's frame hangs under.
pub const WORLD_FRAME: &str = "world";
/// `foxglove.FrameTransforms`: `world` -> `agent-{id}` per state.
pub const TF_TOPIC: &str = "/tf";
/// `foxglove.SceneUpdate`: a marker per vehicle (coloured by role, in its own frame).
pub const VEHICLES_TOPIC: &str = "/scene/vehicles";
/// `foxglove.SceneUpdate`: each follower's target point `p_Fd`.
pub const TARGETS_TOPIC: &str = "/scene/targets";
/// `foxglove.SceneUpdate`: the leader's reference path of the mission.
pub const REFERENCE_TOPIC: &str = "/scene/reference";
/// `swarm.Event`: every event, readable.
pub const EVENTS_TOPIC: &str = "/events";

/// The per-agent `swarm.AgentTelemetry` topic, `/agent/{id}/telemetry`.
#[must_use]
pub fn telemetry_topic(agent: AgentId) -> String {
    format!("/agent/{agent}/telemetry")
}

/// An agent's frame, `agent-{id}`.
#[must_use]
pub fn agent_frame(agent: AgentId) -> String {
    format!("agent-{agent}")
}

/// The message (and schema) encoding of raw channels: `x-swarm-wire-v{SCHEMA_VERSION}`.
#[must_use]
pub fn raw_encoding() -> String {
    format!("x-swarm-wire-v{}", wire::SCHEMA_VERSION)
}

/// The encoding of decoded messages.
pub const JSON: &str = "json";
/// The schema encoding of decoded channels.
pub const JSON_SCHEMA: &str = "jsonschema";
