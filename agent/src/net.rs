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
//!
//! A lockstep follower that starts following a new leader mid-flight may subscribe after the
//! leader already published the first states it needs (both learn of the new epoch at about
//! the same time). So every agent keeps its recent lockstep states behind a queryable
//! (`Key::history`), and such a follower queries it right after subscribing: whatever was
//! published before the subscription reached the router is in the history, whatever after
//! comes live. The run stays deterministic across a leader change.

use std::collections::VecDeque;
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use wire::auth::CommandKey;
use wire::keys::{Key, Pattern};
use wire::{
    AgentId, AgentState, Assignment, BoundError, ClockTick, DecodeStats, EStop, Event, EventKind, Prefix,
};
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::CongestionControl;
use zenoh::query::{ConsolidationMode, Queryable};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::link::{BeaconGate, CurrentAssignment, Following, InputCounters, LeaderSlot, Outgoing, Sink};
use crate::stepper::{Command, Inputs};
use crate::AgentError;

fn z(e: zenoh::Error) -> AgentError {
    AgentError::Zenoh(e.to_string())
}

/// Hands a command to the stepping thread (bounded queue: dropped and counted when full)
/// and wakes it if it waits for a leader sample.
#[derive(Clone)]
struct Mailbox {
    tx: SyncSender<Command>,
    slot: Arc<LeaderSlot>,
    counters: Arc<InputCounters>,
}

impl Mailbox {
    fn post(&self, cmd: Command) {
        if let Err(TrySendError::Full(_)) = self.tx.try_send(cmd) {
            self.counters.drop_command();
        }
        self.slot.interrupt();
    }
}

/// A state that decoded, came from the agent its key names and is physically plausible
/// (`wire::bounds::agent_state`); anything else is counted and dropped, never flown after.
fn checked_state(key: &str, payload: &[u8], decode: &DecodeStats) -> Option<AgentState> {
    decode.accept::<AgentState>(key, payload)
}

/// Milliseconds since the Unix epoch on this host's wall clock (0 before 1970).
fn unix_now_ms() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX))
}

/// Whether a command's mission number is plausible (`wire::bounds::mission_number`): one from
/// the future would make the agent ignore every real mission after it. Counted when not.
fn plausible_mission(stats: &DecodeStats, key: &str, message: &str, mission: u64) -> bool {
    match wire::bounds::mission_number("mission", mission, unix_now_ms()) {
        Ok(()) => true,
        Err(e) => {
            stats.reject(key, message, &e);
            false
        }
    }
}

/// Whether a sample only the coordinator may send carries its tag (`wire::auth`); always, when
/// this agent holds no command key. Counted as rejected when not.
fn from_coordinator(
    stats: &DecodeStats,
    key: Option<&CommandKey>,
    s: &Sample,
    payload: &[u8],
    message: &str,
) -> bool {
    let Some(k) = key else { return true };
    let on = s.key_expr().as_str();
    let tag = s.attachment().map(|a| a.to_bytes());
    match k.verify(on, payload, tag.as_deref()) {
        Ok(()) => true,
        Err(e) => {
            stats.reject(on, message, &BoundError { field: "attachment".into(), reason: e.to_string() });
            false
        }
    }
}

