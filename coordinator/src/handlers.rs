//! The coordinator task's state and one small handler per [`Event`] arm. Only this task
//! touches the state, so there are no locks.
//!
//! Election rule: the first leader is the requested one, else the lowest live `AgentId`. When
//! the leader's liveliness token goes, the new leader is the lowest live `AgentId` among the
//! mission's remaining followers; the others keep their formation order and get the formation
//! recomputed for one follower less, under a new epoch (an `Assignment` to every member and a
//! `LeaderChanged` event). A lost follower is only dropped: the others keep flying unchanged.
//!
//! Reform rule (`MissionRequest::Reform`, [`crate::plan::reform`]): only the members of an
//! active mission take part. A requested leader must be a live member; if it was a follower,
//! it swaps places with the old leader, who takes its slot in the follower order (and so its
//! geometry), while every other follower keeps its slot. The new formation (or the current one)
//! is laid out on that order, under a new epoch: an `Assignment` to every member,
//! `LeaderChanged` when the leader changed, then `FormationChanged`, and the reply `Reformed`.
//! The new formation becomes the mission's, so a later leader loss re-plans from it. In
//! lockstep a reform waits for the tick window in flight to be acknowledged and takes effect
//! (and is answered) before the next tick: every agent then switches at the same step.

use std::collections::BTreeMap;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use wire::bounds::MAX_AGENTS;
use wire::keys::Key;
use wire::{
    AgentId, AgentState, AgentStatus, BoundError, Bounded, ClockMode, ClockTick, DecodeStats, EventKind,
    Lifecycle, MissionReply, MissionRequest, MissionSpec, Mode, Prefix, Role, StatusReport, TickAck,
};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::Query;
use zenoh::Session;

use crate::events::Event;
use crate::mission::Mission;
use crate::plan::{geometries_for, plan, reform, DT_S};
use crate::CoordinatorError;

/// Re-send assignments that were not acknowledged (by a state of the epoch) after this long.
const RESEND: Duration = Duration::from_millis(500);
/// Give up a mission whose agents did not all report ready in this time.
const ASSIGN_TIMEOUT: Duration = Duration::from_secs(10);
/// Re-send a lockstep tick nobody answered (a lost message) after this long; longer than a
/// window of many agents takes to compute.
const TICK_RESEND: Duration = Duration::from_secs(5);
/// A realtime mission completes at the latest this long after its duration.
const COMPLETION_GRACE: Duration = Duration::from_secs(5);

/// What the coordinator knows of a live agent.
#[derive(Debug, Clone, Default)]
struct Entry {
    last_seen: Option<Instant>,
    /// `(mission, epoch, mode)` of its newest state.
    last: Option<(u64, u64, Mode)>,
}

pub struct Coordinator {
    session: Session,
    prefix: Prefix,
    clock: Publisher<'static>,
    events: Publisher<'static>,
    roster: BTreeMap<AgentId, Entry>,
    /// The current or most recent mission.
    mission: Option<Mission>,
    last_epoch: u64,
    last_mission: u64,
    window_steps: u64,
    /// Lockstep: a reform waiting for the end of the tick window in flight, with its query
    /// (answered once applied).
    pending_reform: Option<PendingReform>,
    decode: DecodeStats,
}

/// A lockstep reform is applied between two tick windows, when every agent stands at the same
/// step, so that every agent switches at the same step and the run stays deterministic.
struct PendingReform {
    query: Query,
    mission: u64,
    formation: Option<wire::FormationSpec>,
    leader: Option<AgentId>,
}

fn z(e: zenoh::Error) -> CoordinatorError {
    CoordinatorError::Zenoh(e.to_string())
}

impl Coordinator {
    pub async fn new(session: Session, prefix: Prefix, window_steps: u64) -> Result<Self, CoordinatorError> {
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
        Ok(Self {
            session,
            prefix,
            clock,
            events,
            roster: BTreeMap::new(),
            mission: None,
            last_epoch: 0,
            last_mission: 0,
            window_steps,
            pending_reform: None,
            decode: DecodeStats::new(),
        })
    }

    pub async fn handle(&mut self, event: Event) {
        let result = match event {
            Event::Presence { agent, alive: true } => self.on_join(agent).await,
            Event::Presence { agent, alive: false } => self.on_loss(agent).await,
            Event::Request(query) => self.on_request(query).await,
            Event::State(state) => self.on_state(*state).await,
            Event::Ack(ack) => self.on_ack(ack).await,
            Event::Timer => self.on_timer().await,
        };
        if let Err(error) = result {
            tracing::warn!(%error, "handler failed");
        }
    }

