//! The coordinator's inputs, merged into one stream of [`Event`]s: zenoh callbacks decode what
//! arrives and push it into one bounded channel (never blocking zenoh: a full channel drops
//! and counts), which the coordinator task drains. States and acks are bound-checked and
//! must come on their own agent's key ([`wire::DecodeStats::accept`]): a forged or absurd one
//! is counted and dropped.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use tokio::sync::mpsc;
use wire::keys::{Key, Pattern};
use wire::{AgentId, AgentState, Assignment, BreachAction, DecodeStats, EventKind, Prefix, TickAck};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::query::{Query, Queryable};
use zenoh::sample::SampleKind;
use zenoh::Session;

use crate::CoordinatorError;

/// Everything the coordinator reacts to.
#[derive(Debug)]
pub enum Event {
    /// An agent's liveliness token appeared (`alive`) or went away.
    Presence {
        agent: AgentId,
        alive: bool,
    },
    /// A `MissionRequest` query on the command key.
    Request(Query),
    State(Box<AgentState>),
    Ack(TickAck),
    /// An agent's `GeofenceBreach` event on the event key (the only agent event it acts on).
    Breach {
        mission: u64,
        agent: AgentId,
        action: BreachAction,
    },
    /// An agent's answer to the coordinator's `Key::Current` query.
    Current(Box<Assignment>),
    /// Periodic housekeeping: timeouts, re-sends, realtime completion.
    Timer,
}

/// Pushes events without waiting; counts what a full channel dropped.
#[derive(Debug, Clone)]
pub struct EventSink {
    tx: mpsc::Sender<Event>,
    dropped: Arc<AtomicU64>,
}

impl EventSink {
    pub fn new(capacity: usize) -> (Self, mpsc::Receiver<Event>) {
        let (tx, rx) = mpsc::channel(capacity);
        (Self { tx, dropped: Arc::new(AtomicU64::new(0)) }, rx)
    }

    pub fn push(&self, event: Event) {
        if self.tx.try_send(event).is_err() {
            let n = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
            if n.is_power_of_two() {
                tracing::warn!(dropped = n, "event queue full: events dropped");
            }
        }
    }
}

/// The zenoh declarations feeding the sink; they live as long as this value.
pub struct Sources {
    _subscribers: Vec<Subscriber<()>>,
    _queryable: Queryable<()>,
    _token: LivelinessToken,
}

fn z(e: zenoh::Error) -> CoordinatorError {
    CoordinatorError::Zenoh(e.to_string())
}

fn presence(key: &str, kind: SampleKind) -> Option<Event> {
    match key.parse::<Key>() {
        Ok(Key::AgentPresence { agent, .. }) => {
            Some(Event::Presence { agent, alive: kind == SampleKind::Put })
        }
        _ => None,
    }
}

/// Declares the coordinator's subscriptions, queryable and liveliness token.
pub async fn declare(
    session: &Session,
    prefix: &Prefix,
    sink: &EventSink,
    decode: &Arc<DecodeStats>,
) -> Result<Sources, CoordinatorError> {
    let mut subscribers = Vec::new();
    let (s, d) = (sink.clone(), decode.clone());
    subscribers.push(
        session
            .declare_subscriber(Pattern::States { prefix: prefix.clone() }.to_keyexpr()?)
            .callback(move |sample| {
                if let Some(state) =
                    d.accept::<AgentState>(sample.key_expr().as_str(), &sample.payload().to_bytes())
                {
                    s.push(Event::State(Box::new(state)));
                }
            })
            .await
            .map_err(z)?,
    );
    let (s, d) = (sink.clone(), decode.clone());
    subscribers.push(
        session
            .declare_subscriber(Pattern::Acks { prefix: prefix.clone() }.to_keyexpr()?)
            .callback(move |sample| {
                if let Some(ack) =
                    d.accept::<TickAck>(sample.key_expr().as_str(), &sample.payload().to_bytes())
                {
                    s.push(Event::Ack(ack));
                }
            })
            .await
            .map_err(z)?,
    );
    // Agents' own events: only a breach is news here (its key names the agent: `accept` checks).
    let (s, d) = (sink.clone(), decode.clone());
    subscribers.push(
        session
            .declare_subscriber(Pattern::AgentEvents { prefix: prefix.clone() }.to_keyexpr()?)
            .callback(move |sample| {
                let event = d.accept::<wire::Event>(sample.key_expr().as_str(), &sample.payload().to_bytes());
                if let Some(wire::Event {
                    mission,
                    kind: EventKind::GeofenceBreach { agent, action, .. },
                    ..
                }) = event
                {
                    s.push(Event::Breach { mission, agent, action });
                }
            })
            .await
            .map_err(z)?,
    );
    // Agents that were up before the coordinator: ask for the current tokens, then subscribe
    // with history (which replays them too; a duplicate join is idempotent in the roster).
    let pattern = Pattern::AgentPresence { prefix: prefix.clone() }.to_keyexpr()?;
    let replies = session.liveliness().get(&pattern).await.map_err(z)?;
    while let Ok(reply) = replies.recv_async().await {
        if let Some(event) =
            reply.result().ok().and_then(|sample| presence(sample.key_expr().as_str(), SampleKind::Put))
        {
            sink.push(event);
        }
    }
    let s = sink.clone();
    subscribers.push(
        session
            .liveliness()
            .declare_subscriber(&pattern)
            .history(true)
            .callback(move |sample| {
                if let Some(event) = presence(sample.key_expr().as_str(), sample.kind()) {
                    s.push(event);
                }
            })
            .await
            .map_err(z)?,
    );
    let s = sink.clone();
    let queryable = session
        .declare_queryable(Key::command(prefix).to_keyexpr()?)
        .callback(move |query| s.push(Event::Request(query)))
        .await
        .map_err(z)?;
    let token = session
        .liveliness()
        .declare_token(Key::coordinator_presence(prefix).to_keyexpr()?)
        .await
        .map_err(z)?;
    Ok(Sources { _subscribers: subscribers, _queryable: queryable, _token: token })
}
