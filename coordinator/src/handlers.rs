//! The zenoh shell around [`Core`]: each [`Event`] becomes one `handle_*` call with the time
//! it was handled, then every [`Action`] the core wants is carried out (puts and query
//! replies). Only the coordinator task touches it, so there are no locks. The rules (election,
//! reform, transitions, adoption after a restart) are documented in [`crate::core`].

use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use wire::auth::CommandKey;
use wire::bounds::MAX_AGENTS;
use wire::keys::Key;
use wire::{Assignment, BoundError, Bounded, DecodeStats, MissionRequest, Prefix};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::Query;
use zenoh::Session;

use crate::core::{Action, Config, Core, RequestId};
use crate::events::{Event, EventSink};
use crate::CoordinatorError;

pub struct Coordinator {
    session: Session,
    prefix: Prefix,
    clock: Publisher<'static>,
    events: Publisher<'static>,
    core: Core,
    /// Queries waiting for their [`Action::Reply`].
    queries: BTreeMap<RequestId, Query>,
    next_request: RequestId,
    decode: Arc<DecodeStats>,
    /// Events whose handling panicked (bugs), see [`guarded`].
    panics: u64,
    /// Tags what agents take only from the coordinator (assignments, ticks, events).
    command_key: Option<CommandKey>,
    /// Where the answers to [`Action::Ask`] go: they come back as events.
    sink: EventSink,
}

/// Runs one `handle_*` of the core. A panic there is a bug; it is logged and counted rather
/// than allowed to end the coordinator task, which would leave every agent of a lockstep
/// mission without its clock. The core keeps what the panicking call had already changed:
/// every `handle_*` finishes its bookkeeping before it queues actions, and the agents' own
/// failsafes (README "Failsafes") cover a mission the core can no longer drive.
fn guarded<T>(what: &str, panics: &mut u64, f: impl FnOnce() -> T) -> Option<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(v) => Some(v),
        Err(payload) => {
            *panics += 1;
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            tracing::error!(what, %message, panics = *panics, "the coordinator core panicked (a bug); event dropped");
            None
        }
    }
}

fn z(e: zenoh::Error) -> CoordinatorError {
    CoordinatorError::Zenoh(e.to_string())
}