/// Declares the subscribers that feed `commands`, the e-stop latch and the neighbours. They
/// live as long as the returned handles. With `command_key`, assignments, ticks and lifecycle
/// events must carry the coordinator's tag.
pub async fn command_subscribers(
    session: &Session,
    prefix: &Prefix,
    id: AgentId,
    commands: &SyncSender<Command>,
    inputs: &Inputs,
    command_key: Option<Arc<CommandKey>>,
) -> Result<Vec<Subscriber<()>>, AgentError> {
    let decode = &inputs.decode;
    let mailbox =
        Mailbox { tx: commands.clone(), slot: inputs.slot.clone(), counters: inputs.counters.clone() };
    let mut subs = Vec::new();
    let (mb, stats, auth) = (mailbox.clone(), decode.clone(), command_key.clone());
    subs.push(
        session
            .declare_subscriber(Key::assignment(prefix, id).to_keyexpr()?)
            .callback(move |s| {
                let (key, payload) = (s.key_expr().as_str(), s.payload().to_bytes());
                if !from_coordinator(&stats, auth.as_deref(), &s, &payload, "Assignment") {
                    return;
                }
                if let Some(a) = stats.accept::<Assignment>(key, &payload) {
                    if plausible_mission(&stats, key, "Assignment", a.mission) {
                        mb.post(Command::Assign(Box::new(a)));
                    }
                }
            })
            .await
            .map_err(z)?,
    );
    // Straight from any client: the coordinator may be dead. The latch keeps it even if the
    // queue is full; the command only wakes the thread.
    let (mb, stats, latch) = (mailbox.clone(), decode.clone(), inputs.estop.clone());
    subs.push(
        session
            .declare_subscriber(Key::estop(prefix).to_keyexpr()?)
            .callback(move |s| {
                let Some(e) = stats.decode::<EStop>(s.key_expr().as_str(), &s.payload().to_bytes()) else {
                    return;
                };
                if e.agents.as_ref().is_some_and(|ids| ids.len() > EStop::MAX_AGENTS) {
                    mb.counters.reject("EStop", &format!("more than {} agents listed", EStop::MAX_AGENTS));
                } else if e.concerns(id) {
                    latch.set(e.action);
                    mb.post(Command::EStop);
                }
            })
            .await
            .map_err(z)?,
    );
    let (neighbours, stats) = (inputs.neighbours.clone(), decode.clone());
    subs.push(
        session
            .declare_subscriber(Pattern::Beacons { prefix: prefix.clone() }.to_keyexpr()?)
            .callback(move |s| {
                if let Some(state) = checked_state(s.key_expr().as_str(), &s.payload().to_bytes(), &stats) {
                    neighbours.offer(&state);
                }
            })
            .await
            .map_err(z)?,
    );
    let (mb, stats, auth) = (mailbox.clone(), decode.clone(), command_key.clone());
    subs.push(
        session
            .declare_subscriber(Key::clock(prefix).to_keyexpr()?)
            .callback(move |s| {
                let (key, payload) = (s.key_expr().as_str(), s.payload().to_bytes());
                if !from_coordinator(&stats, auth.as_deref(), &s, &payload, "ClockTick") {
                    return;
                }
                if let Some(t) = stats.decode::<ClockTick>(key, &payload) {
                    if plausible_mission(&stats, key, "ClockTick", t.mission) {
                        mb.post(Command::Tick(t));
                    }
                }
            })
            .await
            .map_err(z)?,
    );
    let (mb, stats, auth) = (mailbox, decode.clone(), command_key);
    subs.push(
        session
            .declare_subscriber(Key::event(prefix).to_keyexpr()?)
            .callback(move |s| {
                let (key, payload) = (s.key_expr().as_str(), s.payload().to_bytes());
                if !from_coordinator(&stats, auth.as_deref(), &s, &payload, "Event") {
                    return;
                }
                if let Some(Event { mission, kind: EventKind::MissionState(state), .. }) =
                    stats.decode::<Event>(key, &payload)
                {
                    if plausible_mission(&stats, key, "Event", mission) {
                        mb.post(Command::Lifecycle { mission, state });
                    }
                }
            })
            .await
            .map_err(z)?,
    );
    Ok(subs)
}

/// The subscription that writes `leader`'s checked states into `slot`.
fn follow(
    session: &Session,
    prefix: &Prefix,
    leader: AgentId,
    inputs: &Inputs,
) -> Result<Subscriber<()>, AgentError> {
    let (slot, stats) = (inputs.slot.clone(), inputs.decode.clone());
    session
        .declare_subscriber(Key::state(prefix, leader).to_keyexpr()?)
        .callback(move |s| {
            if let Some(state) = checked_state(s.key_expr().as_str(), &s.payload().to_bytes(), &stats) {
                slot.offer(&state, Instant::now());
            }
        })
        .wait()
        .map_err(z)
}

/// Lockstep states an agent keeps for [`Key::history`]: more than one tick window of states
/// exchanged every step (the most a new leader can publish before its followers subscribe).
pub const HISTORY_STATES: usize = 2048;
/// How long a follower waits for the history of its new leader.
const HISTORY_TIMEOUT: Duration = Duration::from_secs(2);

/// `(epoch, encoded AgentState)`, oldest first.
type History = Arc<Mutex<VecDeque<(u64, Vec<u8>)>>>;

fn lock(history: &History) -> std::sync::MutexGuard<'_, VecDeque<(u64, Vec<u8>)>> {
    // Poisoned only by a panic mid-push; the queue of encoded states is still valid.
    history.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The queryable that answers with the agent's recent lockstep states, oldest first; with
/// `?epoch=N` only those published under epoch N or later.
async fn declare_history(
    session: &Session,
    prefix: &Prefix,
    id: AgentId,
    history: &History,
) -> Result<Queryable<()>, AgentError> {
    let history = history.clone();
    session
        .declare_queryable(Key::history(prefix, id).to_keyexpr()?)
        .callback(move |query| {
            let from = query.parameters().get("epoch").and_then(|e| e.parse::<u64>().ok()).unwrap_or(0);
            let states: Vec<Vec<u8>> =
                lock(&history).iter().filter(|(epoch, _)| *epoch >= from).map(|(_, s)| s.clone()).collect();
            for state in states {
                if let Err(error) = query.reply(query.key_expr().clone(), state).wait() {
                    tracing::warn!(%error, "history reply failed");
                    return;
                }
            }
        })
        .await
        .map_err(z)
}

/// The queryable a restarted coordinator asks for the assignment this agent flies (WIRE.md
/// section 1): one reply, none while idle.
async fn declare_current(
    session: &Session,
    prefix: &Prefix,
    id: AgentId,
    current: &Arc<CurrentAssignment>,
) -> Result<Queryable<()>, AgentError> {
    let current = current.clone();
    session
        .declare_queryable(Key::current(prefix, id).to_keyexpr()?)
        .callback(move |query| {
            let Some(encoded) = current.get() else { return };
            if let Err(error) = query.reply(query.key_expr().clone(), encoded).wait() {
                tracing::warn!(%error, "current assignment reply failed");
            }
        })
        .await
        .map_err(z)
}

