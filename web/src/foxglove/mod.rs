//! Live Foxglove: a Foxglove WebSocket server (protocol v1, [`protocol`]) publishing the
//! swarm's decoded channels, so Foxglove connected to `ws://HOST:8765` shows the mission in
//! 3-D as it flies. [`server`] is the tokio shell: the publisher, the accept loop and one task
//! per client.

#[cfg(feature = "session")]
pub mod feed;
pub mod protocol;
pub mod server;

pub use protocol::{ChannelSpec, SUBPROTOCOL};
pub use server::{live, serve, LiveHandle, Publisher};