impl Coordinator {
    pub async fn new(
        session: Session,
        prefix: Prefix,
        config: Config,
        command_key: Option<CommandKey>,
        sink: EventSink,
    ) -> Result<Self, CoordinatorError> {
        let clock = session
            .declare_publisher(Key::clock(&prefix).to_keyexpr()?)
            .congestion_control(CongestionControl::Block)
            .express(true)
            .await
            .map_err(z)?;
        let events = session
            .declare_publisher(Key::event(&prefix).to_keyexpr()?)
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(z)?;
        let unix_ms = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_millis() as u64);
        Ok(Self {
            session,
            prefix,
            clock,
            events,
            core: Core::new(config, Instant::now(), unix_ms),
            queries: BTreeMap::new(),
            next_request: 0,
            decode: Arc::new(DecodeStats::new()),
            panics: 0,
            command_key,
            sink,
        })
    }

    /// `payload` for `key` and its tag, when there is a command key.
    fn tagged(&self, key: &Key, payload: Vec<u8>) -> (Vec<u8>, Option<Vec<u8>>) {
        let tag = self.command_key.as_ref().map(|k| k.tag(&key.to_string(), &payload));
        (payload, tag)
    }

    pub async fn handle(&mut self, event: Event) {
        let now = Instant::now();
        let (core, panics) = (&mut self.core, &mut self.panics);
        match event {
            Event::Presence { agent, alive: true }
                if !core.roster().any(|id| id == agent) && core.roster().count() >= MAX_AGENTS =>
            {
                let reason = format!("the roster is full ({MAX_AGENTS} agents): agent ignored");
                let key = Key::agent_presence(&self.prefix, agent).to_string();
                self.decode.reject(&key, "presence", &BoundError { field: "agent".into(), reason });
            }
            Event::Presence { agent, alive } => {
                guarded("presence", panics, || core.handle_presence(now, agent, alive));
            }
            Event::Request(query) => {
                let decoded = self.read(&query);
                let id = self.next_request;
                self.next_request += 1;
                let (core, panics) = (&mut self.core, &mut self.panics);
                if guarded("request", panics, || core.handle_request(now, id, decoded)).is_some() {
                    self.queries.insert(id, query);
                } else {
                    let reason = "internal error in the coordinator (logged)".to_owned();
                    let reply = wire::MissionReply::Refused { reason };
                    if let Err(e) = query.reply(query.key_expr().clone(), wire::encode(&reply)).await {
                        tracing::warn!(error = %e, "reply failed");
                    }
                }
            }
            Event::State(state) => {
                guarded("state", panics, || core.handle_state(now, &state));
            }
            Event::Ack(ack) => {
                guarded("ack", panics, || core.handle_ack(now, ack));
            }
            Event::Breach { mission, agent, action } => {
                guarded("breach", panics, || core.handle_breach(now, mission, agent, action));
            }
            Event::Current(assignment) => {
                guarded("current", panics, || core.handle_current(now, *assignment));
            }
            Event::Timer => {
                guarded("timer", panics, || core.handle_timeout(now));
            }
        }
        self.flush().await;
    }

    /// The request a query carries; one that does not decode or is out of bounds is refused
    /// with the reason (bounds are checked where requests enter).
    fn read(&self, query: &Query) -> Result<MissionRequest, String> {
        let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let key = query.key_expr().as_str();
        let Some(request) = self.decode.decode::<MissionRequest>(key, &payload) else {
            return Err(format!("the request did not decode (schema version {})", wire::SCHEMA_VERSION));
        };
        request.check_bounds().map(|()| request).map_err(|e| {
            self.decode.reject(key, "MissionRequest", &e);
            e.to_string()
        })
    }

    /// Aborts the running mission (coordinator shutting down).
    pub async fn shutdown(&mut self) {
        self.core.shutdown(Instant::now());
        self.flush().await;
    }

    async fn flush(&mut self) {
        while let Some(action) = self.core.poll_action() {
            if let Err(error) = self.perform(action).await {
                tracing::warn!(%error, "action failed");
            }
        }
    }

    async fn perform(&mut self, action: Action) -> Result<(), CoordinatorError> {
        match action {
            Action::Assign(a) => {
                let key = Key::assignment(&self.prefix, a.agent);
                let (payload, tag) = self.tagged(&key, wire::encode(&*a));
                self.session
                    .put(key.to_keyexpr()?, payload)
                    .attachment(tag)
                    .congestion_control(CongestionControl::Block)
                    .await
                    .map_err(z)
            }
            Action::Tick(tick) => {
                let (payload, tag) = self.tagged(&Key::clock(&self.prefix), wire::encode(&tick));
                self.clock.put(payload).attachment(tag).await.map_err(z)
            }
            Action::Event(event) => {
                let (payload, tag) = self.tagged(&Key::event(&self.prefix), wire::encode(&event));
                self.events.put(payload).attachment(tag).await.map_err(z)
            }
            Action::EStop(estop) => {
                let key = Key::estop(&self.prefix).to_keyexpr()?;
                self.session
                    .put(key, wire::encode(&estop))
                    .congestion_control(CongestionControl::Block)
                    .await
                    .map_err(z)
            }
            Action::Ask(agent) => {
                // The answer is an event like any other: the task never waits for an agent.
                let key = Key::current(&self.prefix, agent).to_keyexpr()?;
                let (sink, decode) = (self.sink.clone(), self.decode.clone());
                self.session
                    .get(key)
                    .timeout(crate::core::ADOPT_ASK_TIMEOUT)
                    .callback(move |reply| {
                        let Ok(sample) = reply.result() else { return };
                        let key = sample.key_expr().as_str();
                        if let Some(a) = decode.accept::<Assignment>(key, &sample.payload().to_bytes()) {
                            sink.push(Event::Current(Box::new(a)));
                        }
                    })
                    .await
                    .map_err(z)
            }
            Action::Reply { request, reply } => match self.queries.remove(&request) {
                Some(query) => {
                    query.reply(query.key_expr().clone(), wire::encode(&reply)).await.map_err(z)?;
                    self.journal(&query, reply).await
                }
                None => Ok(()),
            },
        }
    }

    /// Publishes the command just answered for recorders (`wire::CommandJournal`: a subscriber
    /// never sees query traffic); status queries are left out.
    async fn journal(&self, query: &Query, reply: wire::MissionReply) -> Result<(), CoordinatorError> {
        let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let request = wire::decode::<MissionRequest>(&payload).ok();
        if matches!(request, Some(MissionRequest::Status { .. })) {
            return Ok(());
        }
        let key = Key::journal(&self.prefix).to_keyexpr()?;
        self.session
            .put(key, wire::encode(&wire::CommandJournal { request, reply }))
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(z)
    }
}

#[cfg(test)]
mod tests {
    use super::guarded;

    #[test]
    fn a_panic_is_counted_and_the_next_call_runs() {
        let mut panics = 0;
        let boom = guarded("state", &mut panics, || -> u32 { panic!("bug: {}", 42) });
        assert_eq!((boom, panics), (None, 1));
        let boom = guarded("timer", &mut panics, || -> u32 { panic!("static message") });
        assert_eq!((boom, panics), (None, 2));
        assert_eq!(guarded("ack", &mut panics, || 7), Some(7));
        assert_eq!(panics, 2);
    }
}
