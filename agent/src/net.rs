//! The thin zenoh adapter around the stepping thread: subscriptions that feed it (callbacks
//! forward decoded messages in arrival order), the liveliness token, and the publisher task
//! that drains the outbox.

use std::future::Future;
use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::time::Instant;

use tokio::sync::mpsc::Receiver;
use wire::keys::Key;
use wire::{AgentId, AgentState, Assignment, ClockTick, DecodeStats, Event, EventKind, Prefix};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::Session;

use crate::link::{LeaderSlot, Outgoing};
use crate::stepper::Command;
use crate::AgentError;

fn z(e: zenoh::Error) -> AgentError {
    AgentError::Zenoh(e.to_string())
}

/// Declares the subscribers that feed `commands`. They live as long as the returned handles.
pub async fn command_subscribers(session: &Session, prefix: &Prefix, id: AgentId, commands: &Sender<Command>, decode: &Arc<DecodeStats>) -> Result<Vec<Subscriber<()>>, AgentError> {
    let mut subs = Vec::new();
    let (tx, stats) = (commands.clone(), decode.clone());
    let key = Key::assignment(prefix, id);
    subs.push(
        session
            .declare_subscriber(key.to_keyexpr()?)
            .callback(move |s| {
                if let Some(a) = stats.decode::<Assignment>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                    let _ = tx.send(Command::Assign(Box::new(a)));
                }
            })
            .await
            .map_err(z)?,
    );
    let (tx, stats) = (commands.clone(), decode.clone());
    subs.push(
        session
            .declare_subscriber(Key::clock(prefix).to_keyexpr()?)
            .callback(move |s| {
                if let Some(t) = stats.decode::<ClockTick>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                    let _ = tx.send(Command::Tick(t));
                }
            })
            .await
            .map_err(z)?,
    );
    let (tx, stats) = (commands.clone(), decode.clone());
    subs.push(
        session
            .declare_subscriber(Key::event(prefix).to_keyexpr()?)
            .callback(move |s| {
                if let Some(Event { mission, kind: EventKind::MissionState(state), .. }) = stats.decode::<Event>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                    let _ = tx.send(Command::Lifecycle { mission, state });
                }
            })
            .await
            .map_err(z)?,
    );
    Ok(subs)
}

/// Subscribes to `leader`'s state, writing every decoded sample into `slot` (latest only).
pub async fn follow(session: &Session, prefix: &Prefix, leader: AgentId, slot: &Arc<LeaderSlot>, decode: &Arc<DecodeStats>) -> Result<Subscriber<()>, AgentError> {
    let (slot, stats) = (slot.clone(), decode.clone());
    session
        .declare_subscriber(Key::state(prefix, leader).to_keyexpr()?)
        .callback(move |s| {
            if let Some(state) = stats.decode::<AgentState>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                slot.offer(&state, Instant::now());
            }
        })
        .await
        .map_err(z)
}

/// The agent's publishers, express to skip batching delay. Acks and events are reliable and
/// block under congestion (lockstep must not lose an ack; the outbox in front absorbs the
/// wait). States drop under congestion instead: with `Block`, one subscriber whose link is dead
/// stalls the router's forwarding of every state for up to zenoh's `wait_before_close` (5 s),
/// which held the healthy followers of the network-namespace test for seconds. A state is
/// superseded by the next one anyway, and a healthy link never fills its queue.
pub struct Publishers {
    state: Publisher<'static>,
    ack: Publisher<'static>,
    event: Publisher<'static>,
}

impl Publishers {
    pub async fn declare(session: &Session, prefix: &Prefix, id: AgentId) -> Result<Self, AgentError> {
        let declare = |key: Key, congestion: CongestionControl| async move {
            session.declare_publisher(key.to_keyexpr()?).congestion_control(congestion).express(true).await.map_err(z)
        };
        Ok(Self {
            state: declare(Key::state(prefix, id), CongestionControl::Drop).await?,
            ack: declare(Key::ack(prefix, id), CongestionControl::Block).await?,
            event: declare(Key::event(prefix), CongestionControl::Block).await?,
        })
    }
}

/// Drains the outbox until it closes or `shutdown` resolves.
pub async fn publish_loop(session: &Session, prefix: &Prefix, pubs: Publishers, mut outbox: Receiver<Outgoing>, slot: Arc<LeaderSlot>, decode: Arc<DecodeStats>, shutdown: impl Future<Output = ()>) -> Result<(), AgentError> {
    tokio::pin!(shutdown);
    let mut leader: Option<Subscriber<()>> = None;
    loop {
        let msg = tokio::select! {
            () = &mut shutdown => return Ok(()),
            msg = outbox.recv() => match msg { Some(m) => m, None => return Ok(()) },
        };
        let put = match msg {
            Outgoing::State(s) => pubs.state.put(wire::encode(&*s)).await,
            Outgoing::Ack(a) => pubs.ack.put(wire::encode(&a)).await,
            Outgoing::Event(e) => pubs.event.put(wire::encode(&e)).await,
            Outgoing::Follow(who) => {
                if let Some(old) = leader.take() {
                    old.undeclare().await.map_err(z)?;
                }
                if let Some(id) = who {
                    leader = Some(follow(session, prefix, id, &slot, &decode).await?);
                }
                Ok(())
            }
        };
        if let Err(error) = put {
            tracing::warn!(%error, "publication failed");
        }
    }
}
