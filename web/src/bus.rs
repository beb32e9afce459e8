//! Everything Zenoh (sessions come from [`wire::session`]): the command link to the
//! coordinator's queryable, and the pump that turns state, event and presence samples into [`telemetry::Input`]s.
//!
//! Handlers never touch Zenoh directly: they hold a [`CommandLink`], which tests replace with
//! a recording fake, so "nothing is sent before validation passes" is checkable.

use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

use wire::{AgentId, EStop, MissionReply, MissionRequest};
#[cfg(feature = "session")]
pub use zenoh_side::{pump, ZenohLink};

/// Why a command did not get an answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LinkError {
    #[error("no reply within {0:?} (is the coordinator running on this prefix?)")]
    NoReply(Duration),
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("undecodable reply: {0}")]
    Decode(String),
}

/// A future answering one command.
pub type ReplyFuture<'a> = Pin<Box<dyn Future<Output = Result<MissionReply, LinkError>> + Send + 'a>>;

/// A future publishing one e-stop until it is acknowledged: the agents that did not acknowledge
/// it in time (none: every agent did).
pub type EStopFuture<'a> = Pin<Box<dyn Future<Output = Result<Vec<AgentId>, LinkError>> + Send + 'a>>;

/// Sends a [`MissionRequest`] to the coordinator and waits for its [`MissionReply`]; publishes
/// e-stops straight to the agents.
pub trait CommandLink: Send + Sync + 'static {
    fn request(&self, request: MissionRequest) -> ReplyFuture<'_>;

    /// Publishes on `swarm/{prefix}/estop`, again and again until every agent it is for shows
    /// in its state that it no longer flies, or the link's timeout has passed (the CLI's
    /// `wire::session::estop_until_acknowledged`). A link that cannot (a test fake) says so.
    fn estop(&self, estop: EStop) -> EStopFuture<'_> {
        drop(estop);
        Box::pin(async { Err(LinkError::Zenoh("this link cannot publish e-stops".into())) })
    }
}

/// The Zenoh side (feature `session`): without it the crate builds without zenoh, for the fuzz
/// targets of the REST body parsers.
#[cfg(feature = "session")]
mod zenoh_side {
    use std::sync::Arc;
    use std::time::{Duration, Instant};

    use tokio::sync::mpsc;
    use wire::keys::{Key, Pattern};
    use wire::session::SessionError;
    use wire::{AgentState, DecodeStats, EStop, Event, MissionRequest, Prefix};
    use zenoh::sample::SampleKind;
    use zenoh::Session;

    use super::{CommandLink, EStopFuture, LinkError, ReplyFuture};
    use crate::telemetry::Input;

    /// The command link over a zenoh session.
    pub struct ZenohLink {
        session: Session,
        prefix: Prefix,
        /// How long to wait for the coordinator's reply, retrying unanswered attempts; and for
        /// the agents to acknowledge an e-stop, re-publishing it.
        timeout: Duration,
    }

    impl ZenohLink {
        #[must_use]
        pub fn new(session: Session, prefix: Prefix, timeout: Duration) -> Self {
            Self { session, prefix, timeout }
        }
    }

    impl CommandLink for ZenohLink {
        fn request(&self, request: MissionRequest) -> ReplyFuture<'_> {
            Box::pin(async move {
                let retry = wire::session::Retry::within(self.timeout);
                wire::session::request_until_answered(&self.session, &self.prefix, &request, retry)
                    .await
                    .map_err(|e| match e {
                        SessionError::NoReply { .. } => LinkError::NoReply(self.timeout),
                        SessionError::BadReply => LinkError::Decode(e.to_string()),
                        other => LinkError::Zenoh(other.to_string()),
                    })
            })
        }

        fn estop(&self, estop: EStop) -> EStopFuture<'_> {
            Box::pin(async move {
                wire::session::estop_until_acknowledged(&self.session, &self.prefix, &estop, self.timeout)
                    .await
                    .map_err(|e| LinkError::Zenoh(e.to_string()))
            })
        }
    }

    /// Subscribes to every agent's state, the coordinator's events and the agents' presence
    /// tokens under `prefix`, and forwards them, decoded, to the telemetry task until the
    /// channel closes. Undecodable, out-of-bounds payloads and states sent under another
    /// agent's key are counted in `stats` and dropped.
    pub async fn pump(
        session: Session,
        prefix: Prefix,
        tx: mpsc::Sender<Input>,
        stats: Arc<DecodeStats>,
    ) -> Result<(), zenoh::Error> {
        let states_ke = Pattern::States { prefix: prefix.clone() }.to_keyexpr()?;
        let event_ke = Pattern::Events { prefix: prefix.clone() }.to_keyexpr()?;
        let presence_ke = Pattern::AgentPresence { prefix: prefix.clone() }.to_keyexpr()?;
        let states = session.declare_subscriber(states_ke).await?;
        let events = session.declare_subscriber(event_ke).await?;
        let presence = session.liveliness().declare_subscriber(presence_ke).history(true).await?;
        loop {
            let input = tokio::select! {
                s = states.recv_async() => {
                    let Ok(s) = s else { break };
                    let Some(state) = stats.accept::<AgentState>(s.key_expr().as_str(), &s.payload().to_bytes()) else { continue };
                    Input::State(Box::new(state), Instant::now())
                }
                s = events.recv_async() => {
                    let Ok(s) = s else { break };
                    let Some(event) = stats.accept::<Event>(s.key_expr().as_str(), &s.payload().to_bytes()) else { continue };
                    Input::Event(event)
                }
                s = presence.recv_async() => {
                    let Ok(s) = s else { break };
                    let Ok(key) = s.key_expr().as_str().parse::<Key>() else { continue };
                    let Some(agent) = key.agent() else { continue };
                    Input::Presence { agent, present: s.kind() == SampleKind::Put }
                }
            };
            if tx.send(input).await.is_err() {
                break;
            }
        }
        Ok(())
    }
}
