//! The coordinator's decisions without I/O (the shape of `quinn-proto`): what arrives goes in
//! through `handle_*(now, ..)`, what is to be done comes out of [`Core::poll_action`]; time is
//! an argument, never read inside. `handlers` is the zenoh shell around it, and the tests below
//! drive it transition by transition without processes, threads or sleeps.
//!
//! Election rule: the first leader is the requested one, else the lowest live `AgentId`. When
//! the leader's liveliness token goes, the new leader is the lowest live `AgentId` among the
//! mission's remaining followers; the formation is recomputed for one follower less under a new
//! epoch (an `Assignment` to every member and a `LeaderChanged` event). A lost follower is only
//! dropped: the others keep flying unchanged.
//!
//! Return rule: a lost member that is back in the roster and reports a state of the running
//! (realtime) mission under the current or an older epoch, e.g. a leader that hung or was cut
//! off for longer than the lease and was replaced, or a follower that was dropped, is
//! readmitted as the last follower under a new epoch (an `Assignment` to every member and a
//! `FormationChanged` event), so that it stops leading a superseded epoch and one epoch is in
//! force again. It takes the slot of the mission's formation (laid out for one follower more)
//! that no member holds, usually its own, so nobody else moves; when the formation laid out
//! again does not contain every member's current slot (a ring re-laid for fewer), every
//! follower takes the slot of its place in the order.
//!
//! Reform rule (`MissionRequest::Reform`, [`crate::plan::reform`]): only the members of an
//! active mission take part. A requested leader must be a live member. The new formation (or
//! the current one) is laid out under a new epoch: an `Assignment` to every member,
//! `LeaderChanged` when the leader changed, then `FormationChanged`, and the reply `Reformed`.
//! The new formation becomes the mission's, so a later leader loss re-plans from it. In
//! lockstep a reform waits for the tick window in flight to be acknowledged and takes effect
//! (and is answered) before the next tick: every agent then switches at the same step.
//!
//! Transitions (reform and re-election, [`crate::transition`]): the members flying on are
//! assigned to the new slots by minimum total squared travel (Hungarian), and every assignment
//! carries the move from the old slot, flown on one minimum-jerk profile whose fastest member
//! peaks at `transition_speed_mps` ([`crate::transition::TRANSITION_SPEED_MPS`] by default; 0
//! jumps at once, the behaviour before transitions).
//!
//! Retries (`wire::session::request_until_answered`: a client resends a command whose answer
//! was lost): a start equal to the active mission's start request gets that first answer; a
//! stop of an aborted mission answers `Stopped`; a reform equal to the one in force (no epoch
//! since) gets its answer again. A retried command never makes a second mission or epoch.
//!
//! Restart: a coordinator that finds agents flying a mission it does not know (it was
//! restarted) adopts it from their states ([`ADOPT_SETTLE`]): the mission number, epoch, leader
//! and followers as reported, `Running`; it asks every member for the assignment it flies
//! ([`Action::Ask`]) and rebuilds the plan from them (`plan::from_assignments`), so that an
//! adopted mission is reformed, re-elected and completed like any other; a lockstep mission's
//! clock resumes from the newest step a member reported (lockstep agents repeat their last
//! state while they wait for a tick). Members that do not answer within [`ADOPT_ASK_TIMEOUT`]
//! leave the mission adopted without a plan: realtime, status, stop and completion only. Start
//! requests wait [`STARTUP`] after the start (and while a mission is being adopted), so that a
//! client's retry of a start the old coordinator accepted finds that mission, not a second one.

use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

use wire::{
    AgentId, AgentState, AgentStatus, Assignment, BreachAction, ClockMode, ClockTick, EStop, EStopAction,
    EventKind, FormationSpec, Lifecycle, MissionReply, MissionRequest, MissionSpec, Mode, Role, StatusReport,
    TickAck,
};

mod adopt;
mod epochs;

use crate::mission::Mission;
use crate::plan::{plan, DT_S};
use adopt::Adopting;