    /// Aborts the running mission (coordinator shutting down).
    pub async fn shutdown(&mut self) {
        if self.mission.as_ref().is_some_and(Mission::is_active) {
            let _ = self.finish(Lifecycle::Aborted, "coordinator shutting down").await;
        }
    }

    fn mission_time_s(m: &Mission) -> f64 {
        match (m.clock(), m.tick, m.running_since) {
            (ClockMode::Lockstep, Some(k), _) => k as f64 * DT_S,
            (ClockMode::Realtime, _, Some(t0)) => t0.elapsed().as_secs_f64(),
            _ => 0.0,
        }
    }

    async fn publish(&self, kind: EventKind) -> Result<(), CoordinatorError> {
        let (mission, epoch, time_s) = self
            .mission
            .as_ref()
            .map_or((0, self.last_epoch, 0.0), |m| (m.id, m.epoch, Self::mission_time_s(m)));
        tracing::info!(mission, epoch, ?kind, "event");
        self.events.put(wire::encode(&wire::Event { mission, epoch, time_s, kind })).await.map_err(z)
    }

    async fn assign(&self, agent: AgentId) -> Result<(), CoordinatorError> {
        let Some(m) = &self.mission else { return Ok(()) };
        let key = Key::assignment(&self.prefix, agent).to_keyexpr()?;
        self.session
            .put(key, wire::encode(&m.assignment(agent)))
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(z)
    }

    /// Members that have not reported a state of the current epoch.
    fn unconfirmed(&self) -> Vec<AgentId> {
        let Some(m) = &self.mission else { return Vec::new() };
        let confirmed = |id: &AgentId| {
            self.roster.get(id).and_then(|e| e.last).is_some_and(|(mi, ep, _)| mi == m.id && ep == m.epoch)
        };
        m.members().into_iter().filter(|id| !confirmed(id)).collect()
    }

    async fn on_join(&mut self, agent: AgentId) -> Result<(), CoordinatorError> {
        if !self.roster.contains_key(&agent) && self.roster.len() >= MAX_AGENTS {
            let reason = format!("the roster is full ({MAX_AGENTS} agents): agent ignored");
            let key = Key::agent_presence(&self.prefix, agent).to_string();
            self.decode.reject(&key, "presence", &BoundError { field: "agent".into(), reason });
            return Ok(());
        }
        if self.roster.insert(agent, Entry::default()).is_none() {
            self.publish(EventKind::AgentJoined(agent)).await?;
        }
        Ok(())
    }

    async fn on_loss(&mut self, agent: AgentId) -> Result<(), CoordinatorError> {
        if self.roster.remove(&agent).is_none() {
            return Ok(());
        }
        self.publish(EventKind::AgentLost(agent)).await?;
        let Some(m) = self.mission.as_mut().filter(|m| m.is_active()) else { return Ok(()) };
        if agent == m.leader {
            return self.reelect(agent).await;
        }
        if let Some(i) = m.followers.iter().position(|f| *f == agent) {
            m.followers.remove(i);
            m.geometries.remove(i);
            tracing::info!(%agent, "follower lost: dropped, the others keep flying");
            self.advance().await?;
        }
        Ok(())
    }

    async fn reelect(&mut self, old: AgentId) -> Result<(), CoordinatorError> {
        let Some(m) = self.mission.as_mut() else { return Ok(()) };
        let remaining: Vec<AgentId> =
            m.followers.iter().copied().filter(|id| self.roster.contains_key(id)).collect();
        let Some(new) = remaining.iter().copied().min() else {
            return self.finish(Lifecycle::Aborted, "leader lost and no follower left").await;
        };
        let followers: Vec<AgentId> = remaining.into_iter().filter(|id| *id != new).collect();
        let geometries = match geometries_for(&m.plan.spec.formation, &m.plan.scenario, followers.len()) {
            Ok(g) => g,
            Err(reason) => {
                return self
                    .finish(Lifecycle::Aborted, &format!("cannot re-plan the formation: {reason}"))
                    .await
            }
        };
        self.last_epoch += 1;
        m.epoch = self.last_epoch;
        m.leader = new;
        m.followers = followers;
        m.geometries = geometries;
        m.leader_changes += 1;
        m.assigned_at = Instant::now();
        for agent in m.members() {
            self.assign(agent).await?;
        }
        self.publish(EventKind::LeaderChanged { old: Some(old), new }).await?;
        self.advance().await
    }

