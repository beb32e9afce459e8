//! The telemetry task: the one owner of [`TelemetryState`]. It applies [`Input`]s (from the
//! Zenoh pump, or a test), answers [`Query`]s from handlers over a channel, and every period
//! publishes a [`Batch`] of frames on a `broadcast` channel that every WebSocket client
//! subscribes to. A client that lags loses frames (counted on its side); nothing here ever
//! waits for a client.

pub mod frame;
pub mod link;
pub mod state;

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::{broadcast, mpsc, oneshot};
use tokio::task::JoinHandle;
use wire::{AgentId, AgentState, Event};

pub use frame::{AgentFrame, Batch, EventFrame, Frame, Outgoing};
pub use state::{AgentHistory, HistSample, MissionTrack, TelemetryState};

use crate::api::body::{LiveMetrics, MissionAgent, RosterAgent};
use crate::error::AppError;

/// Frames kept for clients that fall behind before they start losing them.
pub const BROADCAST_CAPACITY: usize = 32;

/// What the telemetry task is fed.
#[derive(Debug, Clone)]
pub enum Input {
    /// An agent's state, with its arrival time at this service.
    State(Box<AgentState>, Instant),
    Event(Event),
    /// An agent's liveliness token appeared (`true`) or disappeared.
    Presence {
        agent: AgentId,
        present: bool,
    },
}

/// A mission as the telemetry sees it, for the REST handlers.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionSnapshot {
    pub id: u64,
    pub lifecycle: Option<&'static str>,
    pub finished: bool,
    pub epoch: u64,
    pub leader: Option<AgentId>,
    pub agents: Vec<MissionAgent>,
    pub live: LiveMetrics,
    pub final_metrics: Option<serde_json::Value>,
}

/// A mission's recorded history, for the report.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionHistory {
    pub snapshot: MissionSnapshot,
    pub agents: Vec<(AgentId, AgentHistory)>,
}

/// Questions the handlers ask the task.
#[derive(Debug)]
pub enum Query {
    Roster(oneshot::Sender<Vec<RosterAgent>>),
    KnownAgents(oneshot::Sender<Vec<AgentId>>),
    Mission(u64, oneshot::Sender<Option<MissionSnapshot>>),
    Missions(oneshot::Sender<Vec<MissionSnapshot>>),
    History(u64, oneshot::Sender<Option<MissionHistory>>),
}

fn snapshot(state: &TelemetryState, id: u64, now: Instant) -> Option<MissionSnapshot> {
    let m = state.mission(id)?;
    Some(MissionSnapshot {
        id,
        lifecycle: state.lifecycle(id),
        finished: m.finished(),
        epoch: m.epoch,
        leader: m.leader,
        agents: state.mission_agents(id, now),
        live: m.live(),
        final_metrics: m.final_metrics.clone(),
    })
}

fn answer(state: &TelemetryState, query: Query) {
    let now = Instant::now();
    // A dropped receiver means the handler gave up; nothing to do about it.
    match query {
        Query::Roster(tx) => drop(tx.send(state.roster(now))),
        Query::KnownAgents(tx) => drop(tx.send(state.known_agents())),
        Query::Mission(id, tx) => drop(tx.send(snapshot(state, id, now))),
        Query::Missions(tx) => {
            drop(tx.send(state.mission_ids().into_iter().filter_map(|id| snapshot(state, id, now)).collect()))
        }
        Query::History(id, tx) => {
            let history = snapshot(state, id, now).map(|snapshot| MissionHistory {
                snapshot,
                agents: state
                    .mission(id)
                    .map(|m| m.history.iter().map(|(a, h)| (*a, h.clone())).collect())
                    .unwrap_or_default(),
            });
            drop(tx.send(history));
        }
    }
}

fn apply(state: &mut TelemetryState, input: Input) {
    match input {
        Input::State(s, at) => state.on_state(*s, at),
        Input::Event(e) => state.on_event(&e),
        Input::Presence { agent, present } => state.on_presence(agent, present),
    }
}

/// The task loop: runs until `shutdown` resolves or every [`TelemetryHandle`] is dropped.
pub async fn run(
    mut inputs: mpsc::Receiver<Input>,
    mut queries: mpsc::Receiver<Query>,
    frames: broadcast::Sender<Arc<Batch>>,
    period: Duration,
    shutdown: impl Future<Output = ()>,
) {
    let mut state = TelemetryState::new();
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut inputs_open = true;
    tokio::pin!(shutdown);
    loop {
        // Biased: a due tick first (frames never starve), then inputs before queries, so that
        // an input sent before a query is visible to it.
        tokio::select! {
            biased;
            () = &mut shutdown => break,
            _ = tick.tick() => {
                if let Some(batch) = state.build(Instant::now()) {
                    // No subscriber is fine: nobody is watching.
                    let _ = frames.send(Arc::new(batch));
                }
            }
            input = inputs.recv(), if inputs_open => match input {
                Some(input) => apply(&mut state, input),
                None => inputs_open = false,
            },
            query = queries.recv() => match query {
                Some(query) => answer(&state, query),
                None => break,
            },
        }
    }
}

/// The handlers' side of the telemetry task.
#[derive(Debug, Clone)]
pub struct TelemetryHandle {
    queries: mpsc::Sender<Query>,
    frames: broadcast::Sender<Arc<Batch>>,
}

/// Starts the telemetry task fed by `inputs`, publishing a batch every `period`.
pub fn spawn(
    inputs: mpsc::Receiver<Input>,
    period: Duration,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> (TelemetryHandle, JoinHandle<()>) {
    let (qtx, qrx) = mpsc::channel(64);
    let (ftx, _) = broadcast::channel(BROADCAST_CAPACITY);
    let task = tokio::spawn(run(inputs, qrx, ftx.clone(), period, shutdown));
    (TelemetryHandle { queries: qtx, frames: ftx }, task)
}

impl TelemetryHandle {
    /// A new subscription to the frames.
    #[must_use]
    pub fn subscribe(&self) -> broadcast::Receiver<Arc<Batch>> {
        self.frames.subscribe()
    }

    async fn ask<T>(&self, make: impl FnOnce(oneshot::Sender<T>) -> Query) -> Result<T, AppError> {
        let (tx, rx) = oneshot::channel();
        self.queries.send(make(tx)).await.map_err(|_| AppError::Internal("telemetry task stopped".into()))?;
        rx.await.map_err(|_| AppError::Internal("telemetry task dropped a query".into()))
    }

    pub async fn roster(&self) -> Result<Vec<RosterAgent>, AppError> {
        self.ask(Query::Roster).await
    }

    pub async fn known_agents(&self) -> Result<Vec<AgentId>, AppError> {
        self.ask(Query::KnownAgents).await
    }

    pub async fn mission(&self, id: u64) -> Result<Option<MissionSnapshot>, AppError> {
        self.ask(|tx| Query::Mission(id, tx)).await
    }

    pub async fn missions(&self) -> Result<Vec<MissionSnapshot>, AppError> {
        self.ask(Query::Missions).await
    }

    pub async fn history(&self, id: u64) -> Result<Option<MissionHistory>, AppError> {
        self.ask(|tx| Query::History(id, tx)).await
    }
}
