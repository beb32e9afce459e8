//! The wire protocol of the swarm: every Zenoh key expression and every message, typed, with
//! one encode/decode entry point. Depends on no other workspace crate (plain `f64` arrays; the
//! optional feature `control` adds `From` between [`Geometry`] and the flight core's), so
//! outside clients can follow it from `WIRE.md` alone.
//!
//! # Layout
//! - [`ids`]: validated newtypes [`AgentId`] and [`Prefix`] (the deployment namespace).
//! - [`keys`]: [`Key`] (concrete keys: build, print, parse) and [`Pattern`] (wildcards), both
//!   convertible to a zenoh `KeyExpr`.
//! - [`codec`]: [`SCHEMA_VERSION`], [`encode`], [`decode`], [`DecodeError`], the sealed
//!   [`WireMessage`] trait.
//! - [`stats`]: [`DecodeStats`], the per-kind decode-failure counters every receiver bumps.
//! - [`bounds`]: the documented bound of every number that enters from outside, the
//!   [`bounds::Bounded`] check of each message and the key-id check.
//! - `strategies` (feature `strategies`): proptest strategies over the wire types.
//! - [`session`] (feature `session`, default): zenoh configurations (client, router; multicast scouting and gossip off)
//!   and the command round trip [`session::request`].
//! - [`auth`] (feature `session`): [`auth::CommandKey`], the HMAC tag in the attachment of the
//!   coordinator's commands, which agents holding the key require.
//! - [`acl`] (feature `session`): the roles of a secure deployment, what each may do per key, and the zenoh
//!   `access_control` section generated from that one table.
//! - [`common`]: types shared by several directions ([`Role`], [`ClockMode`], [`Lifecycle`],
//!   [`Geometry`], [`WaypointReference`], [`Failsafe`] with [`Geofence`]).
//! - Messages, one module per direction of flow:
//!   - [`agent_to_all`]: [`AgentState`] (with [`Mode`], [`Health`]) and [`TickAck`].
//!   - [`coordinator_to_agent`]: [`Assignment`] (with [`ControllerSpec`]) and [`ClockTick`].
//!   - [`coordinator_to_all`]: [`Event`] and [`EventKind`].
//!   - [`client_to_agent`]: [`EStop`] (with [`EStopAction`]), straight to the agents.
//!   - [`client_to_coordinator`]: [`MissionRequest`] / [`MissionReply`] on the command
//!     queryable.
//! - [`launch`]: the command lines that put `coordinator`, `agent` and `web` on a prefix and
//!   an endpoint (the demo's and the tests').
//! - [`campaign`]: campaign farming, its keys and [`campaign::CampaignTask`] /
//!   [`campaign::CampaignResult`] on each worker's queryable.
//!
//! Without the default feature `session` the crate has no zenoh dependency (keys are text
//! only): what the fuzz targets build.
//!
//! Payload = `[SCHEMA_VERSION, postcard body...]`. A payload that does not decode is counted
//! ([`DecodeStats`]) and logged, never a crash. Units are SI and in the field names.
//!
//! ```
//! use wire::{decode, encode, AgentId, TickAck};
//!
//! let ack = TickAck { mission: 1, agent: AgentId(2), step: 3 };
//! let bytes = encode(&ack);
//! assert_eq!(bytes, [wire::SCHEMA_VERSION, 1, 2, 3]);
//! assert_eq!(decode::<TickAck>(&bytes), Ok(ack));
//! ```

#[cfg(feature = "session")]
pub mod acl;
pub mod agent_to_all;
#[cfg(feature = "session")]
pub mod auth;
pub mod bounds;
pub mod campaign;
pub mod client_to_agent;
pub mod client_to_coordinator;
pub mod codec;
pub mod common;
pub mod coordinator_to_agent;
pub mod coordinator_to_all;
pub mod ids;
pub mod keys;
pub mod launch;
#[cfg(feature = "session")]
pub mod session;
pub mod stats;
#[cfg(any(test, feature = "strategies"))]
pub mod strategies;

#[cfg(test)]
mod golden_tests;
#[cfg(test)]
mod roundtrip_tests;
#[cfg(test)]
mod samples;

pub use agent_to_all::{AgentState, Health, Mode, TickAck, BEACON_PERIOD_S};
pub use bounds::{BoundError, Bounded};
pub use client_to_agent::{EStop, EStopAction};
pub use client_to_coordinator::{
    AgentStatus, FormationSpec, HinfGainSet, HinfWeights, IbsGainSet, MissionReply, MissionRequest,
    MissionSpec, StatusReport,
};
pub use codec::{decode, encode, DecodeError, WireMessage, SCHEMA_VERSION};
pub use common::{BreachAction, ClockMode, Failsafe, Geofence, Geometry, Lifecycle, Role, WaypointReference};
pub use coordinator_to_agent::Transition;
pub use coordinator_to_agent::{Assignment, ClockTick, ControllerSpec};
pub use coordinator_to_all::{CommandJournal, Event, EventKind, LandReason};
pub use ids::{AgentId, IdError, Prefix, PREFIX_MAX_LEN};
pub use keys::{Key, KeyError, Pattern};
pub use stats::{DecodeCounts, DecodeStats};