/// The agent's publishers and its leader subscription, used from the stepping thread.
pub struct Link {
    session: Session,
    prefix: Prefix,
    inputs: Inputs,
    state_realtime: Publisher<'static>,
    state_lockstep: Publisher<'static>,
    beacon: Publisher<'static>,
    beacons: BeaconGate,
    ack: Publisher<'static>,
    event: Publisher<'static>,
    leader: Option<Subscriber<()>>,
    history: History,
    _history_queryable: Queryable<()>,
    _current_queryable: Queryable<()>,
    failures: u64,
}

impl Link {
    pub async fn declare(
        session: &Session,
        prefix: &Prefix,
        id: AgentId,
        inputs: &Inputs,
    ) -> Result<Self, AgentError> {
        let declare = |key: Key, congestion: CongestionControl, express: bool| async move {
            session
                .declare_publisher(key.to_keyexpr()?)
                .congestion_control(congestion)
                .express(express)
                .await
                .map_err(z)
        };
        let history: History = Arc::new(Mutex::new(VecDeque::with_capacity(HISTORY_STATES)));
        Ok(Self {
            _history_queryable: declare_history(session, prefix, id, &history).await?,
            _current_queryable: declare_current(session, prefix, id, &inputs.current).await?,
            history,
            session: session.clone(),
            prefix: prefix.clone(),
            inputs: inputs.clone(),
            state_realtime: declare(Key::state(prefix, id), CongestionControl::Drop, true).await?,
            state_lockstep: declare(Key::state(prefix, id), CongestionControl::Block, false).await?,
            // A beacon is superseded by the next one 50 ms later: never worth a stall. Not
            // express: 64 agents' beacons to 63 listeners each, one write and one wake-up per
            // delivery, held 64 lockstep agents at 0.4x real time; batched, 1.7-4.0x.
            beacon: declare(Key::beacon(prefix, id), CongestionControl::Drop, false).await?,
            beacons: BeaconGate::default(),
            ack: declare(Key::ack(prefix, id), CongestionControl::Block, true).await?,
            // Events are rare and also visible in the states' mode: never worth a stall.
            // Its own event key: under the ACL an agent can speak only for itself.
            event: declare(Key::agent_event(prefix, id), CongestionControl::Drop, true).await?,
            leader: None,
            failures: 0,
        })
    }

    /// Publications that failed so far (logged at powers of two).
    pub fn failures(&self) -> u64 {
        self.failures
    }

    fn refollow(&mut self, following: Option<Following>) -> Result<(), AgentError> {
        self.inputs.slot.follow(following);
        if let Some(old) = self.leader.take() {
            old.undeclare().wait().map_err(z)?;
        }
        if let Some(f) = following {
            self.leader = Some(follow(&self.session, &self.prefix, f.leader, &self.inputs)?);
            if f.backfill {
                self.backfill(f.leader, f.epoch)?;
            }
        }
        Ok(())
    }

    /// Fetches the leader's history into the slot (after the subscription is declared, so
    /// nothing falls between the two). Blocks the stepping thread: lockstep only.
    fn backfill(&self, leader: AgentId, epoch: u64) -> Result<(), AgentError> {
        let selector = format!("{}?epoch={epoch}", Key::history(&self.prefix, leader));
        let replies = self
            .session
            .get(selector.as_str())
            .consolidation(ConsolidationMode::None)
            .timeout(HISTORY_TIMEOUT)
            .wait()
            .map_err(z)?;
        let mut received = 0;
        while let Ok(reply) = replies.recv() {
            let Ok(sample) = reply.result() else { continue };
            let (key, payload) = (sample.key_expr().as_str(), sample.payload().to_bytes());
            if let Some(state) = checked_state(key, &payload, &self.inputs.decode) {
                self.inputs.slot.offer(&state, Instant::now());
                received += 1;
            }
        }
        tracing::info!(%leader, received, "leader history fetched");
        Ok(())
    }

    fn publish_lockstep(&mut self, epoch: u64, bytes: Vec<u8>) -> Result<(), AgentError> {
        {
            let mut history = lock(&self.history);
            if history.len() == HISTORY_STATES {
                history.pop_front();
            }
            history.push_back((epoch, bytes.clone()));
        }
        self.state_lockstep.put(bytes).wait().map_err(z)
    }
}

impl Sink for Link {
    fn send(&mut self, msg: Outgoing) {
        let result = match msg {
            Outgoing::State { state, reliable } => {
                let bytes = wire::encode(&*state);
                let beacon = self.beacons.due(&state).then(|| bytes.clone());
                let sent = if reliable {
                    self.publish_lockstep(state.epoch, bytes)
                } else {
                    self.state_realtime.put(bytes).wait().map_err(z)
                };
                match beacon {
                    Some(bytes) => sent.and(self.beacon.put(bytes).wait().map_err(z)),
                    None => sent,
                }
            }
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