    /// Answers every request: one that does not decode, is out of bounds, or whose handling
    /// fails is refused with the reason; the coordinator keeps serving.
    async fn on_request(&mut self, query: Query) -> Result<(), CoordinatorError> {
        let payload = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
        let key = query.key_expr().as_str().to_owned();
        let request = match self.decode.decode::<MissionRequest>(&key, &payload) {
            None => Err(format!("the request did not decode (schema version {})", wire::SCHEMA_VERSION)),
            Some(request) => request.check_bounds().map(|()| request).map_err(|e| {
                self.decode.reject(&key, "MissionRequest", &e);
                e.to_string()
            }),
        };
        let reply = match request {
            Err(reason) => MissionReply::Refused { reason },
            Ok(MissionRequest::Reform { mission, formation, leader }) if self.tick_in_flight() => {
                if let Some(earlier) =
                    self.pending_reform.replace(PendingReform { query, mission, formation, leader })
                {
                    let reason = "replaced by a later reform request before it took effect".to_owned();
                    earlier
                        .query
                        .reply(
                            earlier.query.key_expr().clone(),
                            wire::encode(&MissionReply::Refused { reason }),
                        )
                        .await
                        .map_err(z)?;
                }
                return Ok(());
            }
            Ok(request) => self.execute(request).await.unwrap_or_else(|error| {
                tracing::warn!(%error, "request failed");
                MissionReply::Refused { reason: format!("the coordinator failed to carry it out: {error}") }
            }),
        };
        query.reply(query.key_expr().clone(), wire::encode(&reply)).await.map_err(z)
    }

    async fn execute(&mut self, request: MissionRequest) -> Result<MissionReply, CoordinatorError> {
        match request {
            MissionRequest::Start(spec) => self.start(spec).await,
            MissionRequest::Stop { mission } => self.stop(mission).await,
            MissionRequest::Status { mission } => Ok(self.status(mission)),
            MissionRequest::Reform { mission, formation, leader } => {
                self.reform(mission, formation.as_ref(), leader).await
            }
        }
    }

