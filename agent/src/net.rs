//! The thin zenoh adapter around the stepping thread: subscriptions that feed it (callbacks
//! forward decoded messages in arrival order and interrupt a lockstep wait), the liveliness
//! token, and [`Link`], the [`Sink`] that publishes straight from the stepping thread.
//!
//! Publishing from the stepping thread with zenoh's synchronous API (`Wait`) skips a queue and
//! a task wake-up per message: a realtime state is one express `put` that zenoh drops rather
//! than waits when the link is congested, so it never blocks the control loop. With `Block`,
//! one subscriber whose link is dead stalls the router's forwarding of every state for up to
//! zenoh's `wait_before_close` (5 s), which held the healthy followers of the network-namespace
//! test for seconds; a state is superseded by the next one anyway. Lockstep states must not be
//! lost (a follower would wait for them), so they block under congestion instead and are not
//! express: zenoh batches the many states of one tick window into few writes, and the express
//! ack that ends the window flushes them.

use std::sync::mpsc::Sender;
use std::sync::Arc;
use std::time::Instant;

use wire::keys::Key;
use wire::{AgentId, AgentState, Assignment, ClockTick, DecodeStats, Event, EventKind, Prefix};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::{Session, Wait};

use crate::link::{Following, LeaderSlot, Outgoing, Sink};
use crate::stepper::Command;
use crate::AgentError;

fn z(e: zenoh::Error) -> AgentError {
    AgentError::Zenoh(e.to_string())
}

/// Hands a command to the stepping thread and wakes it if it waits for a leader sample.
#[derive(Clone)]
struct Mailbox {
    tx: Sender<Command>,
    slot: Arc<LeaderSlot>,
}

impl Mailbox {
    fn post(&self, cmd: Command) {
        let _ = self.tx.send(cmd);
        self.slot.interrupt();
    }
}

/// Declares the subscribers that feed `commands`. They live as long as the returned handles.
pub async fn command_subscribers(session: &Session, prefix: &Prefix, id: AgentId, commands: &Sender<Command>, slot: &Arc<LeaderSlot>, decode: &Arc<DecodeStats>) -> Result<Vec<Subscriber<()>>, AgentError> {
    let mailbox = Mailbox { tx: commands.clone(), slot: slot.clone() };
    let mut subs = Vec::new();
    let (mb, stats) = (mailbox.clone(), decode.clone());
    subs.push(
        session
            .declare_subscriber(Key::assignment(prefix, id).to_keyexpr()?)
            .callback(move |s| {
                if let Some(a) = stats.decode::<Assignment>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                    mb.post(Command::Assign(Box::new(a)));
                }
            })
            .await
            .map_err(z)?,
    );
    let (mb, stats) = (mailbox.clone(), decode.clone());
    subs.push(
        session
            .declare_subscriber(Key::clock(prefix).to_keyexpr()?)
            .callback(move |s| {
                if let Some(t) = stats.decode::<ClockTick>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                    mb.post(Command::Tick(t));
                }
            })
            .await
            .map_err(z)?,
    );
    let (mb, stats) = (mailbox, decode.clone());
    subs.push(
        session
            .declare_subscriber(Key::event(prefix).to_keyexpr()?)
            .callback(move |s| {
                if let Some(Event { mission, kind: EventKind::MissionState(state), .. }) = stats.decode::<Event>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                    mb.post(Command::Lifecycle { mission, state });
                }
            })
            .await
            .map_err(z)?,
    );
    Ok(subs)
}

/// The subscription that writes `leader`'s decoded states into `slot`.
fn follow(session: &Session, prefix: &Prefix, leader: AgentId, slot: &Arc<LeaderSlot>, decode: &Arc<DecodeStats>) -> Result<Subscriber<()>, AgentError> {
    let (slot, stats) = (slot.clone(), decode.clone());
    session
        .declare_subscriber(Key::state(prefix, leader).to_keyexpr()?)
        .callback(move |s| {
            if let Some(state) = stats.decode::<AgentState>(s.key_expr().as_str(), &s.payload().to_bytes()) {
                slot.offer(&state, Instant::now());
            }
        })
        .wait()
        .map_err(z)
}

/// The agent's publishers and its leader subscription, used from the stepping thread.
pub struct Link {
    session: Session,
    prefix: Prefix,
    slot: Arc<LeaderSlot>,
    decode: Arc<DecodeStats>,
    state_realtime: Publisher<'static>,
    state_lockstep: Publisher<'static>,
    ack: Publisher<'static>,
    event: Publisher<'static>,
    leader: Option<Subscriber<()>>,
    failures: u64,
}

impl Link {
    pub async fn declare(session: &Session, prefix: &Prefix, id: AgentId, slot: &Arc<LeaderSlot>, decode: &Arc<DecodeStats>) -> Result<Self, AgentError> {
        let declare = |key: Key, congestion: CongestionControl, express: bool| async move {
            session.declare_publisher(key.to_keyexpr()?).congestion_control(congestion).express(express).await.map_err(z)
        };
        Ok(Self {
            session: session.clone(),
            prefix: prefix.clone(),
            slot: slot.clone(),
            decode: decode.clone(),
            state_realtime: declare(Key::state(prefix, id), CongestionControl::Drop, true).await?,
            state_lockstep: declare(Key::state(prefix, id), CongestionControl::Block, false).await?,
            ack: declare(Key::ack(prefix, id), CongestionControl::Block, true).await?,
            // Events are rare and also visible in the states' mode: never worth a stall.
            event: declare(Key::event(prefix), CongestionControl::Drop, true).await?,
            leader: None,
            failures: 0,
        })
    }

    /// Publications that failed so far (logged at powers of two).
    pub fn failures(&self) -> u64 {
        self.failures
    }

    fn refollow(&mut self, following: Option<Following>) -> Result<(), AgentError> {
        self.slot.follow(following);
        if let Some(old) = self.leader.take() {
            old.undeclare().wait().map_err(z)?;
        }
        if let Some(f) = following {
            self.leader = Some(follow(&self.session, &self.prefix, f.leader, &self.slot, &self.decode)?);
        }
        Ok(())
    }
}

impl Sink for Link {
    fn send(&mut self, msg: Outgoing) {
        let result = match msg {
            Outgoing::State { state, reliable: false } => self.state_realtime.put(wire::encode(&*state)).wait().map_err(z),
            Outgoing::State { state, reliable: true } => self.state_lockstep.put(wire::encode(&*state)).wait().map_err(z),
            Outgoing::Ack(a) => self.ack.put(wire::encode(&a)).wait().map_err(z),
            Outgoing::Event(e) => self.event.put(wire::encode(&e)).wait().map_err(z),
            Outgoing::Follow(f) => self.refollow(f),
        };
        if let Err(error) = result {
            self.failures += 1;
            if self.failures.is_power_of_two() {
                tracing::warn!(%error, failures = self.failures, "publication failed");
            }
        }
    }
}
