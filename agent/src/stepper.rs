//! The stepping thread: owns the simulated vehicle and steps it. It reads commands
//! (assignments, ticks, lifecycle events) from a std channel, leader samples from the
//! [`LeaderSlot`], and hands what it publishes to its [`Sink`] (zenoh, without a queue).
//!
//! - **Lockstep**: a `ClockTick { step: s }` means "compute every step up to `s`", then
//!   acknowledge. One tick covers a window of several exchange periods (the coordinator picks
//!   it), so the barrier is paid once per window, not once per exchange. A follower at step
//!   `k` uses the leader sample of the newest publishing step `j <= k - 1` (offline:
//!   `LeaderLink::new(1, publish_every)`) and waits for it (bounded by `lockstep_wait`), which
//!   makes the run deterministic however far ahead the leader is. A command arriving during
//!   that wait interrupts it; the window resumes after the command is handled.
//!   Between windows the agent waits for the next tick; waiting longer than a heartbeat (the
//!   coordinator is slow or gone) it repeats its last exchange state every heartbeat, so that
//!   a restarted coordinator sees where the mission stands and adopts it.
//! - **Realtime**: steps run on the wall clock from the moment the mission's `Running` event
//!   arrives. The thread wakes once per exchange period (`publish_every_steps` control steps)
//!   and catches up every control step that is due, holding the newest leader sample over the
//!   wake (sample-and-hold between exchanges, as the offline runner models it). Waking at the
//!   exchange rate rather than at 1 kHz is what lets 100 agents share two cores. Behind by more
//!   than `leader_timeout_ms` (the process stood still: stopped, starved), it skips the missed
//!   steps instead, and goes on from where it stood: they would be flown blind.
//! - **Modes and failsafes** are decided by [`ModeMachine`] (`mode`), a pure state machine
//!   this thread feeds with mission time: the leader's age (realtime followers: older than
//!   `leader_timeout_ms`, or none that long after the start or the last assignment, is stale;
//!   a sample is as old as the time since it arrived or its step's lag behind this agent's
//!   mission clock, whichever is longer, so a steady but delayed stream is stale too),
//!   the neighbours' states on exchange steps, e-stops, the geofence and the hold timeout.
//!   Every control step flies what it says ([`Guidance`]).
//! - **Own clock**: a lockstep agent that starts landing leaves the coordinator's clock (it
//!   acknowledges ticks at once from then on) and steps on the wall clock like a realtime one,
//!   so it lands even when the coordinator is dead. A landing runs past the mission's end.

use std::sync::mpsc::{Receiver, RecvTimeoutError, TryRecvError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use control::Target;
use sim::fleet::{Agent, Role as SimRole, StepOutcome};
use wire::{
    AgentId, Assignment, ClockMode, ClockTick, DecodeStats, Event, Health, Lifecycle, Mode, Role, TickAck,
};

use crate::flight::Plan;
use crate::link::{
    CurrentAssignment, EStopLatch, Following, InputCounters, LeaderSlot, Neighbours, Outgoing, Received,
    Sink, Waited, LOCKSTEP_KEEP, REALTIME_KEEP,
};
use crate::mode::{Aloft, Guidance, ModeMachine};
use crate::telemetry::{self, Header};
use crate::transition;

mod clocks;

/// Commands the stepping thread's queue holds at most; beyond it the newest is dropped and
/// counted (`Health::dropped_commands`). Far more than ever queue in practice: assignments come
/// every 0.5 s at most, ticks one per window, lifecycle events a few per mission.
pub const COMMAND_QUEUE: usize = 1024;

/// What the network side hands the stepping thread, in arrival order.
#[derive(Debug, Clone)]
pub enum Command {
    Assign(Box<Assignment>),
    Tick(ClockTick),
    Lifecycle {
        mission: u64,
        state: Lifecycle,
    },
    /// An e-stop is in the [`EStopLatch`] (the latch holds it, so losing this wake-up loses
    /// nothing).
    EStop,
    Shutdown,
}

/// What the stepping thread reads besides its command queue, shared with the zenoh callbacks.
#[derive(Debug, Clone)]
pub struct Inputs {
    pub slot: Arc<LeaderSlot>,
    pub neighbours: Arc<Neighbours>,
    pub estop: Arc<EStopLatch>,
    pub decode: Arc<DecodeStats>,
    pub counters: Arc<InputCounters>,
    pub current: Arc<CurrentAssignment>,
}

impl Inputs {
    #[must_use]
    pub fn new(id: AgentId) -> Self {
        Self {
            slot: Arc::default(),
            neighbours: Arc::new(Neighbours::new(id)),
            estop: Arc::default(),
            decode: Arc::new(DecodeStats::new()),
            counters: Arc::default(),
            current: Arc::default(),
        }
    }
}

/// Timing knobs of the stepping thread.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    /// Heartbeat period while not flying.
    pub heartbeat: Duration,
    /// Longest wait for a leader sample in lockstep before stepping without it.
    pub lockstep_wait: Duration,
    /// Fault injection: stop the thread (and so the agent) once this step is computed.
    pub exit_after_step: Option<u64>,
}