/// Re-send assignments that were not acknowledged (by a state of the epoch) after this long.
pub const RESEND: Duration = Duration::from_millis(500);
/// Give up a mission whose agents did not all report ready in this time.
pub const ASSIGN_TIMEOUT: Duration = Duration::from_secs(10);
/// Re-send a lockstep tick nobody answered (a lost message) after this long; longer than a
/// window of many agents takes to compute.
pub const TICK_RESEND: Duration = Duration::from_secs(5);
/// A realtime mission completes at the latest this long after its duration.
pub const COMPLETION_GRACE: Duration = Duration::from_secs(5);
/// Start requests wait this long after the coordinator started: agents in flight publish every
/// exchange period, idle ones every heartbeat (200 ms), so a running mission is seen by then.
pub const STARTUP: Duration = Duration::from_secs(1);
/// States of an unknown running mission are collected this long before it is adopted, so
/// that every member (one exchange period or heartbeat each) is in it.
pub const ADOPT_SETTLE: Duration = Duration::from_millis(300);
/// An unknown mission whose leader never reports in this time is not adopted.
pub const ADOPT_GIVE_UP: Duration = Duration::from_secs(2);
/// The members of a mission being adopted answer [`Action::Ask`] within this, or it is adopted
/// without a plan (one round trip each; generous for a loaded machine).
pub const ADOPT_ASK_TIMEOUT: Duration = Duration::from_secs(2);

/// Names a request whose reply the shell keeps (the zenoh query) until [`Action::Reply`].
pub type RequestId = u64;

/// What the coordinator wants done, in order.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Put on the agent's assignment key.
    Assign(Box<Assignment>),
    /// Put on the clock key.
    Tick(ClockTick),
    /// Put on the event key.
    Event(wire::Event),
    /// Answer the request.
    Reply { request: RequestId, reply: MissionReply },
    /// Put on the e-stop key: the members of an aborted mission land.
    EStop(EStop),
    /// Ask the agent for the assignment it flies (`Key::Current`); the answer comes back
    /// through [`Core::handle_current`].
    Ask(AgentId),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Config {
    /// Lockstep: control steps per clock tick (>= 1).
    pub window_steps: u64,
    /// Peak speed of a formation transition (m/s); 0 jumps at once.
    pub transition_speed_mps: f64,
}

/// What the coordinator knows of a live agent.
#[derive(Debug, Clone, Default)]
struct Entry {
    last_seen: Option<Instant>,
    /// `(mission, epoch, mode)` of its newest state.
    last: Option<(u64, u64, Mode)>,
}

/// A lockstep reform is applied between two tick windows, when every agent stands at the same
/// step, so that every agent switches at the same step and the run stays deterministic.
#[derive(Debug)]
struct PendingReform {
    request: RequestId,
    mission: u64,
    formation: Option<FormationSpec>,
    leader: Option<AgentId>,
}

pub struct Core {
    config: Config,
    started_at: Instant,
    /// Wall clock at `started_at` (ms since the Unix epoch), for mission numbers.
    unix_ms_at_start: u64,
    roster: BTreeMap<AgentId, Entry>,
    /// The current or most recent mission.
    mission: Option<Mission>,
    last_epoch: u64,
    last_mission: u64,
    pending_reform: Option<PendingReform>,
    /// Start requests that arrived during [`STARTUP`] or an adoption.
    deferred: Vec<(RequestId, MissionSpec)>,
    adopting: Option<Adopting>,
    actions: VecDeque<Action>,
}

fn mission_time_s(m: &Mission, now: Instant) -> f64 {
    match (m.clock(), m.tick, m.running_since) {
        (ClockMode::Lockstep, Some(k), _) => k as f64 * DT_S,
        (ClockMode::Realtime, _, Some(t0)) => now.saturating_duration_since(t0).as_secs_f64(),
        _ => 0.0,
    }
}

impl Core {
    /// `unix_ms`: the wall clock at `now`. Mission numbers grow with it across restarts, so
    /// agents that flew for a previous coordinator never take a new mission for an old one.
    pub fn new(config: Config, now: Instant, unix_ms: u64) -> Self {
        Self {
            config,
            started_at: now,
            unix_ms_at_start: unix_ms,
            roster: BTreeMap::new(),
            mission: None,
            last_epoch: 0,
            last_mission: 0,
            pending_reform: None,
            deferred: Vec::new(),
            adopting: None,
            actions: VecDeque::new(),
        }
    }

