//! The zenoh shell around [`Core`]: each [`Event`] becomes one `handle_*` call with the time
//! it was handled, then every [`Action`] the core wants is carried out (puts and query
//! replies). Only the coordinator task touches it, so there are no locks. The rules (election,
//! reform, transitions, adoption after a restart) are documented in [`crate::core`].

use std::collections::BTreeMap;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use wire::bounds::MAX_AGENTS;
use wire::keys::Key;
use wire::{BoundError, Bounded, DecodeStats, MissionRequest, Prefix};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::Query;
use zenoh::Session;

use crate::core::{Action, Config, Core, RequestId};
use crate::events::Event;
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
    decode: DecodeStats,
}

fn z(e: zenoh::Error) -> CoordinatorError {
    CoordinatorError::Zenoh(e.to_string())
}

impl Coordinator {
    pub async fn new(session: Session, prefix: Prefix, config: Config) -> Result<Self, CoordinatorError> {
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
            decode: DecodeStats::new(),
        })
    }

    pub async fn handle(&mut self, event: Event) {
        let now = Instant::now();
        match event {
            Event::Presence { agent, alive: true }
                if !self.core.roster().any(|id| id == agent) && self.core.roster().count() >= MAX_AGENTS =>
            {
                let reason = format!("the roster is full ({MAX_AGENTS} agents): agent ignored");
                let key = Key::agent_presence(&self.prefix, agent).to_string();
                self.decode.reject(&key, "presence", &BoundError { field: "agent".into(), reason });
            }
            Event::Presence { agent, alive } => self.core.handle_presence(now, agent, alive),
            Event::Request(query) => {
                let decoded = self.read(&query);
                let id = self.next_request;
                self.next_request += 1;
                self.queries.insert(id, query);
                self.core.handle_request(now, id, decoded);
            }
            Event::State(state) => self.core.handle_state(now, &state),
            Event::Ack(ack) => self.core.handle_ack(now, ack),
            Event::Timer => self.core.handle_timeout(now),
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
                let key = Key::assignment(&self.prefix, a.agent).to_keyexpr()?;
                self.session
                    .put(key, wire::encode(&*a))
                    .congestion_control(CongestionControl::Block)
                    .await
                    .map_err(z)
            }
            Action::Tick(tick) => self.clock.put(wire::encode(&tick)).await.map_err(z),
            Action::Event(event) => self.events.put(wire::encode(&event)).await.map_err(z),
            Action::Reply { request, reply } => match self.queries.remove(&request) {
                Some(query) => query.reply(query.key_expr().clone(), wire::encode(&reply)).await.map_err(z),
                None => Ok(()),
            },
        }
    }
}