/// One mission being flown.
struct Flight {
    plan: Plan,
    agent: Agent,
    next_k: u64,
    machine: ModeMachine,
    /// Hover target used before any leader sample.
    hold: Target,
    /// Realtime (or own clock): when step 0 was due.
    started: Option<Instant>,
    /// A lockstep flight that left the coordinator's clock to land.
    own_clock: bool,
    /// Start of the current epoch, for the leader age before any sample arrived.
    since: Instant,
    /// Lockstep: the leader changed and none of its samples arrived yet. Its samples start
    /// wherever it took over, so the first wait is for any of them, later ones for exactly the
    /// sample each step needs.
    new_leader: bool,
    /// Lockstep: the newest tick, while its steps are not all computed and acknowledged.
    horizon: Option<u64>,
    /// Lockstep: the step waiting for a leader sample and since when, so that interruptions
    /// (a re-sent assignment every 500 ms) do not restart the wait's timeout.
    waiting: Option<(u64, Instant)>,
    last: Option<StepOutcome>,
    /// The newest state published on an exchange step: a lockstep flight waiting for its next
    /// tick repeats it as its heartbeat.
    last_state: Option<wire::AgentState>,
    /// A reform's move into this epoch's slot, from the step the assignment was taken.
    transition: Option<transition::Active>,
}

impl Flight {
    fn is_follower(&self) -> bool {
        matches!(self.agent.role, SimRole::Follower(_))
    }
    fn dt(&self) -> f64 {
        self.plan.assignment.dt_s
    }
    fn mode(&self) -> Mode {
        self.machine.mode()
    }
    fn now_s(&self) -> f64 {
        self.next_k as f64 * self.dt()
    }
    /// Steps run on the wall clock: realtime, or a lockstep flight that left the clock.
    fn wall_clock(&self) -> bool {
        self.own_clock || self.plan.assignment.clock == ClockMode::Realtime
    }
    /// The last step to compute (exclusive): the mission's, unless landing.
    fn end_k(&self) -> u64 {
        if self.machine.is_down() {
            u64::MAX
        } else {
            self.plan.steps
        }
    }
}

pub struct Stepper<S: Sink> {
    id: AgentId,
    commands: Receiver<Command>,
    slot: Arc<LeaderSlot>,
    neighbours: Arc<Neighbours>,
    estop: Arc<EStopLatch>,
    counters: Arc<InputCounters>,
    current: Arc<CurrentAssignment>,
    sink: S,
    /// Whose samples the slot accepts (followers).
    following: Option<Following>,
    decode: Arc<DecodeStats>,
    timing: Timing,
    flight: Option<Flight>,
    /// Newest `(mission, epoch)` accepted, so older assignments are ignored.
    newest: (u64, u64),
    seq: u64,
    missed: u64,
    leader_age_ms: Option<u32>,
    last_heartbeat: Option<Instant>,
    /// The last realtime wake, and since when this agent has woken without a stall (longer
    /// than `leader_timeout_ms` between wakes: the process itself stood still, e.g. it was
    /// stopped; shorter gaps of a starved CPU do not count). An isolated leader is one that
    /// heard nobody while it ran.
    last_wake: Option<Instant>,
    awake_since: Option<Instant>,
}

impl<S: Sink> Stepper<S> {
    pub fn new(id: AgentId, commands: Receiver<Command>, inputs: Inputs, sink: S, timing: Timing) -> Self {
        Self {
            id,
            commands,
            slot: inputs.slot,
            neighbours: inputs.neighbours,
            estop: inputs.estop,
            counters: inputs.counters,
            current: inputs.current,
            sink,
            following: None,
            decode: inputs.decode,
            timing,
            flight: None,
            newest: (0, 0),
            seq: 0,
            missed: 0,
            leader_age_ms: None,
            last_heartbeat: None,
            last_wake: None,
            awake_since: None,
        }
    }

