//! The subset of the Foxglove WebSocket protocol v1 (subprotocol [`SUBPROTOCOL`]) this server
//! speaks, without I/O: what the server sends (`serverInfo`, `advertise`, `status`, binary
//! `messageData`), what it understands from a client (`subscribe`, `unsubscribe`), and one
//! client's subscriptions, bounded. Everything else a client may send (client publishing,
//! parameters, services) is answered with a warning status: the server announces no
//! capability for it.
//!
//! Spec: foxglove/ws-protocol `docs/spec.md`. Text messages are JSON objects with an `op`;
//! binary messages start with a one-byte opcode, integers little-endian.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// The WebSocket subprotocol a client must offer.
pub const SUBPROTOCOL: &str = "foxglove.websocket.v1";
/// Opcode of a server's binary `messageData`.
pub const OP_MESSAGE_DATA: u8 = 1;
/// Bytes of a `messageData` before the payload: opcode, subscription id (u32), log time (u64).
pub const MESSAGE_DATA_HEADER: usize = 1 + 4 + 8;
/// Subscriptions one client may hold at once (every channel of the largest swarm fits).
pub const MAX_SUBSCRIPTIONS: usize = 4096;
/// Largest text message accepted from a client (bytes): a subscribe to every channel fits.
pub const MAX_CLIENT_MESSAGE_BYTES: usize = 256 * 1024;

/// A channel as advertised: what a client needs to decode its messages.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
#[serde(rename_all = "camelCase")]
pub struct ChannelSpec {
    pub topic: String,
    /// Message encoding, e.g. `json`.
    pub encoding: String,
    pub schema_name: String,
    /// The schema text (a JSON Schema for `json` channels).
    pub schema: String,
    /// Set when the schema's encoding is not implied by `encoding` (e.g. `jsonschema`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub schema_encoding: Option<String>,
}

#[derive(Serialize)]
#[serde(rename_all = "camelCase")]
struct Advertised<'a> {
    id: u32,
    #[serde(flatten)]
    spec: &'a ChannelSpec,
}

/// The `serverInfo` every client gets first. No capabilities: this server only publishes.
#[must_use]
pub fn server_info(name: &str, session_id: &str) -> String {
    serde_json::json!({
        "op": "serverInfo",
        "name": name,
        "capabilities": [],
        "metadata": {},
        "sessionId": session_id,
    })
    .to_string()
}

/// An `advertise` of `channels` (id, spec).
#[must_use]
pub fn advertise<'a>(channels: impl IntoIterator<Item = (u32, &'a ChannelSpec)>) -> String {
    let channels: Vec<Advertised<'_>> =
        channels.into_iter().map(|(id, spec)| Advertised { id, spec }).collect();
    serde_json::json!({ "op": "advertise", "channels": channels }).to_string()
}

/// Level of a `status` message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info = 0,
    Warning = 1,
    Error = 2,
}

/// A `status` message for the client to show or log.
#[must_use]
pub fn status(level: Level, message: &str) -> String {
    serde_json::json!({ "op": "status", "level": level as u8, "message": message }).to_string()
}

/// A binary `messageData`: opcode 1, subscription id, log time (ns since the Unix epoch), payload.
#[must_use]
pub fn message_data(subscription: u32, log_time_ns: u64, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(MESSAGE_DATA_HEADER + payload.len());
    out.push(OP_MESSAGE_DATA);
    out.extend_from_slice(&subscription.to_le_bytes());
    out.extend_from_slice(&log_time_ns.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "camelCase")]
pub struct Subscription {
    pub id: u32,
    pub channel_id: u32,
}

/// What a client asked for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ClientOp {
    Subscribe(Vec<Subscription>),
    Unsubscribe(Vec<u32>),
    /// A well-formed request for a capability this server does not announce.
    Unsupported(String),
}

/// Why a client's text message was not understood.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    #[error("not a JSON object with a string `op`: {0}")]
    Malformed(String),
    #[error("{0} lists more than {MAX_SUBSCRIPTIONS} entries")]
    TooMany(&'static str),
}

#[derive(Deserialize)]
#[serde(tag = "op", rename_all = "camelCase")]
enum Incoming {
    Subscribe {
        subscriptions: Vec<Subscription>,
    },
    Unsubscribe {
        #[serde(rename = "subscriptionIds")]
        subscription_ids: Vec<u32>,
    },
}

/// Parses one text message of a client.
pub fn parse_client(text: &str) -> Result<ClientOp, ProtocolError> {
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| ProtocolError::Malformed(e.to_string()))?;
    let Some(op) = value.get("op").and_then(serde_json::Value::as_str).map(str::to_owned) else {
        return Err(ProtocolError::Malformed("no string `op`".into()));
    };
    if op != "subscribe" && op != "unsubscribe" {
        return Ok(ClientOp::Unsupported(op));
    }
    match serde_json::from_value(value).map_err(|e| ProtocolError::Malformed(format!("{op}: {e}")))? {
        Incoming::Subscribe { subscriptions } if subscriptions.len() > MAX_SUBSCRIPTIONS => {
            Err(ProtocolError::TooMany("subscriptions"))
        }
        Incoming::Unsubscribe { subscription_ids } if subscription_ids.len() > MAX_SUBSCRIPTIONS => {
            Err(ProtocolError::TooMany("subscriptionIds"))
        }
        Incoming::Subscribe { subscriptions } => Ok(ClientOp::Subscribe(subscriptions)),
        Incoming::Unsubscribe { subscription_ids } => Ok(ClientOp::Unsubscribe(subscription_ids)),
    }
}