    /// The current or most recent mission.
    pub fn mission(&self) -> Option<&Mission> {
        self.mission.as_ref()
    }

    pub fn roster(&self) -> impl Iterator<Item = AgentId> + '_ {
        self.roster.keys().copied()
    }

    /// The next thing to do, oldest first.
    pub fn poll_action(&mut self) -> Option<Action> {
        self.actions.pop_front()
    }

    pub fn handle_presence(&mut self, now: Instant, agent: AgentId, alive: bool) {
        if alive {
            if self.roster.insert(agent, Entry::default()).is_none() {
                self.publish(now, EventKind::AgentJoined(agent));
            }
            return;
        }
        if self.roster.remove(&agent).is_none() {
            return;
        }
        self.publish(now, EventKind::AgentLost(agent));
        let Some(m) = self.mission.as_mut().filter(|m| m.is_active()) else { return };
        if agent == m.leader {
            return self.reelect(now, agent);
        }
        if let Some(i) = m.followers.iter().position(|f| *f == agent) {
            m.followers.remove(i);
            if i < m.geometries.len() {
                m.geometries.remove(i);
            }
            tracing::info!(%agent, "follower lost: dropped, the others keep flying");
            self.advance(now);
        }
    }

    /// A request; `Err` is the reason it cannot be read (it did not decode or is out of
    /// bounds), answered as a refusal.
    pub fn handle_request(
        &mut self,
        now: Instant,
        request: RequestId,
        decoded: Result<MissionRequest, String>,
    ) {
        let reply = match decoded {
            Err(reason) => MissionReply::Refused { reason },
            Ok(MissionRequest::Start(spec)) if self.learning(now) => {
                self.deferred.push((request, spec));
                return;
            }
            Ok(MissionRequest::Start(spec)) => self.start(now, spec),
            Ok(MissionRequest::Stop { mission }) => self.stop(now, mission),
            Ok(MissionRequest::Status { mission }) => self.status(now, mission),
            Ok(MissionRequest::Reform { mission, formation, leader }) if self.tick_in_flight() => {
                let later = PendingReform { request, mission, formation, leader };
                if let Some(earlier) = self.pending_reform.replace(later) {
                    let reason = "replaced by a later reform request before it took effect".to_owned();
                    self.reply(earlier.request, MissionReply::Refused { reason });
                }
                return;
            }
            Ok(MissionRequest::Reform { mission, formation, leader }) => {
                self.reform(now, mission, formation.as_ref(), leader)
            }
        };
        self.reply(request, reply);
    }

    pub fn handle_state(&mut self, now: Instant, s: &AgentState) {
        if let Some(e) = self.roster.get_mut(&s.agent) {
            e.last_seen = Some(now);
            e.last = Some((s.mission, s.epoch, s.mode));
        }
        let in_roster = self.roster.contains_key(&s.agent);
        let Some(m) = self.mission.as_mut().filter(|m| m.is_active() && m.id == s.mission) else {
            return self.learn(now, s);
        };
        m.observe(s);
        let returning = m.lifecycle == Lifecycle::Running
            && in_roster
            && s.epoch <= m.epoch
            && m.role_of(s.agent) == Role::Unassigned
            && matches!(s.mode, Mode::Flying | Mode::Hold);
        if returning {
            return self.readmit(now, s.agent);
        }
        match (m.lifecycle, m.clock()) {
            (Lifecycle::Assigning, _) if s.mode == Mode::Waiting => self.maybe_run(now),
            (Lifecycle::Running, ClockMode::Realtime) if s.mode == Mode::Done => self.maybe_complete(now),
            _ => {}
        }
    }

    /// A member reported leaving its geofence (`GeofenceBreach`, published by that agent). With
    /// `on_breach = abort` every member lands (an e-stop naming them, before the `Aborted` event,
    /// so that they land rather than stop where they are) and the mission is aborted; `hold` and
    /// `land` concern only that agent, which handles them itself.
    pub fn handle_breach(&mut self, now: Instant, mission: u64, agent: AgentId, action: BreachAction) {
        let Some(m) = self.mission.as_ref().filter(|m| m.is_active() && m.id == mission) else { return };
        if action != BreachAction::Abort || !m.members().contains(&agent) {
            return;
        }
        let estop = EStop { agents: Some(m.members()), action: EStopAction::Land };
        self.actions.push_back(Action::EStop(estop));
        let why = format!("agent {agent} left the geofence (on_breach = abort)");
        self.finish(now, Lifecycle::Aborted, &why);
    }

    pub fn handle_ack(&mut self, now: Instant, ack: TickAck) {
        let Some(m) =
            self.mission.as_mut().filter(|m| m.lifecycle == Lifecycle::Running && m.id == ack.mission)
        else {
            return;
        };
        // Members only: acks of other ids would grow the set without bound.
        if m.tick == Some(ack.step) && m.role_of(ack.agent) != Role::Unassigned {
            m.acked.insert(ack.agent);
            self.advance(now);
        }
    }

    /// Housekeeping, at least every 50 ms: adoption, deferred starts, re-sends, timeouts.
    pub fn handle_timeout(&mut self, now: Instant) {
        self.maybe_adopt(now);
        if !self.learning(now) {
            for (request, spec) in std::mem::take(&mut self.deferred) {
                let reply = self.start(now, spec);
                self.reply(request, reply);
            }
        }
        let Some(m) = self.mission.as_mut().filter(|m| m.is_active()) else { return };
        if m.lifecycle == Lifecycle::Assigning && now.saturating_duration_since(m.created_at) > ASSIGN_TIMEOUT
        {
            let missing = self.unconfirmed();
            return self.finish(now, Lifecycle::Aborted, &format!("agents {missing:?} did not report ready"));
        }
        if now.saturating_duration_since(m.assigned_at) > RESEND {
            m.assigned_at = now;
            for agent in self.unconfirmed() {
                tracing::debug!(%agent, "re-sending assignment");
                self.assign(agent);
            }
        }
        let Some(m) = self.mission.as_ref() else { return };
        let overdue = match (m.duration(), m.running_since) {
            (Some(d), Some(t0)) => now.saturating_duration_since(t0) > d.saturating_add(COMPLETION_GRACE),
            _ => false,
        };
        let tick = ClockTick { mission: m.id, epoch: m.epoch, step: m.tick.unwrap_or(0) };
        let tick_lost = now.saturating_duration_since(m.tick_sent_at) > TICK_RESEND;
        match (m.lifecycle, m.clock(), m.tick) {
            (Lifecycle::Running, ClockMode::Realtime, _) if overdue => {
                self.finish(now, Lifecycle::Completed, "duration elapsed (some agents never reported done)")
            }
            (Lifecycle::Running, ClockMode::Realtime, _) if m.plan.is_none() => self.maybe_complete(now),
            (Lifecycle::Running, ClockMode::Lockstep, Some(step)) if tick_lost => {
                tracing::warn!(step, "tick not acknowledged by everyone: re-sending");
                if let Some(m) = self.mission.as_mut() {
                    m.tick_sent_at = now;
                }
                self.actions.push_back(Action::Tick(tick));
            }
            _ => {}
        }
    }

    /// Aborts the running mission (the coordinator is shutting down on request; a crash
    /// leaves it to the agents and to the next coordinator's adoption).
    pub fn shutdown(&mut self, now: Instant) {
        if self.mission.as_ref().is_some_and(Mission::is_active) {
            self.finish(now, Lifecycle::Aborted, "coordinator shutting down");
        }
    }

    /// The wall clock at `now` (ms since the Unix epoch), from the one read at the start.
    fn unix_ms(&self, now: Instant) -> u64 {
        let since_start_ms = u64::try_from(now.saturating_duration_since(self.started_at).as_millis());
        self.unix_ms_at_start.saturating_add(since_start_ms.unwrap_or(u64::MAX))
    }

    fn publish(&mut self, now: Instant, kind: EventKind) {
        let (mission, epoch, time_s) = self
            .mission
            .as_ref()
            .map_or((0, self.last_epoch, 0.0), |m| (m.id, m.epoch, mission_time_s(m, now)));
        tracing::info!(mission, epoch, ?kind, "event");
        self.actions.push_back(Action::Event(wire::Event { mission, epoch, time_s, kind }));
    }

    fn reply(&mut self, request: RequestId, reply: MissionReply) {
        self.actions.push_back(Action::Reply { request, reply });
    }

    fn assign(&mut self, agent: AgentId) {
        if let Some(a) = self.mission.as_ref().and_then(|m| m.assignment(agent)) {
            self.actions.push_back(Action::Assign(Box::new(a)));
        }
    }

    fn assign_all(&mut self) {
        for agent in self.mission.as_ref().map(Mission::members).unwrap_or_default() {
            self.assign(agent);
        }
    }

    /// Members that have not reported a state of the current epoch.
    fn unconfirmed(&self) -> Vec<AgentId> {
        let Some(m) = &self.mission else { return Vec::new() };
        let confirmed = |id: &AgentId| {
            self.roster.get(id).and_then(|e| e.last).is_some_and(|(mi, ep, _)| mi == m.id && ep == m.epoch)
        };
        m.members().into_iter().filter(|id| !confirmed(id)).collect()
    }

    fn start(&mut self, now: Instant, spec: MissionSpec) -> MissionReply {
        if let Some(m) = self.mission.as_ref().filter(|m| m.is_active()) {
            // A client retrying the start it sent (its answer was lost) gets that answer again.
            if let Some((_, reply)) = m.started_by.as_ref().filter(|(s, _)| *s == spec) {
                return reply.clone();
            }
            return MissionReply::Refused {
                reason: format!("mission {} is {:?}: stop it first", m.id, m.lifecycle),
            };
        }
        let live: Vec<AgentId> = self.roster.keys().copied().collect();
        // Planning is pure: should it ever panic (a bug), the request is refused and the
        // coordinator keeps its state and keeps serving.
        let planned = std::panic::catch_unwind(|| plan(&spec, &live))
            .unwrap_or_else(|_| Err("internal error while planning the mission (logged)".into()));
        let plan = match planned {
            Ok(plan) => plan,
            Err(reason) => {
                tracing::info!(%reason, "mission refused");
                return MissionReply::Refused { reason };
            }
        };
        self.last_mission = self.unix_ms(now).max(self.last_mission + 1);
        self.last_epoch += 1;
        let mut mission = Mission::new(self.last_mission, self.last_epoch, plan, now);
        mission.window_steps = self.config.window_steps;
        let (id, epoch, leader) = (mission.id, mission.epoch, mission.leader);
        mission.started_by = Some((spec, MissionReply::Accepted { mission: id, epoch, leader }));
        self.mission = Some(mission);
        self.publish(now, EventKind::MissionState(Lifecycle::Created));
        self.publish(now, EventKind::LeaderChanged { old: None, new: leader });
        if let Some(m) = self.mission.as_mut() {
            m.lifecycle = Lifecycle::Assigning;
            m.assigned_at = now;
        }
        self.assign_all();
        self.publish(now, EventKind::MissionState(Lifecycle::Assigning));
        MissionReply::Accepted { mission: id, epoch, leader }
    }

    fn stop(&mut self, now: Instant, mission: u64) -> MissionReply {
        match &self.mission {
            Some(m) if m.id == mission && m.is_active() => {
                self.finish(now, Lifecycle::Aborted, "stopped by request");
                MissionReply::Stopped { mission }
            }
            // Stopped already (a retried stop, or aborted otherwise): the stop holds.
            Some(m) if m.id == mission && m.lifecycle == Lifecycle::Aborted => {
                MissionReply::Stopped { mission }
            }
            Some(m) if m.id == mission => {
                MissionReply::Refused { reason: format!("mission {mission} is already {:?}", m.lifecycle) }
            }
            _ => MissionReply::Refused { reason: format!("unknown mission {mission}") },
        }
    }

    /// The mission's report; with no mission yet, mission 0 in `Created` listing the roster.
    fn status(&self, now: Instant, mission: Option<u64>) -> MissionReply {
        let m = self.mission.as_ref();
        if let Some(asked) = mission.filter(|id| m.is_none_or(|m| m.id != *id)) {
            return MissionReply::Refused { reason: format!("unknown mission {asked}") };
        }
        let agents = self
            .roster
            .iter()
            .map(|(id, e)| AgentStatus {
                agent: *id,
                role: m.filter(|m| m.is_active()).map_or(Role::Unassigned, |m| m.role_of(*id)),
                mode: e.last.map_or(Mode::Idle, |(_, _, mode)| mode),
                last_seen_ms: e.last_seen.map_or(u64::MAX, |t| {
                    u64::try_from(now.saturating_duration_since(t).as_millis()).unwrap_or(u64::MAX)
                }),
            })
            .collect();
        MissionReply::Status(StatusReport {
            mission: m.map_or(0, |m| m.id),
            lifecycle: m.map_or(Lifecycle::Created, |m| m.lifecycle),
            epoch: m.map_or(self.last_epoch, |m| m.epoch),
            leader: m.map(|m| m.leader),
            agents,
        })
    }

    /// Assigning -> Running once every member reported `Waiting` under the current epoch.
    fn maybe_run(&mut self, now: Instant) {
        if !self.unconfirmed().is_empty() {
            return;
        }
        let Some(m) = self.mission.as_mut() else { return };
        m.lifecycle = Lifecycle::Running;
        m.running_since = Some(now);
        let lockstep = m.clock() == ClockMode::Lockstep;
        self.publish(now, EventKind::MissionState(Lifecycle::Running));
        if lockstep {
            self.next_tick(now);
        }
    }

    /// Realtime: completed once every member reported `Done` (a lost member does not count).
    fn maybe_complete(&mut self, now: Instant) {
        let Some(m) = &self.mission else { return };
        let done = |id: &AgentId| match self.roster.get(id) {
            None => m.plan.is_none(),
            Some(e) => e.last.is_some_and(|(mi, _, mode)| mi == m.id && mode == Mode::Done),
        };
        let members = m.members();
        if members.iter().all(done) {
            if members.iter().all(|id| !self.roster.contains_key(id)) {
                return self.finish(now, Lifecycle::Aborted, "every member of the adopted mission is gone");
            }
            self.finish(now, Lifecycle::Completed, "every agent flew its duration");
        }
    }

    /// Lockstep: the next tick once every live member acknowledged the current one.
    fn advance(&mut self, now: Instant) {
        let Some(m) = self
            .mission
            .as_ref()
            .filter(|m| m.lifecycle == Lifecycle::Running && m.clock() == ClockMode::Lockstep)
        else {
            return;
        };
        if m.members().iter().all(|id| m.acked.contains(id) || !self.roster.contains_key(id)) {
            // Assignments go out before the next tick on the same links, so every agent takes
            // the new epoch at the first step of the next window.
            if let Some(p) = self.pending_reform.take() {
                let reply = self.reform(now, p.mission, p.formation.as_ref(), p.leader);
                self.reply(p.request, reply);
            }
            self.next_tick(now);
        }
    }

    /// Lockstep and running with a tick window not yet acknowledged by every live member.
    fn tick_in_flight(&self) -> bool {
        self.mission.as_ref().is_some_and(|m| {
            m.lifecycle == Lifecycle::Running
                && m.clock() == ClockMode::Lockstep
                && m.tick.is_some()
                && !m.members().iter().all(|id| m.acked.contains(id) || !self.roster.contains_key(id))
        })
    }

    fn next_tick(&mut self, now: Instant) {
        let Some(m) = self.mission.as_mut() else { return };
        match m.next_tick(m.tick) {
            None => self.finish(now, Lifecycle::Completed, "every tick acknowledged"),
            Some(step) => {
                m.tick = Some(step);
                m.acked.clear();
                m.tick_sent_at = now;
                let tick = ClockTick { mission: m.id, epoch: m.epoch, step };
                self.actions.push_back(Action::Tick(tick));
            }
        }
    }

    fn finish(&mut self, now: Instant, end: Lifecycle, why: &str) {
        if let Some(p) = self.pending_reform.take() {
            let reason = format!("the mission ended ({why}) before the reform took effect");
            self.reply(p.request, MissionReply::Refused { reason });
        }
        let Some(m) = self.mission.as_mut() else { return };
        m.lifecycle = end;
        let metrics_json = m.metrics_json();
        tracing::info!(mission = m.id, ?end, why, "mission over");
        self.publish(now, EventKind::MissionState(end));
        if end == Lifecycle::Completed {
            self.publish(now, EventKind::Completed { metrics_json });
        }
    }
}

#[cfg(test)]
#[path = "core_tests.rs"]
mod tests;