    /// Runs until `Command::Shutdown` or until the command channel closes; gives the sink back.
    pub fn run(mut self) -> S {
        loop {
            let now = Instant::now();
            let wait = if self.lockstep_due() {
                Duration::ZERO
            } else {
                self.next_wake(now).saturating_duration_since(now)
            };
            match self.commands.recv_timeout(wait) {
                Ok(Command::Shutdown) | Err(RecvTimeoutError::Disconnected) => break,
                Ok(cmd) => self.handle(cmd),
                Err(RecvTimeoutError::Timeout) => {}
            }
            // Everything that arrived meanwhile, so a lockstep window starts (or resumes after
            // an interrupt) with the newest assignment.
            self.slot.clear_interrupt();
            loop {
                match self.commands.try_recv() {
                    Ok(Command::Shutdown) | Err(TryRecvError::Disconnected) => return self.stopped(),
                    Ok(cmd) => self.handle(cmd),
                    Err(TryRecvError::Empty) => break,
                }
            }
            // The latch, not only its wake-up command (which a full queue may have dropped).
            self.apply_estop();
            self.lockstep();
            self.realtime(Instant::now());
            self.heartbeat(Instant::now());
            if self.flight.as_ref().is_some_and(|f| self.fault_exit(f)) {
                tracing::warn!(
                    step = self.timing.exit_after_step,
                    "fault injection: leaving after this step"
                );
                break;
            }
        }
        self.stopped()
    }

    fn stopped(self) -> S {
        tracing::info!(agent = %self.id, "stepping thread stopped");
        self.sink
    }

    fn handle(&mut self, cmd: Command) {
        match cmd {
            Command::Assign(a) => self.assign(*a),
            Command::Tick(t) => self.tick(t),
            Command::Lifecycle { mission, state } => self.lifecycle(mission, state),
            Command::EStop => self.apply_estop(),
            Command::Shutdown => {}
        }
    }

    fn next_wake(&self, now: Instant) -> Instant {
        let beat = self.last_heartbeat.map_or(now, |t| t + self.timing.heartbeat);
        match &self.flight {
            Some(f) if f.machine.is_stepping() => match f.started {
                Some(t0) => {
                    let e = f.plan.publish_every;
                    let wake_step = f.next_k.div_ceil(e) * e;
                    t0 + Duration::from_secs_f64(wake_step as f64 * f.dt())
                }
                None => now + self.timing.heartbeat,
            },
            _ => beat,
        }
    }

    fn header(&mut self, f: Option<&Flight>) -> Header {
        self.seq += 1;
        let decode = self.decode.snapshot();
        let health = Health {
            decode_errors: decode.total() - decode.rejected,
            missed_deadlines: self.missed,
            leader_age_ms: self.leader_age_ms,
            rejected_payloads: decode.rejected + self.counters.rejected(),
            dropped_commands: self.counters.dropped(),
        };
        match f {
            Some(f) => Header {
                agent: self.id,
                mission: f.plan.assignment.mission,
                epoch: f.plan.assignment.epoch,
                seq: self.seq,
                role: f.plan.assignment.role,
                mode: f.mode(),
                health,
            },
            None => Header {
                agent: self.id,
                mission: 0,
                epoch: 0,
                seq: self.seq,
                role: Role::Unassigned,
                mode: Mode::Idle,
                health,
            },
        }
    }

    /// Publishes what the mode machine has to say.
    fn events(&mut self, f: &mut Flight) {
        while let Some(kind) = f.machine.poll_event() {
            let a = &f.plan.assignment;
            tracing::info!(?kind, mission = a.mission, "failsafe event");
            self.sink.send(Outgoing::Event(Event {
                mission: a.mission,
                epoch: a.epoch,
                time_s: f.next_k as f64 * a.dt_s,
                kind,
            }));
        }
    }

