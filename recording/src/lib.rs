//! Missions to MCAP and back. A pure library (no zenoh, no tokio): the processes around it
//! (`swarm record`, `swarm replay`, the web service, a Foxglove WebSocket server) move bytes
//! and clocks.
//!
//! # Layout
//! - [`channels`]: the channel model ([`Schema`], [`Channel`], [`Message`]) and the topics:
//!   one raw channel per key (the wire payload as is) and the decoded channels Foxglove shows
//!   without plugins.
//! - [`decode`]: [`Decoder`], a wire sample in, its messages out (log time = receipt, publish
//!   time = mission time); what a live server advertises and sends, and what files hold.
//! - [`record`]: [`McapRecorder`], a decoder feeding an MCAP writer.
//! - [`offline`]: [`offline::OfflineRecorder`], the offline runner's frames into the same
//!   decoded channels (`swarm sim --mcap`, `swarm reproduce --mcap`).
//! - [`mcap`]: the MCAP writer (zstd chunks, message indexes, summary with chunk indexes and
//!   statistics, summary offsets) and a linear reader (replay).
//! - `schemas`, `foxglove`: the JSON Schemas and the JSON message types of the decoded channels.
//!
//! ```
//! use recording::{mcap::{McapReader, WriterOptions}, DecoderConfig, McapRecorder};
//! use wire::{encode, AgentId, TickAck};
//!
//! let prefix = "demo".parse().unwrap();
//! let mut rec = McapRecorder::new(Vec::new(), prefix, DecoderConfig::default(), WriterOptions::default()).unwrap();
//! let ack = TickAck { mission: 1, agent: AgentId(2), step: 999 };
//! rec.sample("swarm/demo/agent/2/ack", &encode(&ack), 1_700_000_000_000_000_000).unwrap();
//! let file = rec.finish().unwrap();
//! let messages: Vec<_> = McapReader::new(&file[..]).unwrap().collect::<Result<_, _>>().unwrap();
//! assert_eq!(messages.len(), 1);
//! assert_eq!(messages[0].channel.topic, "swarm/demo/agent/2/ack");
//! assert_eq!(messages[0].data, encode(&ack));
//! ```
//!
//! # Why not the `mcap` crate (or the `foxglove` SDK)
//! Both were the lean paths, and both build here; but `mcap` 0.26 (which `foxglove` 0.30 also
//! uses) depends on `binrw`, whose derive macro turns on `proc-macro2`'s `span-locations`
//! feature. That feature changes `proc-macro2` for every proc macro of the workspace, so
//! adding either crate recompiles every derive (serde, tokio, zenoh's own macros) and zenoh
//! itself, and a narrower build (`cargo test -p wire`) would compile them all once more
//! without it (`tests/tests/feature_sets.rs`). The `foxglove` SDK further brings `prost` and
//! a second `tungstenite`. The subset of MCAP a recorder needs (about 400 lines here, checked
//! by the Python `mcap` reader in `tests/tests/recording.rs`) costs less than that. Chunks
//! are written by C zstd (the `zstd` crate: ruzstd's encoder missed the recorder's CPU and size
//! targets) and read by `ruzstd` (pure Rust, for files from anywhere): `mcap/zstd.rs`;
//! `crc32fast` is the copy zenoh already builds. The Foxglove message schemas are
//! JSON Schemas with encoding `json`, so Foxglove needs no plugin and no protobuf.

pub mod channels;
pub mod decode;
mod foxglove;
pub mod mcap;
pub mod offline;
pub mod record;
mod schemas;

pub use channels::{Channel, Message, Schema};
pub use decode::{Decoder, DecoderConfig, Refused};
pub use record::McapRecorder;
pub use schemas::RawKind;