/// One client's subscriptions: at most one per channel, ids chosen by the client and unique
/// among its active subscriptions, at most [`MAX_SUBSCRIPTIONS`].
#[derive(Debug, Default)]
pub struct Subscriptions {
    by_channel: BTreeMap<u32, u32>,
    by_id: BTreeMap<u32, u32>,
}

impl Subscriptions {
    /// The subscription id for messages of `channel`, if subscribed.
    #[must_use]
    pub fn for_channel(&self, channel: u32) -> Option<u32> {
        self.by_channel.get(&channel).copied()
    }

    #[must_use]
    pub fn len(&self) -> usize {
        self.by_id.len()
    }

    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.by_id.is_empty()
    }

    /// Adds `subs` where allowed (`known` says whether a channel id was advertised); returns a
    /// warning for each one refused.
    pub fn subscribe(&mut self, subs: &[Subscription], known: impl Fn(u32) -> bool) -> Vec<String> {
        let mut refused = Vec::new();
        for s in subs {
            let why = if self.by_id.contains_key(&s.id) {
                Some("subscription id already in use")
            } else if self.by_channel.contains_key(&s.channel_id) {
                Some("channel already subscribed")
            } else if !known(s.channel_id) {
                Some("no such channel")
            } else if self.by_id.len() >= MAX_SUBSCRIPTIONS {
                Some("too many subscriptions")
            } else {
                None
            };
            match why {
                Some(why) => refused.push(format!("subscribe {} to channel {}: {why}", s.id, s.channel_id)),
                None => {
                    self.by_id.insert(s.id, s.channel_id);
                    self.by_channel.insert(s.channel_id, s.id);
                }
            }
        }
        refused
    }

    /// Removes the subscriptions `ids`; unknown ids are ignored (a client may race its own
    /// unsubscribe against a reconnect).
    pub fn unsubscribe(&mut self, ids: &[u32]) {
        for id in ids {
            if let Some(channel) = self.by_id.remove(id) {
                self.by_channel.remove(&channel);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(topic: &str) -> ChannelSpec {
        ChannelSpec {
            topic: topic.into(),
            encoding: "json".into(),
            schema_name: "foxglove.FrameTransforms".into(),
            schema: "{}".into(),
            schema_encoding: Some("jsonschema".into()),
        }
    }

    #[test]
    fn advertise_names_every_field_in_camel_case() {
        let text = advertise([(3, &spec("/tf"))]);
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["op"], "advertise");
        let c = &v["channels"][0];
        assert_eq!((c["id"].as_u64(), c["topic"].as_str()), (Some(3), Some("/tf")));
        assert_eq!(c["schemaName"], "foxglove.FrameTransforms");
        assert_eq!(c["schemaEncoding"], "jsonschema");
        assert_eq!(c["encoding"], "json");
    }

    #[test]
    fn message_data_is_opcode_subscription_time_payload_little_endian() {
        let m = message_data(0x0102_0304, 0x0a0b_0c0d_0e0f_1011, b"{}");
        assert_eq!(m[0], OP_MESSAGE_DATA);
        assert_eq!(&m[1..5], &[4, 3, 2, 1]);
        assert_eq!(&m[5..13], &[0x11, 0x10, 0x0f, 0x0e, 0x0d, 0x0c, 0x0b, 0x0a]);
        assert_eq!(&m[13..], b"{}");
    }

    #[test]
    fn clients_subscribe_and_unsubscribe_and_ask_for_nothing_else() {
        let sub = parse_client(r#"{"op":"subscribe","subscriptions":[{"id":0,"channelId":3}]}"#).unwrap();
        assert_eq!(sub, ClientOp::Subscribe(vec![Subscription { id: 0, channel_id: 3 }]));
        let unsub = parse_client(r#"{"op":"unsubscribe","subscriptionIds":[0,1]}"#).unwrap();
        assert_eq!(unsub, ClientOp::Unsubscribe(vec![0, 1]));
        assert_eq!(
            parse_client(r#"{"op":"getParameters"}"#).unwrap(),
            ClientOp::Unsupported("getParameters".into())
        );
        assert!(matches!(parse_client("[1]"), Err(ProtocolError::Malformed(_))));
        assert!(matches!(parse_client(r#"{"op":"subscribe"}"#), Err(ProtocolError::Malformed(_))));
        let many: Vec<String> =
            (0..=MAX_SUBSCRIPTIONS).map(|i| format!(r#"{{"id":{i},"channelId":{i}}}"#)).collect();
        let text = format!(r#"{{"op":"subscribe","subscriptions":[{}]}}"#, many.join(","));
        assert_eq!(parse_client(&text), Err(ProtocolError::TooMany("subscriptions")));
    }

    #[test]
    fn a_subscription_needs_a_fresh_id_a_free_channel_and_an_advertised_one() {
        let mut subs = Subscriptions::default();
        let s = |id, channel_id| Subscription { id, channel_id };
        let known = |c: u32| c < 10;
        assert!(subs.subscribe(&[s(0, 1), s(1, 2)], known).is_empty());
        let refused = subs.subscribe(&[s(0, 3), s(2, 1), s(3, 99)], known);
        assert_eq!(refused.len(), 3, "{refused:?}");
        assert_eq!((subs.for_channel(1), subs.for_channel(2), subs.for_channel(3)), (Some(0), Some(1), None));
        subs.unsubscribe(&[0, 42]);
        assert_eq!((subs.for_channel(1), subs.len()), (None, 1));
        assert!(subs.subscribe(&[s(0, 1)], known).is_empty(), "an id may be reused after unsubscribing");
    }
}