    fn assign(&mut self, a: Assignment) {
        if a.agent != self.id || (a.mission, a.epoch) <= self.newest {
            tracing::debug!(mission = a.mission, epoch = a.epoch, "ignoring an older or foreign assignment");
            return;
        }
        let plan = match Plan::new(&a) {
            Ok(plan) => plan,
            Err(error) => {
                tracing::warn!(%error, mission = a.mission, "cannot fly assignment");
                return;
            }
        };
        self.newest = (a.mission, a.epoch);
        let now = Instant::now();
        let same_mission = self.flight.as_ref().is_some_and(|f| f.plan.assignment.mission == a.mission);
        let flight = match self.flight.take() {
            Some(mut f) if same_mission => {
                if let Err(error) = plan.retarget(&mut f.agent) {
                    tracing::warn!(%error, "cannot retarget");
                    self.flight = Some(f);
                    return;
                }
                let s = f.agent.vehicle.state;
                f.machine.handle_reassigned(a.failsafe);
                self.events(&mut f);
                f.hold = Target::hold(s.p, s.zeta[2]);
                f.new_leader = f.plan.assignment.leader != a.leader;
                f.plan = plan;
                f.since = now;
                f.transition = a.transition.map(|t| transition::Active { transition: t, start_k: f.next_k });
                f
            }
            _ => match plan.fresh_agent() {
                Ok(agent) => {
                    let s = agent.vehicle.state;
                    Flight {
                        plan,
                        agent,
                        next_k: 0,
                        machine: ModeMachine::new(self.id, a.failsafe),
                        hold: Target::hold(s.p, s.zeta[2]),
                        started: None,
                        own_clock: false,
                        since: now,
                        new_leader: false,
                        horizon: None,
                        waiting: None,
                        last: None,
                        last_state: None,
                        transition: None,
                    }
                }
                Err(error) => {
                    tracing::warn!(%error, "cannot build the agent");
                    return;
                }
            },
        };
        tracing::info!(mission = a.mission, epoch = a.epoch, role = ?a.role, leader = %a.leader, k = flight.next_k, "assignment");
        self.refollow(&a, same_mission);
        self.current.set(wire::encode(&a));
        self.flight = Some(flight);
        self.last_heartbeat = None;
        self.heartbeat(now);
    }

    /// Follows the assignment's leader. The same leader keeps its subscription and samples (a
    /// lockstep window in progress needs them); a new one accepts only states of this epoch on,
    /// not those it published before it led. Applied before the state below goes out: the
    /// coordinator starts the mission only once it saw this epoch reported.
    fn refollow(&mut self, a: &Assignment, mid_flight: bool) {
        let lockstep = a.clock == ClockMode::Lockstep;
        let keep = if lockstep { LOCKSTEP_KEEP } else { REALTIME_KEEP };
        let following = (a.role == Role::Follower).then(|| match self.following {
            Some(f) if f.leader == a.leader && f.mission == a.mission => f,
            _ => Following {
                leader: a.leader,
                mission: a.mission,
                epoch: a.epoch,
                keep,
                backfill: lockstep && mid_flight,
            },
        });
        if following != self.following {
            self.following = following;
            self.sink.send(Outgoing::Follow(following));
        }
    }

    fn lifecycle(&mut self, mission: u64, state: Lifecycle) {
        let Some(f) = self.flight.as_mut().filter(|f| f.plan.assignment.mission == mission) else { return };
        match state {
            Lifecycle::Running if f.mode() == Mode::Waiting => {
                f.machine.handle_start();
                f.since = Instant::now();
                if f.plan.assignment.clock == ClockMode::Realtime {
                    f.started = Some(f.since);
                }
                tracing::info!(mission, "running");
            }
            Lifecycle::Completed | Lifecycle::Aborted if f.mode() != Mode::Done => {
                f.machine.handle_finished();
                if !f.own_clock {
                    f.horizon = None;
                }
                if !f.machine.is_down() {
                    self.following = None;
                    self.sink.send(Outgoing::Follow(None));
                }
                self.last_heartbeat = None;
                tracing::info!(mission, ?state, "mission over");
            }
            _ => {}
        }
    }

    /// Applies a latched e-stop to the flight, if any. A flight that starts landing leaves the
    /// lockstep clock (acknowledging the tick in progress) and says so at once, without waiting
    /// for the next exchange step: an operator watches for it.
    fn apply_estop(&mut self) {
        let Some(action) = self.estop.take() else { return };
        let Some(mut f) = self.flight.take() else {
            tracing::info!(?action, "e-stop while idle: nothing to stop");
            return;
        };
        tracing::warn!(?action, "e-stop");
        let state = f.agent.vehicle.state;
        f.machine.handle_estop(f.now_s(), &state, action);
        self.events(&mut f);
        self.take_own_clock(&mut f, Instant::now());
        let h = self.header(Some(&f));
        let msg = telemetry::heartbeat(&h, f.next_k, f.dt(), &state);
        self.sink.send(Outgoing::State { state: Box::new(msg), reliable: false });
        self.flight = Some(f);
    }