    async fn start(&mut self, spec: MissionSpec) -> Result<MissionReply, CoordinatorError> {
        if let Some(m) = self.mission.as_ref().filter(|m| m.is_active()) {
            return Ok(MissionReply::Refused {
                reason: format!("mission {} is {:?}: stop it first", m.id, m.lifecycle),
            });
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
                return Ok(MissionReply::Refused { reason });
            }
        };
        // Mission numbers grow across coordinator restarts (wall clock in ms), so agents that
        // flew for a previous coordinator never take a new mission for an old one.
        let now_ms = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map_or(0, |d| u64::try_from(d.as_millis()).unwrap_or(u64::MAX));
        self.last_mission = now_ms.max(self.last_mission + 1);
        self.last_epoch += 1;
        let mut mission = Mission::new(self.last_mission, self.last_epoch, plan);
        mission.window_steps = self.window_steps;
        let (id, epoch, leader) = (mission.id, mission.epoch, mission.leader);
        self.mission = Some(mission);
        self.publish(EventKind::MissionState(Lifecycle::Created)).await?;
        self.publish(EventKind::LeaderChanged { old: None, new: leader }).await?;
        if let Some(m) = self.mission.as_mut() {
            m.lifecycle = Lifecycle::Assigning;
            m.assigned_at = Instant::now();
        }
        for agent in self.mission.as_ref().map(Mission::members).unwrap_or_default() {
            self.assign(agent).await?;
        }
        self.publish(EventKind::MissionState(Lifecycle::Assigning)).await?;
        Ok(MissionReply::Accepted { mission: id, epoch, leader })
    }

    async fn stop(&mut self, mission: u64) -> Result<MissionReply, CoordinatorError> {
        match &self.mission {
            Some(m) if m.id == mission && m.is_active() => {
                self.finish(Lifecycle::Aborted, "stopped by request").await?;
                Ok(MissionReply::Stopped { mission })
            }
            Some(m) if m.id == mission => Ok(MissionReply::Refused {
                reason: format!("mission {mission} is already {:?}", m.lifecycle),
            }),
            _ => Ok(MissionReply::Refused { reason: format!("unknown mission {mission}") }),
        }
    }

    async fn reform(
        &mut self,
        mission: u64,
        formation: Option<&wire::FormationSpec>,
        leader: Option<AgentId>,
    ) -> Result<MissionReply, CoordinatorError> {
        let Some(m) = self.mission.as_mut().filter(|m| m.id == mission) else {
            return Ok(MissionReply::Refused { reason: format!("unknown mission {mission}") });
        };
        if !m.is_active() {
            return Ok(MissionReply::Refused {
                reason: format!("mission {mission} is already {:?}", m.lifecycle),
            });
        }
        let roster = &self.roster;
        let current = (&m.plan.spec.formation, m.leader, m.followers.as_slice());
        let r = match reform(current, &m.plan.scenario, |id| roster.contains_key(&id), formation, leader) {
            Ok(r) => r,
            Err(reason) => {
                tracing::info!(%reason, "reform refused");
                return Ok(MissionReply::Refused { reason });
            }
        };
        let old = m.leader;
        self.last_epoch += 1;
        m.epoch = self.last_epoch;
        m.leader = r.leader;
        m.followers = r.followers.clone();
        m.geometries = r.geometries;
        m.plan.spec.formation = r.formation;
        m.assigned_at = Instant::now();
        if old != r.leader {
            m.leader_changes += 1;
        }
        let epoch = m.epoch;
        for agent in m.members() {
            self.assign(agent).await?;
        }
        if old != r.leader {
            self.publish(EventKind::LeaderChanged { old: Some(old), new: r.leader }).await?;
        }
        self.publish(EventKind::FormationChanged { leader: r.leader, followers: r.followers }).await?;
        Ok(MissionReply::Reformed { mission, epoch, leader: r.leader })
    }

    /// The mission's report; with no mission yet, mission 0 in `Created` listing the roster.
    fn status(&self, mission: Option<u64>) -> MissionReply {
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
                last_seen_ms: e
                    .last_seen
                    .map_or(u64::MAX, |t| u64::try_from(t.elapsed().as_millis()).unwrap_or(u64::MAX)),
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

    async fn on_state(&mut self, s: AgentState) -> Result<(), CoordinatorError> {
        if let Some(e) = self.roster.get_mut(&s.agent) {
            e.last_seen = Some(Instant::now());
            e.last = Some((s.mission, s.epoch, s.mode));
        }
        let Some(m) = self.mission.as_mut().filter(|m| m.is_active() && m.id == s.mission) else {
            return Ok(());
        };
        m.observe(&s);
        match (m.lifecycle, m.clock()) {
            (Lifecycle::Assigning, _) if s.mode == Mode::Waiting => self.maybe_run().await,
            (Lifecycle::Running, ClockMode::Realtime) if s.mode == Mode::Done => self.maybe_complete().await,
            _ => Ok(()),
        }
    }

    /// Assigning -> Running once every member reported `Waiting` under the current epoch.
    async fn maybe_run(&mut self) -> Result<(), CoordinatorError> {
        if !self.unconfirmed().is_empty() {
            return Ok(());
        }
        let Some(m) = self.mission.as_mut() else { return Ok(()) };
        m.lifecycle = Lifecycle::Running;
        m.running_since = Some(Instant::now());
        self.publish(EventKind::MissionState(Lifecycle::Running)).await?;
        if self.mission.as_ref().is_some_and(|m| m.clock() == ClockMode::Lockstep) {
            self.next_tick().await?;
        }
        Ok(())
    }

    async fn maybe_complete(&mut self) -> Result<(), CoordinatorError> {
        let Some(m) = &self.mission else { return Ok(()) };
        let done = |id: &AgentId| {
            self.roster
                .get(id)
                .and_then(|e| e.last)
                .is_some_and(|(mi, _, mode)| mi == m.id && mode == Mode::Done)
        };
        if m.members().iter().all(done) {
            self.finish(Lifecycle::Completed, "every agent flew its duration").await?;
        }
        Ok(())
    }

    async fn on_ack(&mut self, ack: TickAck) -> Result<(), CoordinatorError> {
        let Some(m) =
            self.mission.as_mut().filter(|m| m.lifecycle == Lifecycle::Running && m.id == ack.mission)
        else {
            return Ok(());
        };
        // Members only: acks of other ids would grow the set without bound.
        if m.tick == Some(ack.step) && m.role_of(ack.agent) != Role::Unassigned {
            m.acked.insert(ack.agent);
            self.advance().await?;
        }
        Ok(())
    }

    /// Lockstep: the next tick once every live member acknowledged the current one.
    async fn advance(&mut self) -> Result<(), CoordinatorError> {
        let Some(m) = self
            .mission
            .as_ref()
            .filter(|m| m.lifecycle == Lifecycle::Running && m.clock() == ClockMode::Lockstep)
        else {
            return Ok(());
        };
        if m.members().iter().all(|id| m.acked.contains(id) || !self.roster.contains_key(id)) {
            // Assignments go out before the next tick on the same links, so every agent takes
            // the new epoch at the first step of the next window.
            self.apply_pending_reform().await?;
            self.next_tick().await?;
        }
        Ok(())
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

    async fn apply_pending_reform(&mut self) -> Result<(), CoordinatorError> {
        let Some(p) = self.pending_reform.take() else { return Ok(()) };
        let reply = self.reform(p.mission, p.formation.as_ref(), p.leader).await?;
        p.query.reply(p.query.key_expr().clone(), wire::encode(&reply)).await.map_err(z)
    }

    async fn next_tick(&mut self) -> Result<(), CoordinatorError> {
        let Some(m) = self.mission.as_mut() else { return Ok(()) };
        match m.next_tick(m.tick) {
            None => self.finish(Lifecycle::Completed, "every tick acknowledged").await,
            Some(step) => {
                m.tick = Some(step);
                m.acked.clear();
                m.tick_sent_at = Instant::now();
                let tick = ClockTick { mission: m.id, epoch: m.epoch, step };
                self.clock.put(wire::encode(&tick)).await.map_err(z)
            }
        }
    }

    async fn on_timer(&mut self) -> Result<(), CoordinatorError> {
        let Some(m) = self.mission.as_mut().filter(|m| m.is_active()) else { return Ok(()) };
        let now = Instant::now();
        if m.lifecycle == Lifecycle::Assigning && now - m.created_at > ASSIGN_TIMEOUT {
            let missing = self.unconfirmed();
            return self
                .finish(Lifecycle::Aborted, &format!("agents {missing:?} did not report ready"))
                .await;
        }
        if now - m.assigned_at > RESEND {
            m.assigned_at = now;
            for agent in self.unconfirmed() {
                tracing::debug!(%agent, "re-sending assignment");
                self.assign(agent).await?;
            }
        }
        let Some(m) = self.mission.as_ref() else { return Ok(()) };
        match (m.lifecycle, m.clock(), m.running_since, m.tick) {
            (Lifecycle::Running, ClockMode::Realtime, Some(t0), _)
                if now - t0 > m.duration().saturating_add(COMPLETION_GRACE) =>
            {
                self.finish(Lifecycle::Completed, "duration elapsed (some agents never reported done)").await
            }
            (Lifecycle::Running, ClockMode::Lockstep, _, Some(step))
                if now - m.tick_sent_at > TICK_RESEND =>
            {
                let tick = ClockTick { mission: m.id, epoch: m.epoch, step };
                tracing::warn!(step, "tick not acknowledged by everyone: re-sending");
                if let Some(m) = self.mission.as_mut() {
                    m.tick_sent_at = now;
                }
                self.clock.put(wire::encode(&tick)).await.map_err(z)
            }
            _ => Ok(()),
        }
    }

    async fn finish(&mut self, end: Lifecycle, why: &str) -> Result<(), CoordinatorError> {
        if let Some(p) = self.pending_reform.take() {
            let reason = format!("the mission ended ({why}) before the reform took effect");
            p.query
                .reply(p.query.key_expr().clone(), wire::encode(&MissionReply::Refused { reason }))
                .await
                .map_err(z)?;
        }
        let Some(m) = self.mission.as_mut() else { return Ok(()) };
        m.lifecycle = end;
        let metrics_json = m.metrics_json();
        tracing::info!(mission = m.id, ?end, why, "mission over");
        self.publish(EventKind::MissionState(end)).await?;
        if end == Lifecycle::Completed {
            self.publish(EventKind::Completed { metrics_json }).await?;
        }
        Ok(())
    }
}