    /// A landing flight steps on the wall clock from now on (see the module docs).
    fn take_own_clock(&mut self, f: &mut Flight, now: Instant) {
        if !f.machine.is_stepping() {
            return;
        }
        if f.started.is_none() || !f.wall_clock() {
            f.started = now.checked_sub(Duration::from_secs_f64(f.now_s()));
            f.started.get_or_insert(now);
        }
        if f.plan.assignment.clock == ClockMode::Lockstep && !f.own_clock {
            f.own_clock = true;
            if let Some(step) = f.horizon.take() {
                let mission = f.plan.assignment.mission;
                self.sink.send(Outgoing::Ack(TickAck { mission, agent: self.id, step }));
            }
        }
    }

    /// Control step `k` towards `track` (the target of normal flight), as the mode machine
    /// guides it. Neighbours are looked at on exchange steps, when fresh states arrive.
    fn step(&mut self, f: &mut Flight, k: u64, track: &Target) {
        let dt = f.dt();
        let now_s = k as f64 * dt;
        let here = f.agent.vehicle.state;
        let exchange = k.is_multiple_of(f.plan.publish_every);
        if exchange {
            let a = &f.plan.assignment;
            let aloft = Aloft::new(&a.failsafe, a.leader_timeout_ms);
            let neighbours = self.neighbours.at(a.mission, now_s, &aloft);
            f.machine.handle_neighbours(now_s, &here, &neighbours);
        }
        let outcome = match f.machine.guide(now_s, &here, *track) {
            Guidance::Fly(target) => f.agent.step(k, &target, dt),
            Guidance::Idle => f.agent.step_idle(k, &Target::hold(here.p, here.zeta[2]), dt),
        };
        if outcome.fault {
            tracing::error!(k, "non-finite controller command: hover thrust flown");
            f.machine.handle_fault(now_s, &here);
        }
        self.events(f);
        if f.machine.is_down() {
            self.take_own_clock(f, Instant::now());
        }
        f.next_k = k + 1;
        if exchange {
            let h = self.header(Some(f));
            let reliable = f.plan.assignment.clock == ClockMode::Lockstep;
            let state = Box::new(telemetry::from_outcome(&h, k, dt, &outcome));
            f.last_state = Some((*state).clone());
            self.sink.send(Outgoing::State { state, reliable });
        }
        f.last = Some(outcome);
        if f.next_k >= f.plan.steps && !f.machine.is_down() {
            f.machine.handle_finished();
        }
        if !f.machine.is_stepping() {
            self.last_heartbeat = None;
        }
    }

    /// Heartbeat state while not stepping, so the coordinator sees the agent and its epoch. A
    /// lockstep flight waiting for its next tick (the coordinator may be gone) repeats its last
    /// exchange state instead, unchanged but for `seq`: the step it reports tells a restarted
    /// coordinator where the clock stands, and a follower that receives it again either holds
    /// that step already or gets the very same sample, so the flight stays deterministic.
    fn heartbeat(&mut self, now: Instant) {
        let Some(f) = self.flight.as_ref().filter(|f| f.machine.is_stepping()) else {
            return self.idle_heartbeat(now);
        };
        let waiting_for_tick = !f.wall_clock() && f.horizon.is_none();
        if !waiting_for_tick || self.last_heartbeat.is_some_and(|t| now < t + self.timing.heartbeat) {
            return;
        }
        let Some(mut state) = f.last_state.clone() else { return };
        self.last_heartbeat = Some(now);
        self.seq += 1;
        state.seq = self.seq;
        self.sink.send(Outgoing::State { state: Box::new(state), reliable: false });
    }

    fn idle_heartbeat(&mut self, now: Instant) {
        if self.last_heartbeat.is_some_and(|t| now < t + self.timing.heartbeat) {
            return;
        }
        self.last_heartbeat = Some(now);
        let flight = self.flight.take();
        let h = self.header(flight.as_ref());
        let msg = match &flight {
            Some(f) => telemetry::heartbeat(&h, f.next_k, f.dt(), &f.agent.vehicle.state),
            None => telemetry::heartbeat(&h, 0, 1e-3, &plant::State::default()),
        };
        self.flight = flight;
        self.sink.send(Outgoing::State { state: Box::new(msg), reliable: false });
    }
}
